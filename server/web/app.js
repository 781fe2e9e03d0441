// app.js -- the lumatrixd web console (see index.html).
//
// One hash route per view: #/jobs (every job, live), #/job/ID (one job:
// live image, exposure, zoom, pixel inspector, parameters, stage times,
// progress plot, downloads, who ran it, its event log), #/compare?a=ID&b=ID
// (two images, their scaled difference and relative RMS error),
// #/new[?from=ID] (the submit form, built from GET /v1/params: the
// daemon's defaults and ranges, none kept here), #/scenes (library and
// uploads, previews, upload), #/workers (the farm's heartbeats).
//
// A view owns its connections (EventSource feeds, the multipart <img>,
// timers) and lists how to close them in `view.cleanups`; leaving the view
// closes them all, so the browser's six connections per host are never
// used up by views no longer shown.  Radiance values (the inspector, the
// compare view's error) come from the float image (image.f32), never from
// the 8-bit PNG.
"use strict";

const $ = (sel, root) => (root || document).querySelector(sel);
const FINISHED = ["done", "failed", "cancelled"];
// The stages come from GET /v1/params ("stages"); the bar draws those with a colour.
const STAGE_COLOURS = { load: "#8c8c8c", vpls: "#b07aa1", gbuffer: "#9c755f", oracle_setup: "#bab0ac",
                        rows: "#f28e2b", clustering: "#e15759", columns: "#4e79a7" };
const LABELS = {
  scene: "Scene", method: "Method", width: "Width (px)", height: "Height (px)", vpls: "VPLs",
  seed: "Seed", visibility: "Visibility", cube_size: "Shadow cube size (px)",
  dmin: "Clamping distance dmin", exposure: "PNG exposure (stops)", rows: "Rows",
  columns: "Columns", passes: "Passes", time_limit: "Time limit (s)",
  target_error: "Target error (relative RMS)", slices: "Slices",
  neighbours: "Neighbour slices", shadowmaps: "Shadow maps", clusters: "Clusters",
  sample_fraction: "Sampled fraction", adaptive_fraction: "Adaptive fraction",
  basis_rows: "Basis rows per slice", paths: "Paths per gather point and pass",
};
// what each method is (the fields' help and defaults come from the daemon)
const HINTS = {
  reference: "every VPL, brute force", mrcs: "matrix row-column sampling",
  importance: "VPLs drawn in proportion to power", lightslice: "Ou and Pellacini 2011",
  visclust: "Davidovic et al. 2010", clustvis: "Dong et al. 2009",
  completion: "sparse visibility, low-rank recovery (rays)",
  pathtrace: "the ground truth: a path tracer (rays)",
};
const TRANSPARENT = "data:image/gif;base64,R0lGODlhAQABAIAAAAAAAP///yH5BAEAAAAALAAAAAABAAEAAAIBRAA7";

let view = { cleanups: [] };
let paramsDesc = null;

// --- small helpers ---

function h(tag, attrs, ...kids) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === undefined || v === null || v === false) continue;
    if (k === "class") e.className = v;
    else if (k === "text") e.textContent = v;
    else if (k === "style") e.style.cssText = v; // CSSOM: the page's CSP has no 'unsafe-inline'
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v === true ? "" : v);
  }
  for (const c of kids.flat()) if (c !== null && c !== undefined && c !== false)
    e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return e;
}

function secs(s) {
  if (s === undefined || s === null) return "-";
  if (s < 1) return (s * 1000).toFixed(0) + " ms";
  if (s < 120) return s.toFixed(s < 10 ? 2 : 1) + " s";
  return Math.floor(s / 60) + " min " + Math.round(s % 60) + " s";
}

// The render's estimate of its own error (the job document's
// estimated_error: null before the second pass and for methods without
// passes), and what ended the passes once it is done.
function estText(j) {
  if (j.estimated_error === null || j.estimated_error === undefined) return "";
  let t = "estimated error " + (100 * j.estimated_error).toFixed(2) + " %";
  if (j.params && j.params.target_error > 0) t += " (target " + (100 * j.params.target_error).toFixed(2) + " %)";
  if (j.stopped_by) t += ", ended by " + j.stopped_by.replace("_", " ");
  return t;
}

function pctText(j) {
  const e = estText(j);
  const f = j.frames ? " · frames " + j.frames_done + "/" + j.frames.length : "";
  return " " + Math.round(j.progress * 100) + "%" + f + (e ? " · " + e : "");
}

function elapsed(j) {
  const s = j.seconds || {};
  return s.running !== undefined ? s.running : s.queued;
}

// Access control: a daemon started with --token-file answers 401 without
// "Authorization: Bearer TOKEN".  The page then asks for the token once
// and keeps it in sessionStorage (this tab only, gone when it closes).
// api() sends it on every fetch; what the browser loads by itself
// (EventSource, <img>, download links) cannot send headers, so those
// URLs carry it as ?access_token= (the daemon takes it only on
// /stream, /events, /image.* and /stats.json).
const TOKEN_KEY = "lumatrix-token";
function token() { return sessionStorage.getItem(TOKEN_KEY) || ""; }
// The token is asked in a form at the top of the page (#token-form), once
// for every request that met the 401 at the same time; it says whether
// the token was missing or refused.  Dismissed: those requests get their
// 401, and the views say so.
let tokenAsk = null;
function askToken(refused) {
  if (tokenAsk) return tokenAsk;
  tokenAsk = new Promise((resolve) => {
    const input = h("input", { type: "password", id: "token-input", autocomplete: "off", size: 40,
                               "aria-label": "access token" });
    const done = (t) => { box.remove(); tokenAsk = null; resolve(t); };
    const box = h("form", { id: "token-form", class: "card token",
                            onsubmit: (e) => { e.preventDefault(); done(input.value.trim() || null); } },
      h("p", { id: "token-message", role: "alert",
               text: refused ? "That token was refused (401). Enter another access token."
                             : "This daemon needs an access token (its --token-file)." }),
      h("label", { for: "token-input", text: "Token " }), input, " ",
      h("button", { type: "submit", class: "primary", id: "token-ok", text: "Use token" }), " ",
      h("button", { type: "button", id: "token-cancel", text: "Not now", onclick: () => done(null) }));
    $("#main").prepend(box);
    input.focus();
  });
  return tokenAsk;
}
async function api(url, opts) {
  for (let tries = 0; ; tries++) {
    const o = Object.assign({}, opts || {});
    o.headers = Object.assign({}, o.headers || {});
    if (token()) o.headers["Authorization"] = "Bearer " + token();
    const r = await fetch(url, o);
    if (r.status !== 401 || tries > 2) return r;
    const t = await askToken(!!token());
    if (!t) return r;
    sessionStorage.setItem(TOKEN_KEY, t);
  }
}
// What a refused or failed request means, for a view's message.
function failWords(r, what) {
  if (r.status === 401) return "Cannot " + what + ": no valid access token (401). " +
    "Reload the page to enter one.";
  if (r.status === 403) return "Cannot " + what + ": this token may only read (403).";
  return "Cannot " + what + ": " + ((r.body && r.body.error) || "error " + r.status) + ".";
}
function clock(t) { // seconds since the epoch -> local HH:MM:SS
  if (!t) return "-";
  const d = new Date(t * 1000);
  return d.toLocaleTimeString([], { hour12: false });
}
// Seconds left, from the progress so far at its rate, or null.
function eta(j) {
  if (j.state !== "running" || !(j.progress > 0.02) || !j.seconds || !j.seconds.running) return null;
  return j.seconds.running * (1 - j.progress) / j.progress;
}
function withToken(u) {
  const t = token();
  return t ? u + (u.includes("?") ? "&" : "?") + "access_token=" + encodeURIComponent(t) : u;
}

function jobImage(j, exposure, extra) {
  let u = "/v1/jobs/" + j.id + "/image.png?v=" + j.version;
  if (exposure !== undefined && exposure !== null) u += "&exposure=" + exposure;
  return withToken(u + (extra || ""));
}

async function getJSON(url, opts) {
  const r = await api(url, opts);
  let body = null;
  try { body = await r.json(); } catch (e) { body = { error: "not JSON (" + r.status + ")" }; }
  return { status: r.status, ok: r.ok, body };
}

// the job's float image, or (frame a number) that animation frame's
async function loadFloat(id, frame) {
  const r = await api("/v1/jobs/" + id + (frame === undefined || frame === null ? "" : "/frames/" + frame) + "/image.f32");
  if (!r.ok) return null;
  return { width: +r.headers.get("X-Image-Width"), height: +r.headers.get("X-Image-Height"),
           version: +r.headers.get("X-Image-Version"), rgb: new Float32Array(await r.arrayBuffer()) };
}

async function loadParams() {
  if (!paramsDesc) {
    const r = await getJSON("/v1/params");
    if (!r.ok) throw new Error("GET /v1/params: " + r.status);
    paramsDesc = r.body;
  }
  return paramsDesc;
}

function stateCell(j) {
  return h("span", { class: "state " + j.state, text: j.state + (j.state === "running" ? " (" + j.stage + ")" : "") +
                     (j.cancel_requested ? ", cancelling" : "") });
}

// Words for a job's end, or "" while it runs.
function endWords(j) {
  if (j.state === "failed") return "This job failed: " + (j.error || "no reason given") + ".";
  if (j.state === "cancelled") return j.error ? "Cancelled: " + j.error + "." : "Cancelled before it finished.";
  return "";
}

// Coalesces bursts of updates (SSE sends one per batch of columns) into one
// render per animation frame.
function throttle(fn) {
  let pending = null;
  return (arg) => {
    const first = pending === null;
    pending = arg;
    if (first) requestAnimationFrame(() => { const a = pending; pending = null; fn(a); });
  };
}

function watchJob(id, onJob) {
  const es = new EventSource(withToken("/v1/jobs/" + id + "/events"));
  const on = (e) => onJob(JSON.parse(e.data));
  es.addEventListener("progress", on);
  // The end carries the final state with its final event (on a farm the
  // worker stores both in one script: tests/test_farm_mirror.c); the
  // document is read once more a second later all the same, belt and
  // braces for whatever the mirror applies after the end.
  es.addEventListener("end", (e) => {
    on(e);
    es.close();
    const t = setTimeout(async () => {
      const r = await getJSON("/v1/jobs/" + id);
      if (r.ok) onJob(r.body);
    }, 1000);
    view.cleanups.push(() => clearTimeout(t));
  });
  view.cleanups.push(() => es.close());
  return es;
}

async function cancelJob(id) {
  await api("/v1/jobs/" + id, { method: "DELETE" });
}
// A finished job again, as it ran (POST .../requeue): opens the new job.
async function requeueJob(id) {
  const r = await getJSON("/v1/jobs/" + id + "/requeue", { method: "POST" });
  if (r.ok) location.hash = "#/job/" + r.body.id;
  else alertBox(failWords(r, "requeue " + id));
}
function alertBox(text) {
  const p = h("p", { class: "error", role: "alert", id: "action-error", text });
  $("#main").prepend(p);
  setTimeout(() => p.remove(), 8000);
}

// --- the jobs view ---

async function viewJobs(main) {
  main.append(h("h2", { text: "Jobs" }));
  const bar = h("div", { class: "toolbar" },
    h("a", { class: "button primary", href: "#/new", text: "New job" }),
    h("button", { type: "button", id: "compare-selected", disabled: true, text: "Compare selected",
                  onclick: () => { const ids = selected(); location.hash = "#/compare?a=" + ids[0] + "&b=" + ids[1]; } }),
    h("span", { class: "muted", id: "compare-hint", text: "Tick two finished jobs to compare them." }));
  const box = h("div", { class: "card", id: "jobs" });
  main.append(bar, box);
  const rows = new Map(); // id -> { tr, job, thumbAt }
  const feeds = new Map();
  const sel = new Set();
  const selected = () => [...sel];
  const updateSel = () => {
    const b = $("#compare-selected");
    b.disabled = sel.size !== 2;
    $("#compare-hint").textContent = sel.size === 2 ? "The second ticked job is the reference." :
      "Tick two finished jobs to compare them.";
  };

  function row(j) {
    const fin = FINISHED.includes(j.state);
    const thumb = j.version > 0 ? h("img", { class: "thumb", alt: "image of " + j.id, src: jobImage(j) })
                                : h("div", { class: "thumb none", text: j.state === "queued" ? "queued" : "no image" });
    const tick = h("input", { type: "checkbox", "aria-label": "select " + j.id + " to compare",
                              disabled: j.state !== "done", checked: sel.has(j.id),
                              onchange: (e) => { e.target.checked ? sel.add(j.id) : sel.delete(j.id); updateSel(); } });
    return h("tr", { "data-id": j.id, "data-state": j.state },
      h("td", {}, tick),
      h("td", {}, thumb),
      h("td", {}, h("a", { href: "#/job/" + j.id, text: j.id })),
      h("td", { text: j.scene }),
      h("td", { text: j.params.method }),
      h("td", {}, stateCell(j)),
      h("td", {}, h("progress", { max: 1, value: j.progress, "aria-label": "progress of " + j.id }),
        h("span", { text: pctText(j) })),
      h("td", { class: "num", text: secs(elapsed(j)) }),
      h("td", { class: "num eta", text: eta(j) === null ? "-" : secs(eta(j)) }),
      h("td", { class: "worker", text: j.worker || "-" }),
      h("td", { class: "owner", text: j.owner || "-" }),
      h("td", { class: "submitted", text: clock(j.created) }),
      h("td", { class: "num deliveries", text: j.deliveries || 0 }),
      h("td", {},
        fin ? null : h("button", { type: "button", class: "cancel", text: "Cancel", "aria-label": "cancel " + j.id,
                                   onclick: () => cancelJob(j.id) }),
        fin ? h("button", { type: "button", class: "delete", text: "Delete", "aria-label": "delete " + j.id,
                            onclick: async () => { await cancelJob(j.id); refresh(); } }) : null,
        fin ? h("button", { type: "button", class: "requeue", text: "Requeue", "aria-label": "requeue " + j.id,
                            onclick: () => requeueJob(j.id) }) : null, " ",
        h("a", { class: "button again", href: "#/new?from=" + j.id, text: "Again…",
                 "aria-label": "submit " + j.id + " again with changes" })));
  }

  // A row is rebuilt when its job changes state; in between, its cells are
  // updated in place, so its buttons stay put under the pointer and focus.
  function put(j) {
    const old = rows.get(j.id);
    const now = performance.now();
    if (old && old.job.state === j.state && old.job.version > 0 === j.version > 0) {
      const c = old.tr.children;
      c[5].replaceChildren(stateCell(j));
      c[6].firstChild.value = j.progress;
      c[6].lastChild.textContent = pctText(j);
      c[7].textContent = secs(elapsed(j));
      c[8].textContent = eta(j) === null ? "-" : secs(eta(j));
      c[9].textContent = j.worker || "-";
      c[12].textContent = j.deliveries || 0;
      // a new thumbnail at most every 2 s while versions stream in
      const img = c[1].firstChild;
      if (j.version !== old.job.version && now - old.thumbAt >= 2000 && img.tagName === "IMG") {
        img.src = jobImage(j);
        old.thumbAt = now;
      }
      old.job = j;
      return old.tr;
    }
    const tr = row(j);
    rows.set(j.id, { tr, job: j, thumbAt: now });
    if (old) old.tr.replaceWith(tr);
    return tr;
  }

  function follow(j) {
    if (FINISHED.includes(j.state) || feeds.has(j.id) || feeds.size >= 3) return;
    const update = throttle(put);
    const es = watchJob(j.id, (nj) => { update(nj); if (FINISHED.includes(nj.state)) { feeds.delete(nj.id); refresh(); } });
    feeds.set(j.id, es);
  }

  async function refresh() {
    const r = await getJSON("/v1/jobs");
    if (!r.ok) {
      box.replaceChildren(h("p", { class: "error", id: "jobs-error", role: "alert", text: failWords(r, "list the jobs") }));
      return;
    }
    const jobs = r.body.jobs;
    if (!jobs.length) {
      box.replaceChildren(h("div", { class: "empty", id: "jobs-empty" },
        h("p", { text: "No jobs yet." }),
        h("p", {}, "Render one from ", h("a", { href: "#/new", text: "New job" }),
          ", or look at the ", h("a", { href: "#/scenes", text: "scenes" }), " first.")));
      return;
    }
    let table = $("table", box);
    if (!table) {
      table = h("table", {}, h("thead", {}, h("tr", {},
        h("th", {}, h("span", { class: "sr-only", text: "select" })), h("th", { text: "image" }), h("th", { text: "job" }),
        h("th", { text: "scene" }), h("th", { text: "method" }), h("th", { text: "state" }),
        h("th", { text: "progress" }), h("th", { class: "num", text: "elapsed" }), h("th", { class: "num", text: "ETA" }),
        h("th", { text: "worker" }), h("th", { text: "owner" }), h("th", { text: "submitted" }),
        h("th", { class: "num", text: "deliveries" }), h("th", { text: "actions" }))),
        h("tbody"));
      box.replaceChildren(table);
    }
    const tbody = $("tbody", table);
    const live = new Set(jobs.map((j) => j.id));
    for (const [id, r] of rows) if (!live.has(id)) { r.tr.remove(); rows.delete(id); sel.delete(id); }
    jobs.forEach((j, i) => {
      const tr = put(j);
      if (tbody.children[i] !== tr) tbody.insertBefore(tr, tbody.children[i] || null);
      follow(j);
    });
    updateSel();
  }
  await refresh();
  const t = setInterval(refresh, 5000); // jobs submitted elsewhere
  view.cleanups.push(() => clearInterval(t));
}

// --- the job view ---

function stageBar(j) {
  const s = j.seconds || {};
  const parts = [];
  for (const k of (paramsDesc && paramsDesc.stages) || [])
    if (k in STAGE_COLOURS && s[k] > 0) parts.push([k, s[k]]);
  const total = parts.reduce((a, p) => a + p[1], 0);
  if (!total) return h("p", { class: "muted", text: "No stage has finished yet." });
  const bar = h("div", { class: "stagebar", role: "img",
                         "aria-label": parts.map((p) => p[0] + " " + secs(p[1])).join(", ") });
  for (const [k, v] of parts)
    bar.append(h("span", { title: k + ": " + secs(v), style: "width:" + (100 * v / total) + "%;background:" + STAGE_COLOURS[k] }));
  const legend = h("div", { class: "legend" },
    parts.map(([k, v]) => h("span", {}, h("i", { style: "background:" + STAGE_COLOURS[k] }),
                                  k + " " + secs(v) + " (" + Math.round(100 * v / total) + "%)")),
    s.device_wait > 0.01 ? h("span", { class: "muted", id: "device-wait",
      text: "of which " + secs(s.device_wait) + " waiting for a render context (other jobs held it)" }) : null);
  return h("div", {}, bar, legend);
}

// Progress over time from the job's timeline ([t, progress, version]), with
// a tick where each new image version arrived.
function progressPlot(j) {
  const tl = j.timeline || [];
  const W = 320, H = 150, L = 34, B = 22, T = 8, R = 8;
  const ns = "http://www.w3.org/2000/svg";
  const s = (tag, a) => { const e = document.createElementNS(ns, tag); for (const k in a) e.setAttribute(k, a[k]); return e; };
  const svg = s("svg", { class: "plot", viewBox: "0 0 " + W + " " + H, role: "img" });
  const tmax = Math.max(0.001, ...tl.map((p) => p[0]));
  const x = (t) => L + (W - L - R) * t / tmax, y = (p) => T + (H - T - B) * (1 - p);
  svg.append(s("rect", { x: L, y: T, width: W - L - R, height: H - T - B, fill: "none", stroke: "#d7dbe0" }));
  for (const p of [0, 0.5, 1]) {
    const t = s("text", { x: L - 4, y: y(p) + 3, "text-anchor": "end" }); t.textContent = Math.round(p * 100) + "%"; svg.append(t);
  }
  for (const f of [0, 0.5, 1]) {
    const t = s("text", { x: x(f * tmax), y: H - 6, "text-anchor": f === 0 ? "start" : f === 1 ? "end" : "middle" });
    t.textContent = secs(f * tmax); svg.append(t);
  }
  let prev = 0;
  for (const p of tl) if (p[2] !== prev) {
    prev = p[2];
    svg.append(s("line", { x1: x(p[0]), x2: x(p[0]), y1: T, y2: H - B, stroke: "#cfd8e6" }));
  }
  if (tl.length) svg.append(s("polyline", { fill: "none", stroke: "#2456a6", "stroke-width": 2,
    points: tl.map((p) => x(p[0]).toFixed(1) + "," + y(p[1]).toFixed(1)).join(" ") }));
  svg.setAttribute("aria-label", "progress over time: " + (tl.length ? Math.round(100 * tl[tl.length - 1][1]) +
                   "% after " + secs(tmax) : "no points yet") + "; vertical lines: new images");
  return svg;
}

async function viewJob(main, id) {
  await loadParams().catch(() => null); // the stage names of the stage bar
  let r = await getJSON("/v1/jobs/" + id);
  if (!r.ok) {
    main.append(h("h2", { text: "Job " + id }), h("p", { class: "error", text: r.body.error || "no such job" }),
                h("p", {}, h("a", { href: "#/jobs", text: "Back to the jobs" })));
    return;
  }
  let job = r.body;
  let exposure = job.exposure !== undefined ? job.exposure : 0;
  let zoom = "fit";
  let streaming = false, shownVersion = 0, floatImg = null, floatLoading = null;
  // a frames job: the animation frame shown (null: the job's image, the frame rendered last)
  let selFrame = null;
  const frameOf = (n) => (job.frames || []).find((f) => f.frame === n);
  const frameBase = () => "/v1/jobs/" + id + (selFrame === null ? "" : "/frames/" + selFrame);

  const img = h("img", { id: "live", alt: "the image of " + id, hidden: true });
  const placeholder = h("div", { class: "placeholder", id: "waiting", text: "Waiting for the first image…" });
  const viewer = h("div", { class: "viewer fit", id: "viewer" }, placeholder, img);
  const expoRange = h("input", { type: "range", id: "exposure", min: -10, max: 10, step: 0.25, value: exposure });
  const expoNum = h("input", { type: "number", id: "exposure-num", min: -64, max: 64, step: 0.25, value: exposure,
                               style: "width:5em", "aria-label": "exposure in stops" });
  const zoomFit = h("button", { type: "button", id: "zoom-fit", "aria-pressed": "true", text: "Fit" });
  const zoom11 = h("button", { type: "button", id: "zoom-1", "aria-pressed": "false", text: "1:1" });
  const ix = h("input", { type: "number", id: "inspect-x", min: 0, style: "width:5em" });
  const iy = h("input", { type: "number", id: "inspect-y", min: 0, style: "width:5em" });
  const inspector = h("div", { class: "inspector", id: "inspector", "aria-live": "polite" },
                      "Hover the image, or type a pixel's x and y.");
  const head = h("div", {});
  const endBox = h("div", { id: "job-error" });
  const paramsBox = h("div"), stagesBox = h("div"), plotBox = h("div");
  const whoBox = h("div"), eventsBox = h("div", { id: "events" });
  const side = h("div", {}, h("h3", { text: "Who and where" }), whoBox,
                 h("h3", { text: "Parameters" }), paramsBox, h("h3", { text: "Stage times" }), stagesBox,
                 h("h3", { text: "Progress over time" }), plotBox, h("h3", { text: "Event log" }), eventsBox);
  const downloads = h("div", { class: "toolbar" });
  const framesBox = h("div", { class: "toolbar frames", id: "frames", role: "group", "aria-label": "animation frames", hidden: true });
  main.append(h("h2", {}, "Job ", h("span", { id: "job-id", text: id })), head, endBox,
    h("div", { class: "grid2" },
      h("div", {},
        h("div", { class: "toolbar" },
          h("label", { for: "exposure", text: "Exposure" }), expoRange, expoNum, h("span", { class: "muted", text: "stops" }),
          h("span", { role: "group", "aria-label": "zoom" }, zoomFit, " ", zoom11)),
        framesBox, viewer,
        h("div", { class: "toolbar" },
          h("label", { for: "inspect-x", text: "Pixel x" }), ix, h("label", { for: "inspect-y", text: "y" }), iy, inspector),
        downloads),
      side));

  function setSrc() {
    if (selFrame !== null) { // one animation frame: its latest version, refreshed as versions come
      const f = frameOf(selFrame);
      streaming = false;
      if (!f || !f.version) {
        img.hidden = true;
        placeholder.hidden = false;
        placeholder.textContent = "Frame " + selFrame + " is not rendered yet (" + (f ? f.state : "?") + ").";
        img.removeAttribute("src");
        return;
      }
      const u = withToken(frameBase() + "/image.png?v=" + f.version + "&exposure=" + exposure);
      if (img.getAttribute("src") !== u) img.src = u;
      img.dataset.exposure = String(exposure);
      return;
    }
    if (!FINISHED.includes(job.state)) {
      if (!streaming || img.dataset.exposure !== String(exposure)) {
        img.src = withToken("/v1/jobs/" + id + "/stream?exposure=" + exposure);
        img.dataset.exposure = String(exposure);
        streaming = true;
      }
    } else if (job.version > 0) {
      const u = jobImage(job, exposure);
      if (img.getAttribute("src") !== u) img.src = u;
      img.dataset.exposure = String(exposure);
      streaming = false;
    }
  }
  img.addEventListener("load", () => {
    img.hidden = false;
    placeholder.hidden = true;
    img.classList.toggle("small", img.naturalWidth < 320);
    shownVersion = Math.max(shownVersion, job.version);
    if (!document.body.dataset.firstImage) document.body.dataset.firstImage = String(performance.now());
  });
  view.cleanups.push(() => { img.src = TRANSPARENT; });

  function setExposure(v) {
    v = Math.max(-64, Math.min(64, +v));
    if (!isFinite(v)) return;
    exposure = v;
    expoRange.value = v;
    expoNum.value = v;
    streaming = false; // the stream restarts at the new exposure
    setSrc();
    renderDownloads();
  }
  expoRange.addEventListener("input", () => setExposure(expoRange.value));
  expoNum.addEventListener("change", () => setExposure(expoNum.value));
  const setZoom = (z) => {
    zoom = z;
    viewer.classList.toggle("fit", z === "fit");
    zoomFit.setAttribute("aria-pressed", String(z === "fit"));
    zoom11.setAttribute("aria-pressed", String(z !== "fit"));
  };
  zoomFit.addEventListener("click", () => setZoom("fit"));
  zoom11.addEventListener("click", () => setZoom("1"));

  async function floatImage() {
    const want = selFrame === null ? job.version : (frameOf(selFrame) || {}).version;
    if (floatImg && floatImg.frame === selFrame && floatImg.version >= want) return floatImg;
    const fr = selFrame;
    if (!floatLoading) floatLoading = loadFloat(id, fr).then((f) => { if (f) f.frame = fr; return f; }).then((f) => { floatImg = f || floatImg; floatLoading = null; return floatImg; });
    return floatLoading;
  }
  async function inspect(x, y) {
    const f = await floatImage();
    if (!f) { inspector.textContent = "No image yet."; return; }
    if (!(x >= 0 && y >= 0 && x < f.width && y < f.height)) {
      inspector.textContent = "Outside the image (" + f.width + " x " + f.height + ").";
      return;
    }
    const k = 3 * (y * f.width + x), v = [f.rgb[k], f.rgb[k + 1], f.rgb[k + 2]];
    const scale = Math.pow(2, exposure);
    const srgb = (c) => { c = Math.max(0, Math.min(1, c * scale)); return Math.round(255 * (c <= 0.0031308 ? 12.92 * c : 1.055 * Math.pow(c, 1 / 2.4) - 0.055)); };
    inspector.replaceChildren(
      h("span", { class: "swatch", style: "background:rgb(" + v.map(srgb).join(",") + ")" }), " ",
      h("span", { id: "inspect-value", "data-x": x, "data-y": y, "data-version": f.version,
                  "data-rgb": v.map((c) => c.toPrecision(9)).join(" ") },
        "(" + x + ", " + y + "): R " + v[0].toPrecision(5) + "  G " + v[1].toPrecision(5) + "  B " + v[2].toPrecision(5)),
      h("span", { class: "muted", text: " W/sr/m² (image v" + f.version + ")" }));
  }
  img.addEventListener("mousemove", (e) => {
    const x = Math.floor(e.offsetX * img.naturalWidth / img.clientWidth);
    const y = Math.floor(e.offsetY * img.naturalHeight / img.clientHeight);
    ix.value = x; iy.value = y;
    inspect(x, y);
  });
  const typed = () => { if (ix.value !== "" && iy.value !== "") inspect(+ix.value, +iy.value); };
  ix.addEventListener("input", typed);
  iy.addEventListener("input", typed);

  let downloadsShown = "";
  function renderDownloads() {
    const f = selFrame === null ? null : frameOf(selFrame);
    const ver = f ? f.version : selFrame === null ? job.version : 0;
    const done = ver > 0;
    const key = done + " " + exposure + " " + selFrame + " " + (FINISHED.includes(job.state) ? ver : "");
    if (key === downloadsShown) return;
    downloadsShown = key;
    const name = id + (selFrame === null ? "" : "_" + String(selFrame).padStart(4, "0"));
    const png = selFrame === null ? jobImage(job, exposure) : withToken(frameBase() + "/image.png?v=" + ver + "&exposure=" + exposure);
    downloads.replaceChildren(h("span", { class: "muted", text: "Download:" }),
      done ? h("a", { class: "button", id: "dl-exr", href: withToken(frameBase() + "/image.exr"), download: name + ".exr", text: "EXR" }) : null,
      done ? h("a", { class: "button", id: "dl-png", href: png, download: name + ".png", text: "PNG" }) : null,
      h("a", { class: "button", id: "dl-stats", href: withToken("/v1/jobs/" + id + "/stats.json"), download: id + "-stats.json", text: "stats JSON" }));
  }

  // a frames job's strip: "Latest" (the job's image) and a button per
  // animation frame, its state in data-state; built once, updated in place
  let frameBtns = null, latestBtn = null, framesText = null;
  function pickFrame(n) {
    selFrame = n;
    floatImg = null;
    renderFrames();
    renderDownloads();
    setSrc();
  }
  // the frames table: state, version, estimate, time per frame; playback
  // of the finished frames; every frame in one archive (frames.tar)
  let framesTable = null, playTimer = null;
  function playFrames(btn) {
    if (playTimer) { clearInterval(playTimer); playTimer = null; btn.textContent = "Play"; return; }
    btn.textContent = "Stop";
    playTimer = setInterval(() => {
      const done = (job.frames || []).filter((f) => f.state === "done").map((f) => f.frame);
      if (!done.length) return;
      const k = done.indexOf(selFrame);
      pickFrame(done[(k + 1) % done.length]);
    }, 250);
    view.cleanups.push(() => clearInterval(playTimer));
  }
  async function downloadFrames() {
    const r = await api("/v1/jobs/" + id + "/frames.tar");
    if (!r.ok) { alertBox("Cannot download the frames: " + r.status); return; }
    const url = URL.createObjectURL(await r.blob());
    const a = h("a", { href: url, download: id + "-frames.tar" });
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 10000);
  }
  function renderFramesTable() {
    if (!framesTable) {
      const play = h("button", { type: "button", id: "frames-play", text: "Play", onclick: (e) => playFrames(e.target) });
      const all = h("button", { type: "button", id: "frames-download", text: "Download all frames (.tar)",
                                onclick: downloadFrames });
      framesTable = h("div", { id: "frames-table" }, h("div", { class: "toolbar" }, play, all), h("table", {},
        h("thead", {}, h("tr", {}, ["frame", "state", "version", "estimated error", "render time"].map((t) => h("th", { text: t })))),
        h("tbody")));
      framesBox.after(framesTable);
    }
    $("tbody", framesTable).replaceChildren(...job.frames.map((f) => h("tr", { "data-frame": f.frame, "data-state": f.state },
      h("td", {}, h("a", { href: "javascript:void 0", text: String(f.frame), onclick: () => pickFrame(f.frame) })),
      h("td", { text: f.state }), h("td", { class: "num", text: f.version || 0 }),
      h("td", { class: "num", text: f.estimated_error === null || f.estimated_error === undefined ? "-" :
                (100 * f.estimated_error).toFixed(2) + " %" }),
      h("td", { class: "num", text: f.seconds !== undefined ? secs(f.seconds) :
                f.stats && f.stats.t_total !== undefined ? secs(f.stats.t_total) : "-" }))));
  }
  function renderFrames() {
    if (!job.frames) return;
    renderFramesTable();
    if (!frameBtns) {
      framesText = h("span", { id: "frames-done" });
      latestBtn = h("button", { type: "button", id: "frame-latest", title: "the job's image: the frame rendered last", text: "Latest", onclick: () => pickFrame(null) });
      frameBtns = job.frames.map((f) => h("button", { type: "button", class: "frame", "data-frame": f.frame, text: String(f.frame), onclick: () => pickFrame(f.frame) }));
      framesBox.replaceChildren(framesText, latestBtn, ...frameBtns);
      framesBox.hidden = false;
    }
    job.frames.forEach((f, k) => {
      const b = frameBtns[k];
      if (!b) return;
      b.dataset.state = f.state;
      b.title = "frame " + f.frame + ": " + f.state + (f.version ? ", image v" + f.version : "") +
        (f.estimated_error !== null && f.estimated_error !== undefined ? ", est. error " + (100 * f.estimated_error).toFixed(2) + " %" : "");
      b.setAttribute("aria-pressed", String(selFrame === f.frame));
    });
    latestBtn.setAttribute("aria-pressed", String(selFrame === null));
    const fin = FINISHED.includes(job.state);
    framesText.textContent = "Frames " + job.frames_done + " of " + job.frames.length + " done" +
      (!fin && job.frame_current !== null && job.frame_current !== undefined ? ", at frame " + job.frame_current : "") + ":";
  }

  // the head is built once and updated in place (its buttons stay put)
  const stateBox = h("span"), progress = h("progress", { id: "progress", max: 1, "aria-label": "progress" });
  const pct = h("span", { id: "pct" }), times = h("span", { class: "muted" });
  const estBox = h("span", { id: "est-error", title: "the render's estimate of its relative RMS error against the reference, from the spread of its passes" });
  const cancelBtn = h("button", { type: "button", id: "cancel", text: "Cancel", onclick: () => cancelJob(id) });
  const requeueBtn = h("button", { type: "button", id: "requeue", text: "Requeue", title: "run it again as it ran",
                                   onclick: () => requeueJob(id) });
  const compareLink = h("a", { class: "button", href: "#/compare?a=" + id, text: "Compare…" });
  head.append(h("div", { class: "toolbar" }, stateBox, progress, pct, estBox, times, cancelBtn, requeueBtn,
    h("a", { class: "button", id: "again", href: "#/new?from=" + id, text: "Submit again with changes" }), compareLink));
  let paramsShown = "";

  function render() {
    const fin = FINISHED.includes(job.state);
    document.body.dataset.state = job.state;
    stateBox.replaceChildren(stateCell(job));
    progress.value = job.progress;
    pct.textContent = Math.round(job.progress * 100) + "%";
    estBox.textContent = estText(job);
    times.textContent = secs(elapsed(job)) + (job.seconds.first_image ? ", first image after " + secs(job.seconds.first_image) : "");
    cancelBtn.hidden = fin;
    requeueBtn.hidden = !fin;
    compareLink.hidden = job.state !== "done";
    const words = endWords(job);
    if (endBox.textContent !== words)
      endBox.replaceChildren(words ? h("p", { class: "error", role: "alert", text: words }) : "");
    const p = job.params;
    const kv = h("dl", { class: "kv", id: "params" }, h("dt", { text: "scene" }), h("dd", {}, h("a", { href: "#/scenes", text: job.scene })));
    for (const [k, v] of Object.entries(p)) {
      let s = typeof v === "number" && !Number.isInteger(v) ? v.toPrecision(4) : String(v);
      if ((k === "dmin" || k === "passes") && !v) s = "(not resolved yet)";
      kv.append(h("dt", { text: k }), h("dd", { text: s }));
    }
    if (job.exposure !== undefined) kv.append(h("dt", { text: "exposure" }), h("dd", { text: job.exposure }));
    if (job.counts) for (const [k, v] of Object.entries(job.counts)) kv.append(h("dt", { text: k + " (done)" }), h("dd", { text: v }));
    const key = JSON.stringify([p, job.exposure, job.counts]);
    if (key !== paramsShown) {
      paramsShown = key;
      paramsBox.replaceChildren(kv);
    }
    const who = h("dl", { class: "kv", id: "who" },
      h("dt", { text: "worker" }), h("dd", { id: "who-worker", text: (job.worker || "not taken yet") +
                                             (job.worker_lost ? " (lost: " + job.worker_lost + ", waiting for another worker)" : "") }),
      h("dt", { text: "deliveries" }), h("dd", { text: job.deliveries || 0 }),
      h("dt", { text: "owner" }), h("dd", { text: job.owner || "-" }),
      h("dt", { text: "submitted" }), h("dd", { text: job.submitted || "-" }),
      h("dt", { text: "ETA" }), h("dd", { text: eta(job) === null ? "-" : secs(eta(job)) }));
    if (job.params_note) who.append(h("dt", { text: "note" }), h("dd", { text: job.params_note }));
    whoBox.replaceChildren(who);
    const evs = job.events || [];
    eventsBox.replaceChildren(h("table", { class: "events" },
      h("thead", {}, h("tr", {}, h("th", { text: "time" }), h("th", { text: "event" }), h("th", { text: "detail" }))),
      h("tbody", {}, evs.map((e) => h("tr", { "data-event": e.event },
        h("td", { text: clock(e.t) }), h("td", { text: e.event }), h("td", { text: e.detail || "" }))))));
    stagesBox.replaceChildren(stageBar(job));
    plotBox.replaceChildren(progressPlot(job));
    if (fin && job.version === 0 && !words) placeholder.textContent = "This job made no image.";
    else if (fin && job.version === 0) placeholder.textContent = "No image.";
    renderFrames();
    renderDownloads();
    setSrc();
  }
  render();
  if (!FINISHED.includes(job.state)) {
    const update = throttle((nj) => { job = nj; render(); });
    watchJob(id, update);
  }
}

// --- the compare view ---

function drawDiff(canvas, a, b, scale, exposure) {
  canvas.width = a.width; canvas.height = a.height;
  const ctx = canvas.getContext("2d");
  const im = ctx.createImageData(a.width, a.height);
  const k = Math.pow(2, exposure) * scale;
  const enc = (c) => { c = Math.max(0, Math.min(1, c * k)); return 255 * (c <= 0.0031308 ? 12.92 * c : 1.055 * Math.pow(c, 1 / 2.4) - 0.055); };
  for (let i = 0, n = a.width * a.height; i < n; i++) {
    for (let c = 0; c < 3; c++) im.data[4 * i + c] = enc(Math.abs(a.rgb[3 * i + c] - b.rgb[3 * i + c]));
    im.data[4 * i + 3] = 255;
  }
  ctx.putImageData(im, 0, 0);
}

// sqrt(sum (I - R)^2) / sqrt(sum R^2) over pixels and channels, as
// `lumatrix compare` (lm_image_rel_rms) computes it.
function relRms(a, ref) {
  let num = 0, den = 0;
  for (let i = 0; i < a.rgb.length; i++) {
    const d = a.rgb[i] - ref.rgb[i];
    num += d * d;
    den += ref.rgb[i] * ref.rgb[i];
  }
  return den === 0 ? (num === 0 ? 0 : Infinity) : Math.sqrt(num) / Math.sqrt(den);
}

async function viewCompare(main, q) {
  main.append(h("h2", { text: "Compare" }));
  const r = await getJSON("/v1/jobs");
  const done = (r.ok ? r.body.jobs : []).filter((j) => j.state === "done");
  if (done.length < 2) {
    main.append(h("div", { class: "card empty", id: "compare-empty" },
      h("p", { text: "Comparing needs two finished jobs of the same size; there " + (done.length === 1 ? "is one" : "are none") + " yet." }),
      h("p", {}, h("a", { href: "#/new", text: "Submit a job" }), ", for instance a fast method and a reference of the same scene.")));
    return;
  }
  const label = (j) => j.id + " - " + j.scene + ", " + j.params.method + ", " + j.params.width + "x" + j.params.height;
  const pick = (idn, val) => h("select", { id: idn }, done.map((j) => h("option", { value: j.id, selected: j.id === val, text: label(j) })));
  // defaults: the newest fast render against the newest reference of its size
  const a = q.get("a") || (done.find((j) => j.params.method !== "reference") || done[0]).id;
  const ja0 = done.find((j) => j.id === a) || done[0];
  const same = (j) => j.id !== a && j.params.width === ja0.params.width && j.params.height === ja0.params.height;
  const b = q.get("b") || (done.find((j) => same(j) && j.params.method === "reference") || done.find(same) ||
                           done.find((j) => j.id !== a)).id;
  const selA = pick("cmp-a", a), selB = pick("cmp-b", b);
  const scale = h("input", { type: "number", id: "diff-scale", min: 1, max: 1000, step: 1, value: 4, style: "width:5em" });
  const result = h("div", { class: "card", id: "compare-result" });
  main.append(h("div", { class: "card toolbar" },
    h("label", { for: "cmp-a", text: "Image" }), selA, h("label", { for: "cmp-b", text: "Reference" }), selB,
    h("label", { for: "diff-scale", text: "Difference ×" }), scale), result);
  let imgs = null;
  async function run() {
    const ja = done.find((j) => j.id === selA.value), jb = done.find((j) => j.id === selB.value);
    history.replaceState(null, "", "#/compare?a=" + ja.id + "&b=" + jb.id);
    result.replaceChildren(h("p", { class: "muted", text: "Loading the float images…" }));
    const [fa, fb] = await Promise.all([loadFloat(ja.id), loadFloat(jb.id)]);
    if (!fa || !fb) { result.replaceChildren(h("p", { class: "error", text: "An image could not be read." })); return; }
    if (fa.width !== fb.width || fa.height !== fb.height) {
      result.replaceChildren(h("p", { class: "error", id: "compare-error",
        text: "The sizes differ (" + fa.width + "x" + fa.height + " and " + fb.width + "x" + fb.height + "): only images of the same size compare." }));
      return;
    }
    imgs = { fa, fb, ja, jb };
    const e = relRms(fa, fb);
    const canvas = h("canvas", { id: "diff", role: "img", "aria-label": "difference image" });
    const speed = ja.seconds.render_total && jb.seconds.render_total ? jb.seconds.render_total / ja.seconds.render_total : null;
    result.replaceChildren(
      h("p", {}, "Relative RMS error of ", h("a", { href: "#/job/" + ja.id, text: ja.id }), " against ",
        h("a", { href: "#/job/" + jb.id, text: jb.id }), ": ",
        h("strong", { id: "rel-rms", "data-value": String(e), text: e.toFixed(6) + " (" + (100 * e).toFixed(2) + " %)" }),
        // render_total includes waiting for a render context behind other jobs
        speed ? h("span", { class: "muted", text: " - render time " + secs(ja.seconds.render_total) + ", the reference's " +
                            secs(jb.seconds.render_total) + " (both with any wait for a render context)" }) : null),
      h("div", { class: "side" },
        h("figure", {}, h("figcaption", { text: "Image: " + ja.id + ", " + ja.params.method }), h("img", { src: jobImage(ja), alt: "image " + ja.id })),
        h("figure", {}, h("figcaption", { text: "Reference: " + jb.id + ", " + jb.params.method }), h("img", { src: jobImage(jb), alt: "reference " + jb.id })),
        h("figure", {}, h("figcaption", { id: "diff-caption", text: "|difference| × " + scale.value }), canvas)));
    drawDiff(canvas, fa, fb, +scale.value, jb.exposure || 0);
  }
  selA.addEventListener("change", run);
  selB.addEventListener("change", run);
  scale.addEventListener("change", () => {
    if (!imgs) return;
    drawDiff($("#diff"), imgs.fa, imgs.fb, +scale.value || 1, imgs.jb.exposure || 0);
    $("#diff-caption").textContent = "|difference| × " + scale.value;
  });
  await run();
}

// --- the submit form ---

function field(name, d, value, onInput) {
  const id = "f-" + name;
  let input;
  if (d.type === "enum") {
    input = h("select", { id, name }, d.values.map((v) => h("option", { value: v, selected: v === value, text: v })));
  } else {
    input = h("input", { id, name, type: "number", min: d.min, max: d.max, step: d.type === "int" ? 1 : "any",
                         value: value === null || value === undefined ? "" : value,
                         placeholder: d.default === null ? (d.placeholder || "the scene's") : null, "aria-describedby": id + "-hint" });
  }
  input.addEventListener("input", () => onInput(name, input.value));
  const def = d.default_text || (d.default !== null && d.default !== undefined ? String(d.default) : null);
  const hint = [d.help, def ? "default " + def : null,
                d.min !== undefined ? "range " + d.min + "…" + d.max : null].filter(Boolean).join("; ");
  return [h("label", { for: id, text: LABELS[name] || name }), input, h("span", { class: "hint", id: id + "-hint", text: hint })];
}

async function viewNew(main, q) {
  main.append(h("h2", { text: "New job" }));
  const [desc, sc] = await Promise.all([loadParams(), getJSON("/v1/scenes")]);
  const scenes = sc.ok ? sc.body.scenes : [];
  let from = null;
  if (q.get("from")) {
    const r = await getJSON("/v1/jobs/" + q.get("from"));
    if (r.ok) from = r.body;
  }
  const user = {}; // values the user typed (or took from a job), by field
  if (from) {
    for (const [k, v] of Object.entries(from.params))
      if (k !== "method" && k !== "visibility" && v && !(k === "passes" && (from.params.time_limit > 0 || from.params.target_error > 0))) user[k] = String(v);
    // a job of the default method without a target error keeps it without
    // one (with no method sent, the daemon would apply the default target)
    if (desc.no_method && from.params.method === desc.default_method && from.params.target_error === 0) user.target_error = "0";
    if (from.exposure !== undefined && q.get("keep_exposure")) user.exposure = String(from.exposure);
  }
  const methods = desc.methods.map((m) => m.name);
  const pickedScene = q.get("scene") || (from && from.scene) || (scenes.find((s) => s.id === "cornell") || scenes[0] || {}).id;
  const form = h("form", { class: "job card", id: "job-form", novalidate: true });
  const sceneSel = h("select", { id: "f-scene", name: "scene" },
    scenes.map((s) => h("option", { value: s.id, selected: s.id === pickedScene, text: s.name + (s.source === "upload" ? " (" + s.id + ")" : "") })));
  const methodSel = h("select", { id: "f-method", name: "method" },
    methods.map((m) => h("option", { value: m, selected: m === ((from && from.params.method) || desc.default_method), text: m })));
  const methodHint = h("span", { class: "hint", id: "f-method-hint" });
  const methodBox = h("fieldset", { id: "method-params" });
  const common = desc.common;
  const onInput = (k, v) => { user[k] = v; if (k === "visibility") showCube(); };
  const commonOrder = ["width", "height", "spp", "vpls", "seed", "visibility", "cube_size", "dmin", "exposure"];
  const commonBox = h("fieldset", { id: "common-params" });
  const val = (k, d) => user[k] !== undefined ? user[k] : (k === "visibility" && from ? from.params.visibility : d.default);
  for (const k of commonOrder) if (common[k]) commonBox.append(...field(k, common[k], val(k, common[k]), onInput));
  const err = h("div", { id: "form-error", role: "alert" });
  form.append(h("label", { for: "f-scene", text: "Scene" }), sceneSel, h("span", { class: "hint", text: scenes.length ? "" : "no scenes" }),
              h("label", { for: "f-method", text: "Method" }), methodSel, methodHint,
              methodBox, h("div", { class: "sep" }), commonBox, h("div", { class: "sep" }),
              h("span"), h("button", { type: "submit", class: "primary", id: "submit", text: "Render" }), err);
  if (from) main.append(h("p", { class: "muted", id: "from-note" }, "Starting from ", h("a", { href: "#/job/" + from.id, text: from.id }),
                          "'s parameters; change what you like and render."));
  main.append(form);

  // The default method's fields as a job that names no method gets them
  // (GET /v1/params "no_method": a target error, rows and columns picked
  // for it); the form then sends no method for it, so the daemon applies
  // exactly that.
  function paramsOf(m) {
    if (!desc.no_method || m.name !== desc.default_method) return m.params;
    const out = {};
    for (const [k, d] of Object.entries(m.params)) {
      if (!(k in desc.no_method)) { out[k] = d; continue; }
      const v = desc.no_method[k];
      out[k] = { ...d, default: v, default_text: v === null ? "automatic (" + desc.no_method.help + ")" : undefined,
                 placeholder: v === null ? "automatic" : undefined };
    }
    return out;
  }
  function showMethod() {
    const m = desc.methods.find((x) => x.name === methodSel.value);
    methodHint.textContent = HINTS[m.name] || "";
    const kids = [];
    for (const [k, d] of Object.entries(paramsOf(m))) kids.push(...field(k, d, val(k, d), onInput));
    if (!kids.length) kids.push(h("span"), h("span", { class: "hint", id: "no-method-params", text: "This method has no parameters of its own." }), h("span"));
    methodBox.replaceChildren(...kids);
  }
  function showCube() {
    const sm = $("#f-visibility").value === (common.cube_size.visibility || "shadowmap");
    for (const e of [$("#f-cube_size"), $("label[for=f-cube_size]"), $("#f-cube_size-hint")]) e.hidden = !sm;
  }
  methodSel.addEventListener("change", showMethod);
  showMethod();
  showCube();

  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    err.replaceChildren();
    for (const e of form.querySelectorAll("[aria-invalid]")) e.removeAttribute("aria-invalid");
    const m = desc.methods.find((x) => x.name === methodSel.value);
    const body = { scene: sceneSel.value };
    if (!desc.no_method || m.name !== desc.default_method) body.method = m.name;
    // a field goes out when typed or taken from a job, or when it differs
    // from the served default (which the daemon applies anyway: passes
    // must stay unset for a time limit to add passes)
    const add = (k, d) => {
      const e = $("#f-" + k);
      if (!e || e.hidden || e.value === "") return;
      if (user[k] === undefined && e.value === String(d.default)) return;
      if (d.type === "enum") { body[k] = e.value; return; }
      body[k] = d.type === "int" ? parseInt(e.value, 10) : parseFloat(e.value);
    };
    const mp = paramsOf(m);
    for (const [k, d] of Object.entries(mp)) add(k, d);
    for (const k of commonOrder) if (common[k]) add(k, common[k]);
    // the served ranges, checked here first (the daemon checks them again)
    const all = { ...common, ...mp };
    for (const [k, v] of Object.entries(body)) {
      const d = all[k];
      if (!d || d.type === "enum") continue;
      const why = !isFinite(v) ? "expected a number" : d.type === "int" && !Number.isInteger(v) ? "expected a whole number" :
                  v < d.min || v > d.max ? v + " out of range (" + d.min + "…" + d.max + ")" : "";
      if (why) {
        err.replaceChildren(h("p", { class: "error", text: "Not submitted: " + (LABELS[k] || k) + ": " + why + "." }));
        const e = $("#f-" + k);
        e.setAttribute("aria-invalid", "true");
        e.focus();
        return;
      }
    }
    const btn = $("#submit"); btn.disabled = true;
    const r = await getJSON("/v1/jobs", { method: "POST", body: JSON.stringify(body), headers: { "Content-Type": "application/json" } });
    btn.disabled = false;
    if (r.status !== 202) {
      err.replaceChildren(h("p", { class: "error", text: "Not submitted: " + (r.body.error || "status " + r.status) }));
      const bad = r.body.field && $("#f-" + (r.body.field === "body" ? "scene" : r.body.field));
      if (bad) { bad.setAttribute("aria-invalid", "true"); bad.focus(); }
      return;
    }
    location.hash = "#/job/" + r.body.id;
  });
}

// --- the scenes view ---

function lightWords(l) {
  if (!l) return "lights: known once loaded";
  const w = [];
  if (l.point) w.push(l.point + " point");
  if (l.spot) w.push(l.spot + " spot");
  if (l.directional) w.push(l.directional + " directional");
  if (l.emissive_triangles) w.push(l.emissive_triangles + " emissive triangles");
  if (l.sun) w.push("sun");
  if (l.sky) w.push("sky");
  return "lights: " + (w.length ? w.join(", ") : "none");
}

async function viewScenes(main) {
  main.append(h("h2", { text: "Scenes" }));
  const status = h("p", { id: "upload-status", role: "status" });
  const file = h("input", { type: "file", id: "upload-file", accept: ".glb,model/gltf-binary" });
  const name = h("input", { type: "text", id: "upload-name", placeholder: "the file's name", maxlength: 100 });
  const drop = h("div", { class: "drop card", id: "drop" },
    h("p", {}, h("label", { for: "upload-file", text: "Upload a .glb scene" }), " ", file),
    h("p", {}, h("label", { for: "upload-name", text: "Name" }), " ", name),
    h("p", { class: "muted", text: "or drop a .glb file here. It is checked by loading it; a preview renders after." }), status);
  const grid = h("div", { class: "scenes", id: "scene-list" });
  main.append(drop, grid);

  async function upload(f) {
    if (!f) return;
    status.textContent = "Uploading " + f.name + " (" + Math.round(f.size / 1024) + " KiB)…";
    const nm = name.value.trim() || f.name.replace(/\.glb$/i, "");
    const r = await getJSON("/v1/scenes?name=" + encodeURIComponent(nm), { method: "POST", body: f });
    if (r.status !== 201) {
      status.replaceChildren(h("span", { class: "error", text: "Not uploaded: " + (r.body.error || "status " + r.status) }));
      return;
    }
    status.textContent = "Uploaded as " + r.body.id + "; rendering a preview.";
    file.value = "";
    await preview(r.body.id, (j) => {
      status.textContent = "Uploaded as " + r.body.id + "; preview " + j.id + " " + j.state + "." + (j.error ? " " + j.error : "");
    });
  }
  file.addEventListener("change", () => upload(file.files[0]));
  drop.addEventListener("dragover", (e) => { e.preventDefault(); drop.classList.add("over"); });
  drop.addEventListener("dragleave", () => drop.classList.remove("over"));
  drop.addEventListener("drop", (e) => { e.preventDefault(); drop.classList.remove("over"); upload(e.dataTransfer.files[0]); });

  // A small, quick render: Embree rays, few VPLs, power-sampled columns.
  async function preview(sceneId, onEnd) {
    const body = { scene: sceneId, method: "importance", width: 128, height: 128, vpls: 4000, columns: 300,
                   visibility: "raytrace" };
    const r = await getJSON("/v1/jobs", { method: "POST", body: JSON.stringify(body), headers: { "Content-Type": "application/json" } });
    if (r.status !== 202) { status.replaceChildren(h("span", { class: "error", text: "Preview not submitted: " + r.body.error })); return; }
    watchJob(r.body.id, throttle((j) => { if (FINISHED.includes(j.state)) { refresh(); if (onEnd) onEnd(j); } }));
    refresh();
  }

  async function refresh() {
    const [s, jr] = await Promise.all([getJSON("/v1/scenes"), getJSON("/v1/jobs")]);
    if (!s.ok) return;
    const jobs = jr.ok ? jr.body.jobs : [];
    grid.replaceChildren(...s.body.scenes.map((sc) => {
      const mine = jobs.filter((j) => j.scene === sc.id);
      const shown = mine.find((j) => j.state === "done");
      const busy = mine.find((j) => !FINISHED.includes(j.state));
      const pic = shown ? h("img", { src: jobImage(shown), alt: "preview of " + sc.name, class: "preview" })
                        : h("div", { class: "noprev", text: busy ? "rendering " + busy.id + "…" : "no render yet" });
      return h("div", { class: "scene card", "data-id": sc.id },
        shown ? h("a", { href: "#/job/" + shown.id, "aria-label": "job " + shown.id }, pic) : pic,
        h("h3", { text: sc.name + (sc.source === "upload" ? " (" + sc.id + ")" : "") }),
        h("div", { class: "muted", text: sc.source + (sc.resident ? ", resident" : ", not loaded") }),
        h("div", { class: "tris", text: sc.triangles ? sc.triangles.toLocaleString("en") + " triangles" : "triangles: known once loaded" }),
        h("div", { class: "lights", text: lightWords(sc.lights) }),
        h("div", { class: "toolbar" },
          h("button", { type: "button", class: "render-preview", disabled: !!busy, text: "Render preview",
                        "aria-label": "render a preview of " + sc.name, onclick: () => preview(sc.id) }),
          h("a", { class: "button", href: "#/new?scene=" + encodeURIComponent(sc.id), text: "New job…" }),
          sc.source === "upload" ? h("button", { type: "button", text: "Delete", "aria-label": "delete " + sc.id,
            onclick: async () => { await api("/v1/scenes/" + sc.id, { method: "DELETE" }); refresh(); } }) : null));
    }));
  }
  await refresh();
}

// --- the workers view ---

async function viewWorkers(main) {
  main.append(h("h2", { text: "Workers" }),
    h("p", { class: "muted", text: "Each farm worker's heartbeat (GET /v1/workers); a worker silent for three heartbeats is lost, and its job goes to another at once." }));
  const box = h("div", { class: "card", id: "workers" });
  main.append(box);
  async function refresh() {
    const r = await getJSON("/v1/workers");
    if (!r.ok) {
      box.replaceChildren(h("p", { class: "error", id: "workers-error", role: "alert", text: failWords(r, "list the workers") }));
      return;
    }
    const ws = r.body.workers || [];
    if (!ws.length) {
      box.replaceChildren(h("p", { class: "empty", text: "No worker has sent a heartbeat." }));
      return;
    }
    box.replaceChildren(h("table", {},
      h("thead", {}, h("tr", {}, ["name", "state", "job", "host", "threads", "done", "failed", "take-overs",
                                  "last heartbeat", "build"].map((t) => h("th", { text: t })))),
      h("tbody", {}, ws.map((w) => {
        const job = (w.job || "").split(" ")[0];
        return h("tr", { "data-worker": w.name, "data-state": w.state },
          h("td", { text: w.name }), h("td", {}, h("span", { class: "state " + w.state, text: w.state })),
          h("td", {}, job ? h("a", { href: "#/job/" + job, text: w.job }) : "-"),
          h("td", { text: w.host || "-" }), h("td", { class: "num", text: w.threads === undefined ? "-" : w.threads }),
          h("td", { class: "num", text: w.jobs_done === undefined ? "-" : w.jobs_done }),
          h("td", { class: "num", text: w.jobs_failed === undefined ? "-" : w.jobs_failed }),
          h("td", { class: "num", text: w.takeovers === undefined ? "-" : w.takeovers }),
          h("td", { class: "num", text: secs(w.seconds_since_heartbeat) + " ago" }),
          h("td", { class: "muted", text: w.build || "" }));
      }))));
  }
  await refresh();
  const t = setInterval(refresh, 2000);
  view.cleanups.push(() => clearInterval(t));
}

// --- routing ---

async function route() {
  for (const c of view.cleanups) try { c(); } catch (e) { /* already closed */ }
  view = { cleanups: [] };
  delete document.body.dataset.state;
  delete document.body.dataset.firstImage;
  // a fresh container: a view still loading when the route changed writes
  // into a detached one
  const main = h("div", { class: "view" });
  $("#main").replaceChildren(main);
  const hash = location.hash.replace(/^#\/?/, "");
  const [path, query] = hash.split("?");
  const q = new URLSearchParams(query || "");
  const parts = path.split("/");
  const name = parts[0] || "jobs";
  for (const a of document.querySelectorAll("nav a"))
    if (a.dataset.view === (name === "job" ? "jobs" : name)) a.setAttribute("aria-current", "page"); else a.removeAttribute("aria-current");
  document.body.dataset.view = "loading";
  try {
    if (name === "job" && parts[1]) await viewJob(main, parts[1]);
    else if (name === "compare") await viewCompare(main, q);
    else if (name === "new") await viewNew(main, q);
    else if (name === "scenes") await viewScenes(main);
    else if (name === "workers") await viewWorkers(main);
    else await viewJobs(main);
  } catch (e) {
    main.append(h("p", { class: "error", text: "This view failed: " + e.message }));
  }
  document.body.dataset.view = name;
}

async function health() {
  try {
    const r = await getJSON("/healthz");
    $("#health").textContent = r.ok ? "daemon up " + secs(r.body.uptime) : "daemon " + (r.body.status || r.status);
  } catch (e) {
    $("#health").textContent = "daemon unreachable";
  }
}

window.addEventListener("hashchange", route);
route();
health();
setInterval(health, 30000);
