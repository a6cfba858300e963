// The wisp viewer: frames of the current generation from /api/frame/<n>
// (glb, read by three.js's GLTFLoader), a timeline with the scene's keyframe
// windows, orbit controls, a grid and the Y-up axes. The status comes from
// /api/events as it changes (server-sent events) and from /api/status every
// second besides; under `wisp watch` a new generation replaces the frames,
// and frames still being simulated are not on the timeline yet. Every frame
// is its own geometry, so frames may hold different numbers of points. The
// page's state is written on <body> (data-state, data-frame, data-generation,
// data-simulated, data-error) for people and tests alike.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';

const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(location.search);
const KEPT_FRAMES = 96; // parsed frames kept for scrubbing back and forth
const KIND_COLOURS = { position: '#e0a030', boundary: '#40b0e0', density: '#60c060', velocity: '#c070d0' };

const view = $('view');
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio);
view.appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x202428);
scene.add(new THREE.HemisphereLight(0xffffff, 0x404040, 2.0));
const sun = new THREE.DirectionalLight(0xffffff, 1.5);
sun.position.set(1, 2, 1.5);
scene.add(sun);
const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 1000);
const controls = new OrbitControls(camera, renderer.domElement);
controls.enableDamping = true;
const helpers = new THREE.Group();
scene.add(helpers);
const material = new THREE.PointsMaterial({ vertexColors: true, sizeAttenuation: true });
const loader = new GLTFLoader();

let info = null;        // /api/cache
let generation = null;  // of the frames in `frames`
let simulated = 0;      // frames of `generation` that exist
let latest = null;      // the newest status heard of
let switching = false;  // a generation is being loaded
let frames = new Map(); // frame number -> Promise<Object3D>
let shown = null;       // the Object3D in the scene
let shownGeneration = null;
let wanted = 1;         // the frame the scrubber asks for
let playing = false;
let playClock = 0;      // seconds into the animation while playing
let baseSize = 0.01;

function resize() {
  const w = view.clientWidth, h = view.clientHeight;
  renderer.setSize(w, h);
  camera.aspect = w / Math.max(h, 1);
  camera.updateProjectionMatrix();
}

// Camera, grid, axes and point size from the cache's bounds.
function frameBounds() {
  const b = info.target_bounds || info.bounds || { min: [-1, 0, -1], max: [1, 2, 1] };
  const min = new THREE.Vector3(...b.min), max = new THREE.Vector3(...b.max);
  const centre = min.clone().add(max).multiplyScalar(0.5);
  const radius = Math.max(max.distanceTo(min) / 2, 0.1);
  camera.position.copy(centre).add(new THREE.Vector3(0, 0.35, 1).multiplyScalar(radius * 2.6));
  camera.near = radius / 100;
  camera.far = radius * 100;
  camera.updateProjectionMatrix();
  controls.target.copy(centre);
  helpers.clear();
  const size = Math.pow(2, Math.ceil(Math.log2(radius * 4)));
  const grid = new THREE.GridHelper(size, 20, 0x80868f, 0x4a4f57);
  grid.position.y = info.floor ?? 0;
  helpers.add(grid);
  helpers.add(new THREE.AxesHelper(radius * 0.5));
  helpers.visible = $('grid').checked;
  baseSize = radius / 70;
  material.size = baseSize * Number($('size').value);
}

function drawWindows() {
  const bar = $('windows');
  bar.replaceChildren();
  const span = Math.max(info.frame_end - info.frame_start, 1);
  for (const k of info.keyframes) {
    const d = document.createElement('div');
    const a = (Math.max(k.start, info.frame_start) - info.frame_start) / span;
    const z = (Math.min(k.end, info.frame_end) - info.frame_start) / span;
    d.style.left = (a * 100) + '%';
    d.style.width = (Math.max(z - a, 0.004) * 100) + '%';
    d.style.background = KIND_COLOURS[k.kind] || '#a0a0a0';
    d.title = `${k.label} (${k.group}): frames ${k.start}–${k.end}`;
    bar.appendChild(d);
  }
}

// Our own point material on the loader's points (size from the slider);
// instanced meshes keep their own material.
function prepare(root) {
  root.traverse((o) => {
    if (o.isPoints) {
      const colour = o.geometry.getAttribute('color');
      if (colour && colour.itemSize === 4) material.transparent = true;
      o.material = material;
    }
  });
  return root;
}

// The last frame that exists (all of a cache's; a live run's simulated ones).
function lastFrame() {
  return Math.min(info.frame_end, info.frame_start + Math.max(simulated, 1) - 1);
}

function loadFrame(n) {
  if (!frames.has(n)) {
    const asked = generation;
    const p = fetch(`/api/frame/${n}`)
      .then((r) => {
        if (!r.ok) throw new Error(`frame ${n}: HTTP ${r.status}`);
        // A frame of a newer generation than the page's waits for that generation.
        const g = r.headers.get('X-Wisp-Generation');
        if (g !== null && Number(g) !== asked) throw new Error(`frame ${n}: generation ${g}`);
        return r.arrayBuffer();
      })
      .then((bytes) => loader.parseAsync(bytes, ''))
      .then((gltf) => prepare(gltf.scene));
    const kept = frames; // a new generation's map may have replaced it meanwhile
    kept.set(n, p);
    p.catch(() => { if (kept.get(n) === p) kept.delete(n); });
    while (frames.size > KEPT_FRAMES) {
      const oldest = frames.keys().next().value;
      frames.get(oldest).then((o) => { if (o !== shown) dispose(o); }, () => {});
      frames.delete(oldest);
    }
  }
  return frames.get(n);
}

function dispose(root) {
  root.traverse((o) => { if (o.geometry) o.geometry.dispose(); });
}

// Shows frame n once loaded, unless another frame was asked for meanwhile.
async function show(n) {
  const g = generation;
  wanted = n;
  $('scrubber').value = n;
  label();
  let object;
  try {
    object = await loadFrame(n);
  } catch (e) {
    return; // not there (any more): the next status says what is
  }
  // Another frame was asked for, or a new generation came (which frees
  // the old generation's frames but the one on screen).
  if (wanted !== n || generation !== g) return;
  if (shown) {
    scene.remove(shown);
    // A frame of an older generation is no longer in `frames`: free it here.
    if (shownGeneration !== generation) dispose(shown);
  }
  shown = object;
  shownGeneration = generation;
  scene.add(object);
  renderer.render(scene, camera);
  document.body.dataset.frame = String(n);
  document.body.dataset.generation = String(generation);
  document.body.dataset.state = 'ready';
  for (let k = 1; k <= 3 && n + k <= lastFrame(); k++) loadFrame(n + k).catch(() => {});
}

function label() {
  const more = simulated < info.frame_end - info.frame_start + 1 ? `  ·  simulating ${simulated}` : '';
  $('frame').textContent = `frame ${wanted} / ${info.frame_end}${more}`;
}

function tick(dt) {
  if (!playing || !info) return;
  const count = lastFrame() - info.frame_start + 1;
  const next = info.frame_start + (Math.floor(playClock * info.fps) % count);
  if (next === wanted) { playClock += dt; return; }
  // Hold the clock on a frame still loading rather than skip it.
  if (Number(document.body.dataset.frame) === wanted) { playClock += dt; show(next); }
}

function setPlaying(on) {
  playing = on;
  playClock = (wanted - info.frame_start) / info.fps;
  $('play').textContent = on ? 'pause' : 'play';
}

// Replaces the frames by those of the generation /api/cache describes; the
// picture of the old one stays until a frame of the new one is shown.
async function loadGeneration() {
  info = await (await fetch('/api/cache')).json();
  const first = generation === null;
  generation = info.generation;
  simulated = latest.generation === generation ? latest.simulated : 1;
  for (const p of frames.values()) p.then((o) => { if (o !== shown) dispose(o); }, () => {});
  frames = new Map();
  const s = $('scrubber');
  s.min = info.frame_start;
  s.max = lastFrame();
  const live = info.live ? `  ·  generation ${generation}` : '';
  $('title').textContent = `${info.scene}  ·  ${info.particle_count} particles  ·  ${info.fps} fps${live}`;
  if (info.live) document.title = 'wisp watch';
  if (first) frameBounds();
  drawWindows();
  document.body.dataset.simulated = String(simulated);
  const start = first ? Number(params.get('frame') || info.frame_start) : wanted;
  await show(Math.min(Math.max(start, info.frame_start), lastFrame()));
}

// The status says which generation is current, how much of it exists and
// whether the last edit failed.
async function applyStatus(status) {
  latest = status;
  const banner = $('error');
  banner.textContent = status.error || '';
  banner.style.display = status.error ? 'block' : 'none';
  document.body.dataset.error = status.error ? '1' : '';
  if (switching) return; // the load in progress applies `latest` when done
  if (status.generation !== generation) {
    if (status.frames === 0 || status.simulated === 0) return;
    switching = true;
    try {
      await loadGeneration();
    } finally {
      switching = false;
    }
    if (latest !== status) applyStatus(latest);
    return;
  }
  simulated = status.simulated;
  document.body.dataset.simulated = String(simulated);
  $('scrubber').max = lastFrame();
  label();
  if (document.body.dataset.frame !== String(wanted) && wanted <= lastFrame()) show(wanted);
}

function notAnswering(e) {
  $('error').textContent = `wisp is not answering (${e.message})`;
  $('error').style.display = 'block';
}

async function poll() {
  try {
    await applyStatus(await (await fetch('/api/status')).json());
  } catch (e) {
    notAnswering(e);
  }
  setTimeout(poll, 1000);
}

const events = new EventSource('/api/events');
events.addEventListener('status', (e) => applyStatus(JSON.parse(e.data)).catch(notAnswering));

$('scrubber').addEventListener('input', (e) => show(Number(e.target.value)));
$('play').addEventListener('click', () => setPlaying(!playing));
$('size').addEventListener('input', (e) => { material.size = baseSize * Number(e.target.value); });
$('grid').addEventListener('change', (e) => { helpers.visible = e.target.checked; });
window.addEventListener('keydown', (e) => {
  if (e.code === 'Space' && info) { e.preventDefault(); setPlaying(!playing); }
});
window.addEventListener('resize', resize);
if (params.get('grid') === '0') $('grid').checked = false;
resize();

let last = performance.now();
renderer.setAnimationLoop((now) => {
  tick((now - last) / 1000);
  last = now;
  controls.update();
  renderer.render(scene, camera);
});
poll();
