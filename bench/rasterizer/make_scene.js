// make_scene.js -- the comparison scene of bench/rasterizer_compare.sh:
//   node make_scene.js IN.gltf OUT_DIR WIDTH HEIGHT
// A copy of a glTF 2.0 file (its .bin and images copied beside it) with a
// grey ground plane under its bounds, a perspective camera looking at it
// from above and in front, and one KHR_lights_punctual directional light,
// so that Lumatrix and three.js read the same camera and the same light
// from the same file.  Writes OUT_DIR/scene.gltf.
"use strict";
const fs = require("fs");
const path = require("path");

const [inFile, outDir, w, h] = process.argv.slice(2);
if (!inFile || !outDir) {
  console.error("usage: node make_scene.js IN.gltf OUT_DIR [WIDTH HEIGHT]");
  process.exit(2);
}
const width = Number(w || 480), height = Number(h || 360);
const g = JSON.parse(fs.readFileSync(inFile, "utf8"));
fs.mkdirSync(outDir, { recursive: true });
for (const b of g.buffers || [])
  if (b.uri && !b.uri.startsWith("data:"))
    fs.copyFileSync(path.join(path.dirname(inFile), b.uri), path.join(outDir, path.basename(b.uri)));
for (const im of g.images || [])
  if (im.uri && !im.uri.startsWith("data:"))
    fs.copyFileSync(path.join(path.dirname(inFile), im.uri), path.join(outDir, path.basename(im.uri)));

// the ground under a model in the unit box (as BoxTextured and the other
// Khronos boxes are)
const floorY = -0.5;

// the ground: a 6 x 6 quad at floorY, normals up, in a buffer of its own
const pos = [-3, floorY, -3, 3, floorY, -3, 3, floorY, 3, -3, floorY, 3];
const nrm = [0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1, 0];
const idx = [0, 2, 1, 0, 3, 2];
const bytes = Buffer.alloc(12 * 4 + 12 * 4 + 6 * 2 + 2);
pos.forEach((v, i) => bytes.writeFloatLE(v, 4 * i));
nrm.forEach((v, i) => bytes.writeFloatLE(v, 48 + 4 * i));
idx.forEach((v, i) => bytes.writeUInt16LE(v, 96 + 2 * i));
const bi = g.buffers.push({ byteLength: bytes.length,
  uri: "data:application/octet-stream;base64," + bytes.toString("base64") }) - 1;
const bv = (o, l, t) => g.bufferViews.push({ buffer: bi, byteOffset: o, byteLength: l, target: t }) - 1;
const vp = bv(0, 48, 34962), vn = bv(48, 48, 34962), vi = bv(96, 12, 34963);
const ap = g.accessors.push({ bufferView: vp, componentType: 5126, count: 4, type: "VEC3",
  min: [-3, floorY, -3], max: [3, floorY, 3] }) - 1;
const an = g.accessors.push({ bufferView: vn, componentType: 5126, count: 4, type: "VEC3" }) - 1;
const ai = g.accessors.push({ bufferView: vi, componentType: 5123, count: 6, type: "SCALAR" }) - 1;
const mi = g.materials.push({ name: "ground", pbrMetallicRoughness: {
  baseColorFactor: [0.6, 0.6, 0.6, 1], metallicFactor: 0, roughnessFactor: 0.9 } }) - 1;
const gm = g.meshes.push({ name: "ground", primitives: [{ attributes: { POSITION: ap, NORMAL: an },
  indices: ai, material: mi }] }) - 1;

// a node at eye looking at target: its -Z along the view, +Y up-ish
function lookAt(eye, target) {
  const f = target.map((t, i) => t - eye[i]);
  const fl = Math.hypot(...f); const z = f.map((v) => -v / fl);
  let x = [z[2], 0, -z[0]]; // up x z, up = (0, 1, 0)
  const xl = Math.hypot(...x); x = x.map((v) => v / xl);
  const y = [z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2], z[0] * x[1] - z[1] * x[0]];
  // rotation matrix columns x, y, z to a quaternion
  const m00 = x[0], m11 = y[1], m22 = z[2], tr = m00 + m11 + m22;
  let q;
  if (tr > 0) {
    const s = Math.sqrt(tr + 1) * 2;
    q = [(y[2] - z[1]) / s, (z[0] - x[2]) / s, (x[1] - y[0]) / s, s / 4];
  } else if (m00 > m11 && m00 > m22) {
    const s = Math.sqrt(1 + m00 - m11 - m22) * 2;
    q = [s / 4, (y[0] + x[1]) / s, (z[0] + x[2]) / s, (y[2] - z[1]) / s];
  } else if (m11 > m22) {
    const s = Math.sqrt(1 + m11 - m00 - m22) * 2;
    q = [(y[0] + x[1]) / s, s / 4, (z[1] + y[2]) / s, (z[0] - x[2]) / s];
  } else {
    const s = Math.sqrt(1 + m22 - m00 - m11) * 2;
    q = [(z[0] + x[2]) / s, (z[1] + y[2]) / s, s / 4, (x[1] - y[0]) / s];
  }
  return { translation: eye, rotation: q };
}

g.cameras = g.cameras || [];
const ci = g.cameras.push({ type: "perspective", perspective: { yfov: 0.7, aspectRatio: width / height,
  znear: 0.05, zfar: 100 } }) - 1;
const cam = lookAt([1.9, 1.5, 2.6], [0, -0.1, 0]);
const sun = lookAt([2.0, 3.0, 1.0], [0, 0, 0]); // the light travels along its node's -Z
g.extensionsUsed = Array.from(new Set([...(g.extensionsUsed || []), "KHR_lights_punctual"]));
g.extensions = g.extensions || {};
g.extensions.KHR_lights_punctual = { lights: [{ type: "directional", color: [1, 1, 1], intensity: 3 }] };
const n0 = g.nodes.length;
g.nodes.push({ name: "ground", mesh: gm });
g.nodes.push(Object.assign({ name: "camera", camera: ci }, cam));
g.nodes.push(Object.assign({ name: "sun", extensions: { KHR_lights_punctual: { light: 0 } } }, sun));
const sc = g.scenes[g.scene || 0];
sc.nodes.push(n0, n0 + 1, n0 + 2);
for (const b of g.buffers) if (b.uri && !b.uri.startsWith("data:")) b.uri = path.basename(b.uri);
for (const im of g.images || []) if (im.uri && !im.uri.startsWith("data:")) im.uri = path.basename(im.uri);
fs.writeFileSync(path.join(outDir, "scene.gltf"), JSON.stringify(g, null, 1));
console.log(path.join(outDir, "scene.gltf"));
