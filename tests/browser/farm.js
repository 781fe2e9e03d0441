// farm.js -- the web console's farm views against a real farm (Redis, an
// api node behind --token-file, two workers: tests/test_farm_workers.c,
// farm_console_views), in headless Chromium:
//   node farm.js URL TOKEN OUT_DIR
// The token is asked in the page's form (no window.prompt): a wrong one
// is refused with a message, a dismissed form leaves a message instead of
// a blank table, the right one lists the jobs.  A job submitted as a
// client would shows its worker, owner, submission time and deliveries
// in the jobs table; the Workers page lists both workers; the job view
// shows who ran it and its event log (queued, taken, done), and requeues
// it; a frames job's table of frames plays and downloads as one archive.
// Screenshots of each in OUT_DIR.  Exit 0 on success, 1 with a message.
"use strict";
const { chromium } = require("playwright-core");
const fs = require("fs");
const path = require("path");

const [url, token, out] = process.argv.slice(2);
if (!url || !token || !out) {
  console.error("usage: node farm.js URL TOKEN OUT_DIR");
  process.exit(2);
}
const errors = [];
let page = null;
const log = (m) => console.error("farm.js: " + m);
const fail = (m) => { throw new Error(m); };
async function shot(name) { await page.screenshot({ path: path.join(out, name), fullPage: true }); }

(async () => {
  const profile = fs.mkdtempSync(path.join(out, "chromium-"));
  const ctx = await chromium.launchPersistentContext(profile, {
    executablePath: "/usr/bin/chromium", headless: true, viewport: { width: 1400, height: 900 },
    args: ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync"],
  });
  let rc = 0;
  try {
    page = ctx.pages()[0] || await ctx.newPage();
    let dialogs = 0;
    page.on("dialog", (d) => { dialogs++; d.dismiss(); });
    page.on("pageerror", (e) => errors.push(e.message));
    // 1. no token: the form, not a prompt
    await page.goto(url, { waitUntil: "load", timeout: 30000 });
    await page.waitForSelector("#token-form", { timeout: 15000 });
    const first = await page.textContent("#token-message");
    if (!/needs an access token/.test(first)) fail("first message: " + first);
    await shot("token-form.png");
    // 2. a wrong token: refused, said so
    await page.fill("#token-input", "not-the-token-0123456789");
    await page.click("#token-ok");
    await page.waitForFunction(() => /refused/.test((document.querySelector("#token-message") || {}).textContent || ""),
                               null, { timeout: 15000 });
    await shot("token-refused.png");
    // 3. dismissed: a message where the table would be
    await page.click("#token-cancel");
    await page.waitForSelector("#jobs-error", { timeout: 15000 });
    const missing = await page.textContent("#jobs-error");
    if (!/no valid access token/.test(missing)) fail("dismissed: " + missing);
    await shot("token-missing.png");
    // 4. the right token
    await page.evaluate(() => sessionStorage.clear());
    await page.reload({ waitUntil: "load" });
    await page.waitForSelector("#token-form", { timeout: 15000 });
    await page.fill("#token-input", token);
    await page.click("#token-ok");
    await page.waitForSelector("#jobs-empty, #jobs table", { timeout: 15000 });
    if (dialogs) fail(dialogs + " window dialogs");
    // 5. jobs, as a client submits them
    const ids = [];
    for (const seed of [1, 2, 3]) {
      const r = await fetch(url + "v1/jobs", { method: "POST", headers: { "Authorization": "Bearer " + token },
        body: JSON.stringify({ scene: "cornell", method: "mrcs", width: 64, height: 64, vpls: 2000, rows: 50,
                               columns: 100, passes: 6, seed, visibility: "raytrace" }) });
      if (r.status !== 202) fail("POST: " + r.status);
      ids.push((await r.json()).id);
    }
    // a running one, with its worker shown
    await page.waitForFunction((id) => {
      const tr = document.querySelector("tr[data-id='" + id + "']");
      return tr && tr.querySelector("td.worker").textContent.includes(":");
    }, ids[0], { timeout: 60000 });
    await shot("farm-jobs-running.png");
    for (const id of ids)
      await page.waitForSelector("tr[data-id='" + id + "'][data-state=done]", { timeout: 120000 });
    const cells = await page.evaluate((id) => {
      const tr = document.querySelector("tr[data-id='" + id + "']");
      return { worker: tr.querySelector("td.worker").textContent, owner: tr.querySelector("td.owner").textContent,
               submitted: tr.querySelector("td.submitted").textContent,
               deliveries: tr.querySelector("td.deliveries").textContent };
    }, ids[0]);
    if (!/:\d+$/.test(cells.worker) || cells.owner !== "alice" || !/\d\d:\d\d:\d\d/.test(cells.submitted) ||
        cells.deliveries !== "1")
      fail("jobs row: " + JSON.stringify(cells));
    await shot("farm-jobs.png");
    // 6. the workers page
    await page.click("nav a[data-view=workers]");
    await page.waitForFunction(() => document.querySelectorAll("#workers tr[data-worker]").length === 2,
                               null, { timeout: 20000 });
    const states = await page.$$eval("#workers tr[data-worker]", (trs) => trs.map((t) => t.dataset.state));
    if (!states.every((s) => s === "idle" || s === "rendering")) fail("worker states " + states);
    await shot("farm-workers.png");
    // 7. one job: who ran it, its event log
    await page.evaluate((h) => { location.hash = h; }, "#/job/" + ids[0]);
    await page.waitForSelector("#events tr[data-event=done]", { timeout: 20000 });
    const evs = await page.$$eval("#events tbody tr", (trs) => trs.map((t) => t.dataset.event));
    const at = (k) => evs.indexOf(k);
    if (!(at("queued") === 0 && at("taken") > 0 && at("done") > at("taken"))) fail("event log: " + evs);
    const who = await page.textContent("#who-worker");
    if (who !== cells.worker) fail("who: " + who + " vs " + cells.worker);
    await shot("farm-job.png");
    // 8. requeue it from its view: a new job, the same parameters
    await page.click("#requeue");
    await page.waitForFunction((old) => /#\/job\//.test(location.hash) && !location.hash.endsWith(old), ids[0],
                               { timeout: 15000 });
    const rid = page.url().split("/").pop();
    await page.waitForSelector("#events tr[data-event=done]", { timeout: 60000 });
    const note = await page.textContent("#who");
    if (!note.includes("requeue of " + ids[0])) fail("the requeued job's note: " + note);
    log("requeued " + ids[0] + " as " + rid);
    // 9. a frames job: the frames table, playback, every frame in one archive
    const fr = await fetch(url + "v1/jobs", { method: "POST", headers: { "Authorization": "Bearer " + token },
      body: JSON.stringify({ scene: "anim", method: "mrcs", width: 32, height: 24, vpls: 300, rows: 20, columns: 40,
                             visibility: "raytrace", frame_start: 0, frame_end: 3 }) });
    if (fr.status !== 202) fail("POST frames job: " + fr.status);
    const fid = (await fr.json()).id;
    await page.evaluate((h) => { location.hash = h; }, "#/job/" + fid);
    await page.waitForFunction(() => document.querySelectorAll("#frames-table tr[data-state=done]").length === 4,
                               null, { timeout: 120000 });
    await page.click("#frames-play");
    await page.waitForFunction(() => /\/frames\/\d+\//.test((document.getElementById("live") || {}).src || ""),
                               null, { timeout: 10000 });
    await shot("farm-frames.png");
    await page.click("#frames-play");
    const [dl] = await Promise.all([page.waitForEvent("download", { timeout: 20000 }), page.click("#frames-download")]);
    const tarPath = path.join(out, "frames.tar");
    await dl.saveAs(tarPath);
    const tar = fs.readFileSync(tarPath);
    if (tar.length < 4 * 1024 || tar.toString("latin1", 257, 262) !== "ustar")
      fail("frames.tar: " + tar.length + " bytes");
    let entries = 0;
    for (let off = 0; off + 512 <= tar.length && tar[off]; entries++)
      off += 512 + Math.ceil(parseInt(tar.toString("latin1", off + 124, off + 136), 8) / 512) * 512;
    if (entries !== 8) fail("frames.tar holds " + entries + " entries, expected 8 (4 frames, EXR and PNG)");
    log("frames job " + fid + ": 4 frames in the table, played, downloaded as one archive of " + entries + " files");
    if (errors.length) fail("page errors: " + errors.join("; "));
    log("token form (missing, refused, dismissed), jobs with worker/owner/submitted/deliveries, " +
        "2 workers listed, event log " + evs.join(" > "));
  } catch (e) {
    console.error("farm.js: " + e.message);
    try { await shot("farm-failure.png"); } catch (e2) { /* no page */ }
    rc = 1;
  } finally {
    await ctx.close();
  }
  process.exit(rc);
})().catch((e) => { console.error("farm.js: " + e.message); process.exit(1); });
