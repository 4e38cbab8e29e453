// The radiosity viewer: shows a baked .glb (served as /scene.glb by `radiosity view`) unlit,
// so that what is on screen is the solution itself, tone-mapped exactly as the PNG is:
// radiance B / pi times the PNG's exposure scale (times 2^EV), optional ACES fit, sRGB.
//
// The .glb layout is documented in crates/radiosity/src/export/gltf.rs: per-patch corner
// vertices with `_RADIOSITY` (smooth, node B in W/m^2) and `_RADIOSITY_FLAT` (patch B), the
// run's camera, and `extras.radiosity` (exposure, tone curve, camera JSON, counts, timings).
//
// Test hooks: `window.radiosityViewer` (ready flag, frame counter, last camera JSON, setters);
// `?hud=0` hides the overlays (screenshots compared with the PNG).

import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { PointerLockControls } from 'three/addons/controls/PointerLockControls.js';

const params = new URLSearchParams(location.search);
if (params.get('hud') === '0') document.body.classList.add('nohud');

const MODES = ['smooth', 'flat', 'wireframe', 'falsecolour', 'lightmap', 'irradiance', 'vertex'];
const MODE_CODE = { smooth: 0, flat: 1, wireframe: 0, falsecolour: 2, lightmap: 3, irradiance: 4, vertex: 5 };
// Modes drawn with the baked light of a .glb written by `radiosity bake` (the lightmap, or the
// vertex bake's _IRRADIANCE attribute); the others show the vertex values (the solution's, or
// the file's own vertex colours).
const LIGHTMAP_MODES = ['lightmap', 'irradiance', 'vertex'];
// False-colour palette, display (sRGB) values; the scale bar uses the same stops.
const PALETTE = [
  [0.0, [0.07, 0.04, 0.36]],
  [0.25, [0.0, 0.45, 0.95]],
  [0.5, [0.1, 0.78, 0.35]],
  [0.75, [0.98, 0.8, 0.1]],
  [1.0, [0.85, 0.1, 0.05]],
];

const api = {
  ready: false,
  frame: 0,
  mode: 'smooth',
  nav: 'orbit',
  lastCamera: null,
  error: null,
};
window.radiosityViewer = api;
api.eye = () => camera.position.toArray();

const $ = (id) => document.getElementById(id);
const status = (text) => { $('status').textContent = text; };

const canvas = $('view');
const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio || 1);
renderer.setClearColor(0x000000, 1);
const scene = new THREE.Scene();
const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 1000);

const uniforms = {
  uMode: { value: 0 },
  uScale: { value: 1.0 },
  uCurve: { value: 0 },
  uLogLo: { value: -2.0 },
  uLogHi: { value: 2.0 },
};

const vertexShader = /* glsl */ `
attribute vec3 _radiosity;
attribute vec3 _radiosity_flat;
varying vec3 vB;
varying vec3 vBFlat;
void main() {
  vB = _radiosity;
  vBFlat = _radiosity_flat;
  gl_Position = projectionMatrix * modelViewMatrix * vec4(position, 1.0);
}`;

const paletteGlsl = PALETTE.map(([, c]) => `vec3(${c.map((v) => v.toFixed(4)).join(', ')})`);
const fragmentShader = /* glsl */ `
uniform int uMode;
uniform float uScale;
uniform int uCurve;
uniform float uLogLo;
uniform float uLogHi;
varying vec3 vB;
varying vec3 vBFlat;
vec3 aces(vec3 x) { return (x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14); }
vec3 toSrgb(vec3 c) {
  c = clamp(c, 0.0, 1.0);
  return mix(12.92 * c, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(vec3(0.0031308), c));
}
vec3 palette(float t) {
  vec3 p[5];
  p[0] = ${paletteGlsl[0]}; p[1] = ${paletteGlsl[1]}; p[2] = ${paletteGlsl[2]};
  p[3] = ${paletteGlsl[3]}; p[4] = ${paletteGlsl[4]};
  float x = clamp(t, 0.0, 1.0) * 4.0;
  int i = int(min(floor(x), 3.0));
  float f = x - float(i);
  vec3 a = p[0]; vec3 b = p[1];
  if (i == 1) { a = p[1]; b = p[2]; }
  if (i == 2) { a = p[2]; b = p[3]; }
  if (i == 3) { a = p[3]; b = p[4]; }
  return mix(a, b, f);
}
void main() {
  vec3 B = uMode == 1 ? vBFlat : vB;
  if (uMode == 2) {
    float Y = dot(B, vec3(0.2126, 0.7152, 0.0722));
    float t = (log(max(Y, 1e-12)) / log(10.0) - uLogLo) / (uLogHi - uLogLo);
    gl_FragColor = vec4(palette(t), 1.0);
    return;
  }
  vec3 x = max(B * uScale, 0.0);
  if (uCurve == 1) x = aces(x);
  gl_FragColor = vec4(toSrgb(x), 1.0);
}`;

// The lightmapped display (`radiosity bake`'s .glb, see crates/radiosity/src/export/lightmap.rs):
// irradiance E = scale * texel (the PNG is sRGB, decoded by the GPU), radiosity
// B = albedo * E + pi Ke (albedo: the material's base colour factor times its base colour
// texture; Ke its emission); `irradiance` shows E itself, as if every surface were white.
const lightmapVertex = /* glsl */ `
attribute vec2 lmUv;
attribute vec2 baseUv;
attribute vec3 vertexE;
varying vec2 vLmUv;
varying vec2 vBaseUv;
varying vec3 vVertexE;
void main() {
  vLmUv = lmUv;
  vBaseUv = baseUv;
  vVertexE = vertexE;
  gl_Position = projectionMatrix * modelViewMatrix * vec4(position, 1.0);
}`;
const lightmapFragment = /* glsl */ `
uniform int uMode;
uniform float uScale;
uniform int uCurve;
uniform sampler2D uLightmap;
uniform sampler2D uMap;
uniform vec3 uColor;
uniform float uLmScale;
uniform vec3 uEmission;
varying vec2 vLmUv;
varying vec2 vBaseUv;
varying vec3 vVertexE;
vec3 aces(vec3 x) { return (x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14); }
vec3 toSrgb(vec3 c) {
  c = clamp(c, 0.0, 1.0);
  return mix(12.92 * c, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(vec3(0.0031308), c));
}
void main() {
  // Mode 5: the vertex bake's irradiance, interpolated over each triangle.
  vec3 E = uMode == 5 ? vVertexE : uLmScale * texture2D(uLightmap, vLmUv).rgb;
  vec3 albedo = uColor * texture2D(uMap, vBaseUv).rgb;
  vec3 B = uMode == 4 ? E : albedo * E + uEmission;
  vec3 x = max(B * uScale, 0.0);
  if (uCurve == 1) x = aces(x);
  gl_FragColor = vec4(toSrgb(x), 1.0);
}`;
const whiteTexture = new THREE.DataTexture(new Uint8Array([255, 255, 255, 255]), 1, 1);
whiteTexture.needsUpdate = true;
const vertexMeshes = [];
const lightmapMeshes = [];
// Whether the .glb has a vertex bake (_IRRADIANCE): the vertex mode then has something to show.
let hasVertexBake = false;

const material = new THREE.ShaderMaterial({
  uniforms, vertexShader, fragmentShader, side: THREE.FrontSide,
  polygonOffset: true, polygonOffsetFactor: 1, polygonOffsetUnits: 1,
});
// Back faces are black, as in the PNG; pushed behind so that the front face of a two-sided
// twin at the same place wins.
const backMaterial = new THREE.MeshBasicMaterial({
  color: 0x000000, side: THREE.BackSide,
  polygonOffset: true, polygonOffsetFactor: 2, polygonOffsetUnits: 4,
});

let info = {};
let sceneCamera = null; // camera JSON of the bake
let exposureScale = 1.0;
let lines = null;
let diagonal = 1.0;
const bookmarks = [];

function cameraToJson() {
  const dir = new THREE.Vector3();
  camera.getWorldDirection(dir);
  const d = api.nav === 'orbit' ? camera.position.distanceTo(orbit.target) : Math.max(1e-3, 0.25 * diagonal);
  const at = camera.position.clone().addScaledVector(dir, d);
  const r = (v) => Number(v.toFixed(6));
  return {
    eye: camera.position.toArray().map(r),
    look_at: at.toArray().map(r),
    up: camera.up.toArray().map(r),
    fov_y_deg: r(camera.fov),
    width: canvas.clientWidth,
    height: canvas.clientHeight,
  };
}

function applyCamera(cam) {
  camera.up.set(...cam.up).normalize();
  camera.position.set(...cam.eye);
  camera.fov = cam.fov_y_deg;
  camera.lookAt(new THREE.Vector3(...cam.look_at));
  camera.updateProjectionMatrix();
  orbit.target.set(...cam.look_at);
  orbit.update();
}

// Controls: orbit (drag) and walk (pointer lock mouse look); WASD moves in both.
const orbit = new OrbitControls(camera, canvas);
orbit.enableDamping = false;
const walk = new PointerLockControls(camera, document.body);
canvas.addEventListener('click', () => { if (api.nav === 'walk') walk.lock(); });

function setNav(nav) {
  api.nav = nav;
  $('nav').value = nav;
  orbit.enabled = nav === 'orbit';
  if (nav === 'orbit') {
    walk.unlock();
    // Orbit around the point in front of the camera at the old orbit distance.
    const dir = new THREE.Vector3();
    camera.getWorldDirection(dir);
    const d = Math.max(camera.position.distanceTo(orbit.target), 1e-3 * diagonal);
    orbit.target.copy(camera.position).addScaledVector(dir, d);
    orbit.update();
  }
}

function setMode(mode) {
  if (!MODES.includes(mode)) return;
  api.mode = mode;
  $('mode').value = mode;
  uniforms.uMode.value = MODE_CODE[mode];
  // The vertex mode needs a vertex bake; the lightmap modes a lightmap.
  const baked = mode === 'vertex' ? hasVertexBake : Boolean(info?.lightmap);
  const lit = LIGHTMAP_MODES.includes(mode) && baked && lightmapMeshes.length > 0;
  for (const m of vertexMeshes) m.visible = !lit;
  for (const m of lightmapMeshes) m.visible = lit;
  if (lines) lines.visible = mode === 'wireframe';
  $('scale').hidden = mode !== 'falsecolour';
}

function setExposure(ev, curve) {
  $('ev').value = ev;
  $('ev-value').textContent = `${ev >= 0 ? '+' : ''}${Number(ev).toFixed(1)} EV`;
  $('curve').value = curve;
  uniforms.uScale.value = exposureScale * Math.pow(2, ev) / Math.PI;
  uniforms.uCurve.value = curve === 'filmic' ? 1 : 0;
}

const keys = new Set();
let shift = false;
window.addEventListener('keydown', (e) => {
  shift = e.shiftKey;
  if (e.target instanceof HTMLInputElement || e.target instanceof HTMLTextAreaElement) return;
  const k = e.key.toLowerCase();
  if (['w', 'a', 's', 'd', 'q', 'e'].includes(k)) { keys.add(k); return; }
  if (e.repeat) return;
  if (k >= '1' && k <= '7') setMode(MODES[Number(k) - 1]);
  else if (k === 'm') setNav(api.nav === 'orbit' ? 'walk' : 'orbit');
  else if (k === 'c') printCamera();
  else if (k === 'r' && sceneCamera) applyCamera(sceneCamera);
  else if (k === 'b') addBookmark();
  else if (k === '[' || k === ']') setExposure(Number($('ev').value) + (k === ']' ? 0.5 : -0.5), $('curve').value);
  else if (k === 't') setExposure(Number($('ev').value), $('curve').value === 'linear' ? 'filmic' : 'linear');
  else if (k === 'h') document.body.classList.toggle('nohud');
});
window.addEventListener('keyup', (e) => { shift = e.shiftKey; keys.delete(e.key.toLowerCase()); });
window.addEventListener('blur', () => keys.clear());
$('mode').addEventListener('change', (e) => setMode(e.target.value));
$('nav').addEventListener('change', (e) => setNav(e.target.value));
$('ev').addEventListener('input', (e) => setExposure(Number(e.target.value), $('curve').value));
$('curve').addEventListener('change', (e) => setExposure(Number($('ev').value), e.target.value));
$('bookmarks').addEventListener('change', (e) => {
  const v = e.target.value;
  applyCamera(v === 'scene' ? sceneCamera : bookmarks[Number(v)]);
});

function addBookmark() {
  const cam = cameraToJson();
  bookmarks.push(cam);
  const o = document.createElement('option');
  o.value = String(bookmarks.length - 1);
  o.textContent = `bookmark ${bookmarks.length}`;
  $('bookmarks').appendChild(o);
  $('bookmarks').value = o.value;
}

async function printCamera() {
  const cam = cameraToJson();
  const text = JSON.stringify(cam);
  api.lastCamera = cam;
  $('camera-json').value = text;
  console.log(`camera: ${text}`);
  try {
    const r = await fetch('/camera', { method: 'POST', body: text });
    status(r.ok ? 'camera JSON printed in the terminal (and shown in the panel)' : `server refused the camera: ${await r.text()}`);
  } catch (err) {
    status(`could not send the camera to the server: ${err}`);
  }
  navigator.clipboard?.writeText(text).catch(() => {});
}

function move(dt) {
  if (keys.size === 0) return;
  const speed = 0.3 * diagonal * dt * (shift ? 4 : 1);
  const up = camera.up.clone().normalize();
  const forward = new THREE.Vector3();
  camera.getWorldDirection(forward);
  // Walk on the plane across `up`, as a person does.
  forward.addScaledVector(up, -forward.dot(up));
  if (forward.lengthSq() < 1e-12) forward.set(0, 0, -1);
  forward.normalize();
  const right = new THREE.Vector3().crossVectors(forward, up).normalize();
  const step = new THREE.Vector3();
  if (keys.has('w')) step.add(forward);
  if (keys.has('s')) step.sub(forward);
  if (keys.has('d')) step.add(right);
  if (keys.has('a')) step.sub(right);
  if (keys.has('e')) step.add(up);
  if (keys.has('q')) step.sub(up);
  if (step.lengthSq() === 0) return;
  step.normalize().multiplyScalar(speed);
  camera.position.add(step);
  orbit.target.add(step);
}

function percentile(sorted, q) {
  return sorted[Math.min(sorted.length - 1, Math.floor(q * sorted.length))];
}

function setupFalseColour(values) {
  const ys = [];
  for (let i = 0; i < values.length; i += 3) {
    const y = 0.2126 * values[i] + 0.7152 * values[i + 1] + 0.0722 * values[i + 2];
    if (y > 0) ys.push(y);
  }
  ys.sort((a, b) => a - b);
  const hi = ys.length ? ys[ys.length - 1] : 1;
  const lo = Math.max(ys.length ? percentile(ys, 0.01) : 1e-3, hi * 1e-4);
  const logLo = Math.floor(Math.log10(lo) * 2) / 2;
  let logHi = Math.ceil(Math.log10(hi) * 2) / 2;
  if (logHi <= logLo) logHi = logLo + 1;
  uniforms.uLogLo.value = logLo;
  uniforms.uLogHi.value = logHi;
  const css = (c) => `rgb(${c.map((v) => Math.round(255 * v)).join(',')})`;
  document.querySelector('#scale .bar').style.background =
    `linear-gradient(to top, ${PALETTE.map(([t, c]) => `${css(c)} ${100 * t}%`).join(', ')})`;
  const ticks = $('ticks');
  ticks.replaceChildren();
  for (let e = Math.ceil(logLo); e <= Math.floor(logHi); e += 1) {
    for (const m of [1, 3]) {
      const v = m * Math.pow(10, e);
      const t = (Math.log10(v) - logLo) / (logHi - logLo);
      if (t < 0 || t > 1) continue;
      const d = document.createElement('div');
      d.style.bottom = `${100 * t}%`;
      d.textContent = `— ${v >= 1000 || v < 0.01 ? v.toExponential(0) : Number(v.toPrecision(2))}`;
      ticks.appendChild(d);
    }
  }
  $('units').textContent = info.photometric ? 'lux' : 'B (luminance), W/m²';
}

function patchOutlines(geometry) {
  // Each patch owns its vertices, so an edge used once within the index buffer is a patch
  // boundary (an inner triangulation diagonal is used twice).
  const index = geometry.index.array;
  const count = new Map();
  for (let t = 0; t < index.length; t += 3) {
    for (let k = 0; k < 3; k++) {
      const a = index[t + k];
      const b = index[t + ((k + 1) % 3)];
      const key = a < b ? a * 4294967296 + b : b * 4294967296 + a;
      count.set(key, (count.get(key) || 0) + 1);
    }
  }
  const pos = geometry.attributes.position;
  const out = [];
  for (const [key, n] of count) {
    if (n !== 1) continue;
    const a = Math.floor(key / 4294967296);
    const b = key % 4294967296;
    out.push(pos.getX(a), pos.getY(a), pos.getZ(a), pos.getX(b), pos.getY(b), pos.getZ(b));
  }
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.Float32BufferAttribute(out, 3));
  const l = new THREE.LineSegments(g, new THREE.LineBasicMaterial({ color: 0x1a1a1a }));
  l.visible = false;
  return l;
}

function fillStats(meshes) {
  const tris = meshes.reduce((n, m) => n + (m.geometry.index ? m.geometry.index.count / 3 : 0), 0);
  const rows = [
    ['scene', info.scene ?? '?'],
    ['patches', info.patches ?? '?'],
    ['elements', info.elements ?? '?'],
    ['nodes', info.nodes ?? '?'],
    ['triangles', tris],
    ['solver', info.solver ?? '?'],
    ['solve time', info.solve_s !== undefined ? `${info.solve_s.toFixed(2)} s` : '?'],
    ['PNG display', info.image_display ?? '?'],
    ['frame rate', '<span id="fps">-</span>'],
  ];
  $('stats').innerHTML = rows.map(([k, v]) => `<tr><td>${k}</td><td>${v}</td></tr>`).join('');
}

function resize() {
  const w = canvas.clientWidth;
  const h = canvas.clientHeight;
  renderer.setSize(w, h, false);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
}
window.addEventListener('resize', resize);

let last = performance.now();
let fpsFrames = 0;
let fpsSince = last;
function loop(now) {
  const dt = Math.min(0.1, (now - last) / 1000);
  last = now;
  move(dt);
  if (api.nav === 'orbit') orbit.update();
  renderer.render(scene, camera);
  api.frame += 1;
  fpsFrames += 1;
  if (now - fpsSince > 500) {
    const el = $('fps');
    if (el) el.textContent = `${(1000 * fpsFrames / (now - fpsSince)).toFixed(0)} fps`;
    fpsFrames = 0;
    fpsSince = now;
  }
  if (scene.children.length && !api.ready) {
    api.ready = true;
    document.body.dataset.ready = '1';
  }
  requestAnimationFrame(loop);
}

function load() {
  new GLTFLoader().load('/scene.glb', async (gltf) => {
    info = gltf.userData?.radiosity ?? {};
    // The lightmap textures by index: one, or one per page of a paged lightmap (each
    // material's extras.radiosity_lightmap names its page's texture).
    const lightmaps = new Map();
    const lightmapTexture = async (index) => {
      if (!lightmaps.has(index)) {
        let t = null;
        try {
          t = await gltf.parser.getDependency('texture', index);
          t.colorSpace = THREE.SRGBColorSpace;
          t.flipY = false;
          t.needsUpdate = true;
        } catch (e) {
          api.error = `cannot read the lightmap: ${e?.message ?? e}`;
        }
        lightmaps.set(index, t);
      }
      return lightmaps.get(index);
    };
    if (info.lightmap) await lightmapTexture(info.lightmap.index);
    info.scene = info.scene || gltf.scene.children[0]?.name;
    const meshes = [];
    gltf.scene.traverse((o) => { if (o.isMesh) meshes.push(o); });
    if (!meshes.length) throw new Error('the .glb has no mesh');
    const box = new THREE.Box3();
    for (const m of meshes) {
      const g = m.geometry;
      if (!g.attributes._radiosity) {
        // A glTF from elsewhere: show its vertex colours (or white) as radiosity.
        const src = g.attributes.color;
        const n = g.attributes.position.count;
        const v = new Float32Array(3 * n).fill(Math.PI);
        if (src) for (let i = 0; i < n; i++) { v[3 * i] = Math.PI * src.getX(i); v[3 * i + 1] = Math.PI * src.getY(i); v[3 * i + 2] = Math.PI * src.getZ(i); }
        g.setAttribute('_radiosity', new THREE.BufferAttribute(v, 3));
      }
      if (!g.attributes._radiosity_flat) g.setAttribute('_radiosity_flat', g.attributes._radiosity);
      m.updateWorldMatrix(true, false);
      const front = new THREE.Mesh(g, material);
      const back = new THREE.Mesh(g, backMaterial);
      front.applyMatrix4(m.matrixWorld);
      back.applyMatrix4(m.matrixWorld);
      scene.add(front, back);
      vertexMeshes.push(front);
      const vertexE = g.attributes._irradiance;
      const lmIndex = m.material?.userData?.radiosity_lightmap?.index ?? info.lightmap?.index;
      const lightmap = info.lightmap && lmIndex !== undefined ? await lightmapTexture(lmIndex) : null;
      const lmUv = (lightmap && (g.attributes.uv1 ?? g.attributes.uv2)) || null;
      if (lmUv || vertexE) {
        const n = g.attributes.position.count;
        const zeros = (k) => new THREE.BufferAttribute(new Float32Array(k * n), k);
        g.setAttribute('lmUv', lmUv ?? zeros(2));
        g.setAttribute('baseUv', g.attributes.uv ?? lmUv ?? zeros(2));
        g.setAttribute('vertexE', vertexE ?? zeros(3));
        if (vertexE) hasVertexBake = true;
        const src = m.material;
        const lm = new THREE.ShaderMaterial({
          uniforms: {
            uMode: uniforms.uMode, uScale: uniforms.uScale, uCurve: uniforms.uCurve,
            uLightmap: { value: lightmap ?? whiteTexture },
            uMap: { value: src?.map ?? whiteTexture },
            uColor: { value: src?.color ? src.color.clone() : new THREE.Color(1, 1, 1) },
            uLmScale: { value: info.lightmap?.scale ?? 1.0 },
            // Emitted radiosity pi Ke (glTF's emissive factor times its strength, as loaded).
            uEmission: { value: src?.emissive ? src.emissive.clone().multiplyScalar(Math.PI * (src.emissiveIntensity ?? 1)) : new THREE.Color(0, 0, 0) },
          },
          vertexShader: lightmapVertex, fragmentShader: lightmapFragment, side: THREE.FrontSide,
          polygonOffset: true, polygonOffsetFactor: 1, polygonOffsetUnits: 1,
        });
        const lit = new THREE.Mesh(g, lm);
        lit.applyMatrix4(m.matrixWorld);
        lit.visible = false;
        scene.add(lit);
        lightmapMeshes.push(lit);
      }
      box.expandByObject(front);
      lines = patchOutlines(g);
      lines.applyMatrix4(m.matrixWorld);
      scene.add(lines);
      setupFalseColour(g.attributes._radiosity.array);
    }
    diagonal = box.getSize(new THREE.Vector3()).length() || 1;
    camera.near = 1e-3 * diagonal;
    camera.far = 10 * diagonal;
    exposureScale = info.exposure_scale ?? 1.0;
    if (info.camera) {
      sceneCamera = info.camera;
    } else {
      const c = box.getCenter(new THREE.Vector3());
      sceneCamera = { eye: [c.x, c.y, c.z + diagonal], look_at: [c.x, c.y, c.z], up: [0, 1, 0], fov_y_deg: 40 };
    }
    applyCamera(sceneCamera);
    resize();
    fillStats(meshes);
    $('title').textContent = `radiosity viewer: ${info.scene ?? 'scene'}`;
    document.title = `${info.scene ?? 'scene'} - radiosity viewer`;
    setExposure(0, info.tone_curve === 'filmic' ? 'filmic' : 'linear');
    const initial = !lightmapMeshes.length ? 'smooth' : info.lightmap ? 'lightmap' : 'vertex';
    setMode(MODES.includes(params.get('mode')) ? params.get('mode') : initial);
    setNav('orbit');
    status('drag to orbit, WASD to move; C prints the camera');
  }, undefined, (err) => {
    api.error = String(err?.message ?? err);
    status(`cannot load /scene.glb: ${api.error}`);
  });
}

resize();
load();
requestAnimationFrame(loop);
