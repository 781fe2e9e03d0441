// token.js -- the web console against a daemon started with --token-file,
// in headless Chromium (tests/test_daemon_browser.c, daemon_browser_token):
//   node token.js URL TOKEN SCRATCH_DIR
// The page meets a 401, asks for the token (its form, filled here), keeps
// it in sessionStorage and lists the jobs; the job view's live image (an
// <img> on the multipart stream, which cannot send headers) loads with the
// token in ?access_token=; so do a frames job's frame images and its
// frame's EXR download link (frames/N/image.*), with no 401 after the
// prompt.  Exit 0 on success, 1 with a message.
"use strict";
const { chromium } = require("playwright-core");
const fs = require("fs");
const path = require("path");

const [url, token, scratch] = process.argv.slice(2);
if (!url || !token || !scratch) {
  console.error("usage: node token.js URL TOKEN SCRATCH_DIR");
  process.exit(2);
}

(async () => {
  // a job to look at, submitted as a client would
  const r = await fetch(url + "v1/jobs", {
    method: "POST", headers: { "Authorization": "Bearer " + token },
    body: JSON.stringify({ scene: "cornell", method: "mrcs", width: 64, height: 64, vpls: 2000,
                           rows: 50, columns: 100, passes: 20, visibility: "raytrace" }) });
  if (r.status !== 202) throw new Error("POST /v1/jobs with the token: " + r.status);
  const id = (await r.json()).id;
  const profile = fs.mkdtempSync(path.join(scratch, "chromium-"));
  const ctx = await chromium.launchPersistentContext(profile, {
    executablePath: "/usr/bin/chromium", headless: true,
    args: ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync"],
  });
  let rc = 0;
  try {
    const page = ctx.pages()[0] || await ctx.newPage();
    let prompts = 0, dialogs = 0;
    page.on("dialog", (d) => { dialogs++; d.dismiss(); });
    await page.goto(url, { waitUntil: "load", timeout: 30000 });
    await page.waitForSelector("#token-form", { timeout: 20000 });
    prompts++;
    await page.fill("#token-input", token);
    await page.click("#token-ok");
    await page.waitForSelector("a[href='#/job/" + id + "']", { timeout: 20000 });
    if (dialogs) throw new Error(dialogs + " window dialogs (the token is asked in the page)");
    if (await page.$("#token-form")) throw new Error("the token form is still shown");
    if (prompts !== 1) throw new Error("asked for the token " + prompts + " times");
    const kept = await page.evaluate(() => sessionStorage.getItem("lumatrix-token"));
    if (kept !== token) throw new Error("the token is not in sessionStorage");
    await page.evaluate((h) => { location.hash = h; }, "#/job/" + id);
    await page.waitForFunction(() => {
      const i = document.getElementById("live");
      return i && i.naturalWidth > 0;
    }, null, { timeout: 30000 });
    const src = await page.getAttribute("#live", "src");
    if (!/access_token=/.test(src)) throw new Error("the live image has no access_token: " + src);
    if (prompts !== 1) throw new Error("asked again: " + prompts + " prompts");
    console.log("token: one prompt, kept in sessionStorage, live image " + src.replace(/access_token=[^&]*/, "access_token=..."));

    // a frames job: a frame's image and EXR link carry the token too
    const refused = [];
    page.on("response", (res) => { if (res.status() === 401) refused.push(res.url().replace(/access_token=[^&]*/, "access_token=...")); });
    const fr = await fetch(url + "v1/jobs", {
      method: "POST", headers: { "Authorization": "Bearer " + token },
      body: JSON.stringify({ scene: "anim", method: "mrcs", width: 32, height: 24, vpls: 300, rows: 20,
                             columns: 40, visibility: "raytrace", frame_start: 0, frame_end: 2 }) });
    if (fr.status !== 202) throw new Error("POST a frames job with the token: " + fr.status);
    const fid = (await fr.json()).id;
    await page.evaluate((h) => { location.hash = h; }, "#/job/" + fid);
    await page.waitForFunction(() => document.querySelectorAll("#frames button.frame[data-state=done]").length === 3,
                               null, { timeout: 60000 });
    await page.click("#frames button.frame[data-frame='1']");
    await page.waitForFunction(() => { const i = document.getElementById("live");
      return /\/frames\/1\/image\.png\?.*access_token=/.test(i.getAttribute("src") || "") && i.complete &&
             i.naturalWidth === 32 && !i.hidden; }, null, { timeout: 20000 });
    const dl = await page.getAttribute("#dl-exr", "href");
    if (!/\/frames\/1\/image\.exr\?access_token=/.test(dl || "")) throw new Error("frame 1's EXR link: " + dl);
    const exr = await fetch(new URL(dl, url));
    if (exr.status !== 200) throw new Error("frame 1's EXR link answered " + exr.status);
    if (refused.length) throw new Error("401 after the prompt: " + refused.join(", "));
    if (prompts !== 1) throw new Error("asked again on the frames job: " + prompts + " prompts");
    console.log("token: frames job " + fid + ", frame 1 shown from frames/1/image.png?access_token=..., its EXR link 200");
  } catch (e) {
    console.error("token.js: " + e.message);
    rc = 1;
  } finally {
    await ctx.close();
  }
  process.exit(rc);
})().catch((e) => { console.error("token.js: " + e.message); process.exit(1); });
