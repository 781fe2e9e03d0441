// app.js -- the lumatrixd web page's script; see index.html.
"use strict";
const $ = (id) => document.getElementById(id);
let events = null, job = null;

async function loadScenes() {
  const r = await fetch("/v1/scenes");
  const j = await r.json();
  $("scene").innerHTML = "";
  for (const s of j.scenes) {
    const o = document.createElement("option");
    o.value = s.id; o.textContent = s.name + (s.source === "upload" ? " (" + s.id + ")" : "");
    $("scene").appendChild(o);
  }
}

function show(j) {
  $("state").textContent = j.state;
  $("stage").textContent = j.state === "running" ? "(" + j.stage + ")" : "";
  $("progress").value = j.progress;
  $("pct").textContent = Math.round(j.progress * 100) + "%";
  if (j.error) $("error").textContent = j.error;
  const fin = ["done", "failed", "cancelled"].includes(j.state);
  $("cancel").hidden = fin;
  if (j.state === "done") {
    $("exr").href = "/v1/jobs/" + j.id + "/image.exr";
    $("exr").hidden = false;
    /* the stream has ended: show the final image by its version */
    $("preview").src = "/v1/jobs/" + j.id + "/image.png?v=" + j.version;
  }
  document.body.dataset.state = j.state;
}

$("job").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  $("error").textContent = "";
  $("exr").hidden = true;
  if (events) events.close();
  const side = parseInt($("size").value, 10);
  const body = {
    scene: $("scene").value, method: $("method").value,
    rows: parseInt($("rows").value, 10), columns: parseInt($("columns").value, 10),
    vpls: parseInt($("vpls").value, 10), width: side, height: side,
    visibility: $("visibility").value, cube_size: parseInt($("cube").value, 10),
  };
  if (body.method !== "mrcs") delete body.rows;
  if (body.method === "reference") delete body.columns;
  const r = await fetch("/v1/jobs", { method: "POST", body: JSON.stringify(body),
                                     headers: { "Content-Type": "application/json" } });
  const j = await r.json();
  if (r.status !== 202) {
    $("error").textContent = (j.field ? j.field + ": " : "") + j.error;
    return;
  }
  job = j.id;
  $("jobid").textContent = job;
  show(j);
  $("preview").src = "/v1/jobs/" + job + "/stream";
  events = new EventSource("/v1/jobs/" + job + "/events");
  const onEvent = (e) => show(JSON.parse(e.data));
  events.addEventListener("progress", onEvent);
  events.addEventListener("end", (e) => { onEvent(e); events.close(); });
});

$("cancel").addEventListener("click", () => {
  if (job) fetch("/v1/jobs/" + job, { method: "DELETE" });
});

loadScenes();
