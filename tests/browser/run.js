// run.js -- the browser test of lumatrixd's web console, in headless
// Chromium (Debian's /usr/bin/chromium) driven by playwright-core.
//   node run.js URL OUT_DIR SCRATCH_DIR SCENE.glb
// Drives every view on the real daemon (tests/test_daemon_browser.c starts it):
// the empty state; the submit form's served defaults and per-method fields;
// a reference job and an MRCS job from the form; the first image of a job
// on a resident scene within 1 s of its first_image; exposure; the pixel
// inspector; the compare view; "submit again with changes"; cancel; an
// upload rendered from the scenes view; a frames job's strip of animation frames.  No console errors allowed.
// Writes OUT_DIR/results.json (the inspected pixel, the shown error and
// the EXRs they came from, which the C test checks against the EXR's
// pixels and `lumatrix compare`) and a screenshot of each view.  Exit 0 on
// success, 1 with a message.
"use strict";
const { chromium } = require("playwright-core");
const fs = require("fs");
const path = require("path");

const [url, out, scratch, glb] = process.argv.slice(2);
if (!url || !out || !scratch || !glb) {
  console.error("usage: node run.js URL OUT_DIR SCRATCH_DIR SCENE.glb");
  process.exit(2);
}

const errors = [];
const results = { shots: [] };
let page = null;

function fail(msg) {
  throw new Error(msg);
}
function log(msg) {
  console.error("browser test: " + msg);
}
async function shot(name) {
  const p = path.join(out, name);
  await page.screenshot({ path: p, fullPage: true });
  results.shots.push(p);
}
async function go(hash, ready) {
  await page.evaluate((h) => { location.hash = h; }, hash);
  await page.waitForSelector(ready, { timeout: 15000 });
}
async function job(id) {
  return page.evaluate((i) => fetch("/v1/jobs/" + i).then((r) => r.json()), id);
}
async function saveExr(id, name) {
  const b64 = await page.evaluate(async (i) => {
    const b = new Uint8Array(await (await fetch("/v1/jobs/" + i + "/image.exr")).arrayBuffer());
    let s = "";
    for (let k = 0; k < b.length; k += 8192) s += String.fromCharCode.apply(null, b.subarray(k, k + 8192));
    return btoa(s);
  }, id);
  const p = path.join(out, name);
  fs.writeFileSync(p, Buffer.from(b64, "base64"));
  return p;
}
// Fills the form and submits; returns the new job's id (the page moves to its view).
async function submit(fields, method, byKeyboard) {
  await go("#/new", "#f-method");
  await page.selectOption("#f-scene", fields.scene || "cornell");
  await page.selectOption("#f-method", method);
  for (const [k, v] of Object.entries(fields)) {
    if (k === "scene") continue;
    if (k === "visibility") await page.selectOption("#f-visibility", v);
    else await page.fill("#f-" + k, String(v));
  }
  const t0 = await page.evaluate(() => performance.now());
  if (byKeyboard) await page.press("#f-seed", "Enter"); // a labelled form submits from any field
  else await page.click("#submit");
  await page.waitForURL(/#\/job\/j-[\w-]+$/, { timeout: 15000 });
  return { id: page.url().split("/").pop(), t0 };
}
async function waitState(state, timeout) {
  await page.waitForSelector("body[data-view=job][data-state=" + state + "]", { timeout: timeout || 120000 });
}
// Mean 8-bit value of the shown image.
async function brightness() {
  return page.evaluate(() => {
    const img = document.getElementById("live");
    const c = document.createElement("canvas");
    c.width = img.naturalWidth; c.height = img.naturalHeight;
    const g = c.getContext("2d");
    g.drawImage(img, 0, 0);
    const d = g.getImageData(0, 0, c.width, c.height).data;
    let s = 0;
    for (let i = 0; i < d.length; i += 4) s += d[i] + d[i + 1] + d[i + 2];
    return s / (d.length / 4 * 3);
  });
}

const SMALL = { width: 64, height: 64, vpls: 2000, visibility: "raytrace" };

(async () => {
  const profile = fs.mkdtempSync(path.join(scratch, "chromium-"));
  const ctx = await chromium.launchPersistentContext(profile, {
    executablePath: "/usr/bin/chromium",
    headless: true,
    args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync"],
    viewport: { width: 1200, height: 900 },
  });
  let rc = 0;
  try {
    page = ctx.pages()[0] || await ctx.newPage();
    page.on("console", (m) => { if (m.type() === "error") errors.push("console: " + m.text()); });
    page.on("pageerror", (e) => errors.push("page error: " + e.message));
    await page.goto(url, { waitUntil: "load", timeout: 30000 });

    // the empty state, before any job
    await page.waitForSelector("#jobs-empty", { timeout: 15000 });
    await shot("jobs-empty.png");

    // the form: the daemon's defaults, each method's own fields
    await go("#/new", "#f-method");
    const desc = await page.evaluate(() => fetch("/v1/params").then((r) => r.json()));
    const mdef = (m, k) => desc.methods.find((x) => x.name === m).params[k].default;
    if (await page.inputValue("#f-method") !== desc.default_method) fail("the form's method is not the served default");
    // the default method as a job without one gets it: its target error,
    // rows and columns left to the automatic budget
    if (desc.default_method !== "mrcs" || +await page.inputValue("#f-target_error") !== desc.no_method.target_error ||
        await page.inputValue("#f-rows") !== "" || await page.inputValue("#f-columns") !== "" ||
        await page.getAttribute("#f-rows", "placeholder") !== "automatic") fail("the form does not open on the default method's budget");
    await page.selectOption("#f-method", "reference");
    if (!await page.isVisible("#no-method-params")) fail("reference shows parameters of its own");
    if (+await page.inputValue("#f-width") !== desc.common.width.default ||
        +await page.inputValue("#f-cube_size") !== desc.common.cube_size.default ||
        +await page.inputValue("#f-vpls") !== desc.common.vpls.default) fail("the common defaults are not the served ones");
    await page.selectOption("#f-method", "importance");
    if (+await page.inputValue("#f-columns") !== mdef("importance", "columns")) fail("importance's defaults are not the served ones");
    await page.selectOption("#f-method", "lightslice");
    if (await page.$("#f-rows") || !await page.isVisible("#f-slices")) fail("lightslice shows rows, or no slices");
    await page.selectOption("#f-method", "mrcs");
    await page.selectOption("#f-visibility", "raytrace");
    if (await page.isVisible("#f-cube_size")) fail("cube size shown for ray-traced visibility");
    await page.selectOption("#f-visibility", "shadowmap");
    // a value out of the served range is refused in words, without a request
    await page.fill("#f-rows", "0");
    await page.click("#submit");
    await page.waitForSelector("#f-rows[aria-invalid=true]", { timeout: 5000 });
    if (!/Rows: 0 out of range \(1…100000\)/.test(await page.textContent("#form-error"))) fail("no words for rows 0");
    await page.fill("#f-rows", String(mdef("mrcs", "rows")));
    await shot("new-job.png");

    // A: a reference, which also makes the scene resident
    const a = await submit({ ...SMALL }, "reference");
    await waitState("done");
    log("reference job " + a.id + " done");

    // C: a non-default method on the resident scene, long enough to stream
    // (time_limit keeps adding passes); its first image must be on screen
    // within 1 s of the daemon's first_image
    const c = await submit({ ...SMALL, vpls: 20000, rows: 300, columns: 64, time_limit: 30, target_error: 0, seed: 9 }, "mrcs");
    const seen = await (await page.waitForFunction(() => {
      const img = document.getElementById("live");
      return img && img.naturalWidth > 0 && img.getAttribute("src").includes("/stream") && performance.now();
    }, null, { timeout: 30000, polling: "raf" })).jsonValue();
    const cj = await job(c.id);
    const onScreen = (seen - c.t0) / 1000;
    results.first_image = { job: c.id, on_screen_after_click: onScreen, first_image: cj.seconds.first_image,
                            lag: onScreen - cj.seconds.first_image };
    log(`first image of ${c.id}: daemon ${cj.seconds.first_image.toFixed(3)} s, on screen ${onScreen.toFixed(3)} s after the click`);
    if (!(results.first_image.lag < 1.0)) fail("first image on screen " + results.first_image.lag.toFixed(3) + " s after first_image");
    await waitState("running");
    // the estimated error beside the progress, once the job has 2 passes
    await page.waitForFunction(() => /estimated error \d/.test(document.getElementById("est-error").textContent),
                               null, { timeout: 30000 });
    const est = await page.textContent("#est-error");
    const ej = await job(c.id);
    if (typeof ej.estimated_error !== "number") fail("the page shows an estimate the job document lacks: " + est);
    log(`beside the progress: "${est}" (the job document: ${ej.estimated_error})`);
    await shot("job-running.png");
    // cancel it from its view
    const tc = Date.now();
    await page.click("#cancel");
    await waitState("cancelled", 30000);
    const words = await page.textContent("#job-error");
    if (!/Cancel/.test(words)) fail("no words for the cancelled job: " + words);
    log(`cancelled ${c.id} ${((Date.now() - tc) / 1000).toFixed(2)} s after the click: ${words.trim()}`);

    // B: MRCS against A
    const b = await submit({ ...SMALL, rows: 32, columns: 64, target_error: 0, seed: 2 }, "mrcs", true);
    await waitState("done");
    await page.waitForFunction(() => { const i = document.getElementById("live"); return i && !i.hidden && i.complete && i.naturalWidth === 64 &&
                                       !i.getAttribute("src").includes("/stream"); }, null, { timeout: 15000 });
    // exposure: two stops brighter, through the PNG endpoint
    const before = await brightness();
    await page.fill("#exposure-num", "2");
    await page.press("#exposure-num", "Enter");
    await page.waitForFunction(() => { const i = document.getElementById("live"); return i.getAttribute("src").includes("exposure=2") && i.complete && i.naturalWidth === 64; },
                               null, { timeout: 15000 });
    const after = await brightness();
    log(`exposure +2: mean 8-bit value ${before.toFixed(1)} -> ${after.toFixed(1)}`);
    if (!(after > before * 1.3)) fail("exposure +2 did not brighten the image");
    // zoom 1:1 and back; the pixel inspector: hover the fitted image
    await page.click("#zoom-1");
    if (await page.evaluate(() => document.getElementById("live").clientWidth) !== 64) fail("1:1 does not show 64 px");
    await page.click("#zoom-fit");
    const box = await (await page.$("#live")).boundingBox();
    if (!(box.width > 300)) fail("fit shows the image " + box.width + " px wide");
    await page.mouse.move(box.x + box.width * 0.55, box.y + box.height * 0.4);
    await page.waitForSelector("#inspect-value", { timeout: 15000 });
    const px = await page.evaluate(() => { const e = document.getElementById("inspect-value");
      return { x: +e.dataset.x, y: +e.dataset.y, rgb: e.dataset.rgb.split(" ").map(Number), text: e.textContent }; });
    await shot("job.png");
    results.pixel = { job: b.id, x: px.x, y: px.y, rgb: px.rgb, exr: await saveExr(b.id, "inspected.exr") };
    log(`inspector at (${px.x}, ${px.y}): ${px.text}`);
    // the downloads are there and answer
    for (const sel of ["#dl-exr", "#dl-png", "#dl-stats"]) {
      const st = await page.evaluate((s) => fetch(document.querySelector(s).href).then((r) => r.status), sel);
      if (st !== 200) fail(sel + " answered " + st);
    }

    // the jobs view: tick B then A (the reference), compare
    await go("#/jobs", "#jobs tbody tr[data-id=" + b.id + "]");
    await page.check(`tr[data-id=${b.id}] input[type=checkbox]`);
    await page.check(`tr[data-id=${a.id}] input[type=checkbox]`);
    await shot("jobs.png");
    await page.click("#compare-selected");
    await page.waitForSelector("#rel-rms", { timeout: 30000 });
    const shown = await page.evaluate(() => +document.getElementById("rel-rms").dataset.value);
    await page.waitForFunction(() => [...document.querySelectorAll(".side img")].every((i) => i.complete && i.naturalWidth > 0));
    await shot("compare.png");
    results.compare = { image: b.id, reference: a.id, shown, image_exr: results.pixel.exr,
                        reference_exr: await saveExr(a.id, "reference.exr") };
    log(`compare ${b.id} against ${a.id}: ${await page.textContent("#rel-rms")}`);

    // submit again with changes
    await go("#/jobs", `tr[data-id=${b.id}] a.again`);
    await page.click(`tr[data-id=${b.id}] a.again`);
    await page.waitForSelector("#from-note", { timeout: 15000 });
    if (await page.inputValue("#f-method") !== "mrcs" || await page.inputValue("#f-rows") !== "32" ||
        await page.inputValue("#f-seed") !== "2" || await page.inputValue("#f-visibility") !== "raytrace")
      fail("the form did not take " + b.id + "'s parameters");
    await page.fill("#f-rows", "48");
    await page.click("#submit");
    await page.waitForURL(/#\/job\/j-[\w-]+$/, { timeout: 15000 });
    const again = await job(page.url().split("/").pop());
    if (again.params.rows !== 48 || again.params.columns !== 64 || again.params.seed !== 2)
      fail("submitted again with " + JSON.stringify(again.params));
    await waitState("done");

    // scenes: upload a .glb, render its preview
    await go("#/scenes", "#scene-list .scene");
    await page.setInputFiles("#upload-file", glb);
    await page.waitForSelector("#scene-list .scene[data-id^=u-] img.preview", { timeout: 60000 });
    await page.waitForFunction(() => { const i = document.querySelector("#scene-list .scene[data-id^=u-] img.preview"); return i.complete && i.naturalWidth > 0; });
    const up = await page.evaluate(() => { const s = document.querySelector("#scene-list .scene[data-id^=u-]");
      return { id: s.dataset.id, tris: s.querySelector(".tris").textContent, lights: s.querySelector(".lights").textContent }; });
    if (!/^\d[\d,]* triangles$/.test(up.tris) || !/lights: \w/.test(up.lights)) fail("upload's card: " + JSON.stringify(up));
    log(`uploaded ${up.id}: ${up.tris}, ${up.lights}, preview rendered`);
    await shot("scenes.png");
    // and by dropping a file on the drop zone
    const bytes = fs.readFileSync(glb).toString("base64");
    await page.evaluate(async (b64) => {
      const bin = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
      const dt = new DataTransfer();
      dt.items.add(new File([bin], "dropped.glb", { type: "model/gltf-binary" }));
      document.getElementById("drop").dispatchEvent(new DragEvent("drop", { dataTransfer: dt, bubbles: true, cancelable: true }));
    }, bytes);
    const dropped = await (await page.waitForFunction(() => [...document.querySelectorAll("#scene-list .scene h3")]
      .map((e) => e.textContent).find((t) => /^dropped \(u-[\w-]+\)$/.test(t)), null, { timeout: 30000 })).jsonValue();
    log("dropped a .glb: " + dropped);

    // a frames job: the strip of animation frames, one frame shown, back to the latest
    const fj = await page.evaluate(() => fetch("/v1/jobs", { method: "POST", body: JSON.stringify({
      scene: "anim", method: "mrcs", width: 32, height: 24, vpls: 300, rows: 20, columns: 40,
      visibility: "raytrace", frame_start: 2, frame_end: 4 }) }).then((r) => r.json()));
    if (!fj.id) fail("frames job not accepted: " + JSON.stringify(fj));
    await go("#/job/" + fj.id, "#frames button.frame");
    await waitState("done");
    await page.waitForFunction(() => document.querySelectorAll("#frames button.frame[data-state=done]").length === 3 &&
      /^Frames 3 of 3 done/.test(document.getElementById("frames-done").textContent), null, { timeout: 15000 });
    const nums = await page.evaluate(() => [...document.querySelectorAll("#frames button.frame")].map((b) => b.dataset.frame).join(","));
    if (nums !== "2,3,4") fail("frame buttons " + nums);
    await page.click("#frames button.frame[data-frame='3']");
    await page.waitForFunction(() => { const i = document.getElementById("live");
      return /\/frames\/3\/image\.png\?v=\d+/.test(i.getAttribute("src") || "") && i.complete && i.naturalWidth === 32 && !i.hidden; },
      null, { timeout: 15000 });
    const dl = await page.getAttribute("#dl-exr", "href");
    if (!/\/v1\/jobs\/[\w-]+\/frames\/3\/image\.exr$/.test(dl)) fail("frame 3's EXR link: " + dl);
    if (await page.getAttribute("#frames button.frame[data-frame='3']", "aria-pressed") !== "true") fail("frame 3 not pressed");
    await shot("frames.png");
    await page.click("#frame-latest");
    await page.waitForFunction(() => /\/v1\/jobs\/[\w-]+\/image\.png/.test(document.getElementById("live").getAttribute("src") || ""),
      null, { timeout: 15000 });
    log(`frames job ${fj.id}: strip 2,3,4 done, frame 3 shown and its EXR linked, back to the latest`);

    if (errors.length) fail("console errors:\n  " + errors.join("\n  "));
  } catch (e) {
    let seen = "";
    try {
      seen = JSON.stringify(await page.evaluate(async () => ({
        url: location.href, view: document.body.dataset.view, state: document.body.dataset.state,
        jobs: (await (await fetch("/v1/jobs")).json()).jobs.map((j) => [j.id, j.params.method, j.state, j.progress]) })));
      await page.screenshot({ path: path.join(out, "failure.png"), fullPage: true });
    } catch (e2) {
      seen = "(page not readable: " + e2.message + ")";
    }
    console.error("browser test: " + e.message + "\nbrowser test: at the failure: " + seen +
                  (errors.length ? "\nbrowser test: console errors: " + errors.join("; ") : ""));
    rc = 1;
  } finally {
    fs.writeFileSync(path.join(out, "results.json"), JSON.stringify(results, null, 1));
    await ctx.close();
  }
  process.exit(rc);
})();
