// three_render.js -- a glTF file through three.js (GLTFLoader; its
// MeshStandardMaterial is the glTF metallic-roughness model) in headless
// Chromium (software WebGL), with the file's first camera and its
// KHR_lights_punctual lights, shadow-mapped, no ambient light, no tone
// mapping, sRGB output:
//   node three_render.js SCENE.gltf OUT.png WIDTH HEIGHT [OTHER.png SIDE.png]
// With OTHER.png (Lumatrix's render of the same file) also writes
// SIDE.png, the two side by side and labelled, and prints the mean 8-bit
// sRGB value of a few regions of each (regions as fractions of the image).
// Serves three (node_modules/three) and the scene's folder on 127.0.0.1.
"use strict";
const { chromium } = require("playwright-core");
const fs = require("fs");
const http = require("http");
const path = require("path");

const [scene, out, w, h, other, side] = process.argv.slice(2);
if (!scene || !out) {
  console.error("usage: node three_render.js SCENE.gltf OUT.png [WIDTH HEIGHT]");
  process.exit(2);
}
const width = Number(w || 480), height = Number(h || 360);
const threeDir = path.join(__dirname, "node_modules", "three");
const sceneDir = path.dirname(path.resolve(scene));
const types = { ".js": "text/javascript", ".gltf": "model/gltf+json", ".png": "image/png",
  ".jpg": "image/jpeg", ".bin": "application/octet-stream", ".html": "text/html" };

const page = `<!doctype html><html><body style="margin:0;background:#000">
<script type="importmap">{"imports":{"three":"/three/build/three.module.js",
"three/addons/":"/three/examples/jsm/"}}</script>
<script type="module">
import * as THREE from "three";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
const W = ${width}, H = ${height};
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setSize(W, H);
renderer.setPixelRatio(1);
renderer.toneMapping = THREE.NoToneMapping;
renderer.outputColorSpace = THREE.SRGBColorSpace;
renderer.shadowMap.enabled = true;
renderer.shadowMap.type = THREE.PCFSoftShadowMap;
document.body.appendChild(renderer.domElement);
new GLTFLoader().load("/scene/${path.basename(scene)}", (gltf) => {
  const root = gltf.scene;
  root.traverse((o) => {
    if (o.isMesh) { o.castShadow = true; o.receiveShadow = true; }
    if (o.isDirectionalLight) {
      o.castShadow = true;
      o.shadow.mapSize.set(2048, 2048);
      const c = o.shadow.camera;
      c.left = c.bottom = -4; c.right = c.top = 4; c.near = -20; c.far = 20;
      o.shadow.bias = -0.0005;
    }
  });
  const cam = gltf.cameras[0];
  cam.aspect = W / H;
  cam.updateProjectionMatrix();
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0, 0, 0);
  scene.add(root);
  scene.updateMatrixWorld(true);
  renderer.render(scene, cam);
  window.done = renderer.domElement.toDataURL("image/png");
}, undefined, (e) => { window.failed = String(e && e.message || e); });
</script></body></html>`;

// In the page: three.js's picture (a data URL) and /other.png side by
// side with a label under each, and the regions' means.
async function compose({ W, H, left }) {
  const load = (src) => new Promise((ok, no) => { const i = new Image(); i.onload = () => ok(i);
    i.onerror = () => no(new Error("cannot load " + src.slice(0, 40))); i.src = src; });
  const a = await load(left), b = await load("/other.png");
  const gap = 8, lab = 26, c = document.createElement("canvas");
  c.width = 2 * W + gap; c.height = H + lab;
  const g = c.getContext("2d");
  g.fillStyle = "#fff"; g.fillRect(0, 0, c.width, c.height);
  g.drawImage(a, 0, 0, W, H); g.drawImage(b, W + gap, 0, W, H);
  g.fillStyle = "#000"; g.font = "15px sans-serif"; g.textAlign = "center";
  g.fillText("three.js r170: rasterized, direct light only", W / 2, H + 18);
  g.fillText("Lumatrix mrcs: ray-traced, with VPL bounces", W + gap + W / 2, H + 18);
  const mean = (img, x, y, w, h) => {
    const k = document.createElement("canvas"); k.width = W; k.height = H;
    const kg = k.getContext("2d"); kg.drawImage(img, 0, 0, W, H);
    const d = kg.getImageData(Math.round(x * W), Math.round(y * H), Math.round(w * W), Math.round(h * H)).data;
    let s = 0; for (let i = 0; i < d.length; i += 4) s += (d[i] + d[i + 1] + d[i + 2]) / 3;
    return s / (d.length / 4);
  };
  const regions = [["whole image", 0, 0, 1, 1], ["cube shadow on the ground", 0.265, 0.55, 0.03, 0.04],
    ["lit ground, front right", 0.79, 0.83, 0.12, 0.1], ["front face (+z)", 0.33, 0.42, 0.12, 0.1],
    ["right face (+x)", 0.6, 0.36, 0.05, 0.08], ["top face", 0.4, 0.25, 0.08, 0.06]];
  return { png: c.toDataURL("image/png"),
    stats: regions.map(([n, x, y, w, h]) => [n, mean(a, x, y, w, h), mean(b, x, y, w, h)]) };
}

const server = http.createServer((req, res) => {
  const u = decodeURIComponent(req.url.split("?")[0]);
  let file = null;
  if (u === "/") { res.writeHead(200, { "content-type": "text/html" }); res.end(page); return; }
  if (u === "/favicon.ico") { res.writeHead(204); res.end(); return; }
  if (u === "/other.png" && other) file = path.resolve(other);
  if (u.startsWith("/three/")) file = path.join(threeDir, u.slice(7));
  else if (u.startsWith("/scene/")) file = path.join(sceneDir, u.slice(7));
  if (!file || file.includes("..") || !fs.existsSync(file)) { res.writeHead(404); res.end(); return; }
  res.writeHead(200, { "content-type": types[path.extname(file)] || "application/octet-stream" });
  fs.createReadStream(file).pipe(res);
});

server.listen(0, "127.0.0.1", async () => {
  const url = `http://127.0.0.1:${server.address().port}/`;
  const browser = await chromium.launch({
    executablePath: "/usr/bin/chromium", headless: true,
    args: ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
           "--ignore-gpu-blocklist", "--no-first-run", "--disable-background-networking"],
  });
  let rc = 0;
  try {
    const p = await browser.newPage({ viewport: { width, height } });
    const errs = [];
    p.on("pageerror", (e) => errs.push(e.message));
    p.on("console", (m) => { if (m.type() === "error") errs.push(m.text()); });
    await p.goto(url, { waitUntil: "load", timeout: 60000 });
    await p.waitForFunction(() => window.done || window.failed, null, { timeout: 120000 });
    const failed = await p.evaluate(() => window.failed);
    if (failed) throw new Error("three.js: " + failed + " " + errs.join("; "));
    const data = await p.evaluate(() => window.done);
    fs.writeFileSync(out, Buffer.from(data.split(",")[1], "base64"));
    if (other && side) {
      const r = await p.evaluate(compose, { W: width, H: height, left: data });
      fs.writeFileSync(side, Buffer.from(r.png.split(",")[1], "base64"));
      for (const [name, a, b] of r.stats)
        console.log(`region ${name}: three.js ${a.toFixed(1)}, Lumatrix ${b.toFixed(1)}`);
    }
    console.log(out + (errs.length ? " (page errors: " + errs.join("; ") + ")" : ""));
  } catch (e) {
    console.error("three_render.js: " + e.message);
    rc = 1;
  } finally {
    await browser.close();
    server.close();
    process.exitCode = rc;
  }
});
