// run.js -- the browser test of lumatrixd's web page, in headless Chromium
// (Debian's /usr/bin/chromium) driven by playwright-core.
//   node run.js URL SCREENSHOT.png SCRATCH_DIR
// Chooses the Cornell box and the reference method, submits, takes a
// screenshot while the job is running (the preview already showing a
// progressive image), waits for the end, then checks the progress bar, the
// final preview and the EXR download.  Exit 0 on success, 1 with a message.
"use strict";
const { chromium } = require("playwright-core");
const fs = require("fs");
const path = require("path");

const [url, shot, scratch] = process.argv.slice(2);
if (!url || !shot || !scratch) {
  console.error("usage: node run.js URL SCREENSHOT.png SCRATCH_DIR");
  process.exit(2);
}

function fail(msg) {
  console.error("browser test: " + msg);
  process.exit(1);
}

(async () => {
  const profile = fs.mkdtempSync(path.join(scratch, "chromium-"));
  const ctx = await chromium.launchPersistentContext(profile, {
    executablePath: "/usr/bin/chromium",
    headless: true,
    args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync"],
    viewport: { width: 800, height: 900 },
  });
  let page = null;
  try {
    page = ctx.pages()[0] || await ctx.newPage();
    page.on("pageerror", (e) => fail("page error: " + e.message));
    await page.goto(url, { waitUntil: "load", timeout: 30000 });
    await page.waitForSelector("#scene option[value=cornell]", { state: "attached", timeout: 10000 });
    await page.selectOption("#scene", "cornell");
    await page.selectOption("#method", "reference");
    await page.selectOption("#visibility", "shadowmap");
    await page.fill("#vpls", "6000");
    await page.fill("#size", "96");
    await page.fill("#cube", "64");
    await page.click("#submit");
    await page.waitForSelector("body[data-state=running]", { timeout: 30000 });
    // a progressive image in the <img> (the multipart stream) while running
    await page.waitForFunction(() => {
      const img = document.getElementById("preview");
      return img.naturalWidth > 0 && document.body.dataset.state === "running" &&
             document.getElementById("progress").value > 0;
    }, null, { timeout: 60000, polling: 50 });
    const during = await page.evaluate(() => ({
      state: document.body.dataset.state,
      progress: document.getElementById("progress").value,
      width: document.getElementById("preview").naturalWidth,
    }));
    await page.screenshot({ path: shot });
    console.error(`browser test: screenshot while ${during.state} at ${(100 * during.progress).toFixed(1)}%, preview ${during.width} px wide`);
    // 5-15 s here; the one failure seen (a fresh clone's first run) sat at 14 % past
    // 120 s, so the limit is generous and a failure prints what each side knew.
    await page.waitForSelector("body[data-state=done]", { timeout: 300000 });
    const end = await page.evaluate(async () => {
      const a = document.getElementById("exr");
      const r = await fetch(a.href);
      const b = new Uint8Array(await r.arrayBuffer());
      return { progress: document.getElementById("progress").value, hidden: a.hidden,
               status: r.status, magic: Array.from(b.slice(0, 4)), bytes: b.length,
               pct: document.getElementById("pct").textContent };
    });
    await page.waitForFunction(() => document.getElementById("preview").complete &&
                               document.getElementById("preview").naturalWidth === 96,
                               null, { timeout: 10000 });
    if (end.progress !== 1 || end.pct !== "100%") fail("progress at the end: " + JSON.stringify(end));
    if (end.hidden) fail("the EXR link is hidden after the job ended");
    if (end.status !== 200 || end.magic.join() !== "118,47,49,1") fail("EXR download: " + JSON.stringify(end));
    console.error(`browser test: done, EXR ${end.bytes} bytes`);
  } catch (e) {
    // What the page and the daemon last knew, to tell a stuck job from a
    // page that missed its end.
    let seen = "";
    try {
      seen = JSON.stringify(await page.evaluate(async () => {
        const id = document.getElementById("jobid").textContent;
        let job = null;
        if (id) job = await (await fetch("/v1/jobs/" + id)).json();
        return { page_state: document.body.dataset.state,
                 pct: document.getElementById("pct").textContent, job };
      }));
    } catch (e2) {
      seen = "(page not readable: " + e2.message + ")";
    }
    fail(e.message + "\nbrowser test: at the failure: " + seen);
  } finally {
    await ctx.close();
  }
  process.exit(0);
})();
