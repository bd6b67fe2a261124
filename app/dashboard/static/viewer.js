// The 3D preview: three.js (vendored by scripts/setup_dashboard.sh, never from a CDN).
// Plays the clothing over the body (orbit, play/pause, scrub, speed; the body, when the sequence
// has one, semi-transparent grey with its own toggle) and, when the server found
// a ground truth, colours each clothing vertex by its error: blue 0 mm → red ≥ 50 mm.
import * as THREE from "./vendor/three.module.js";
import { OrbitControls } from "./vendor/OrbitControls.js";

const ERROR_MAX_MM = 50;
const $ = (id) => document.getElementById(id);
const state = { ready: false, frame: 0, frames: 0, playing: true, speed: 1, rendered: 0, error: null };
window.__viewer = state;

function parse(buffer) {
  const headerLength = new DataView(buffer).getUint32(0, true);
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, 4, headerLength)));
  const base = 4 + headerLength;
  const arrays = {};
  for (const [name, a] of Object.entries(header.arrays)) {
    const count = a.shape.reduce((x, y) => x * y, 1);
    const Type = a.dtype === "uint32" ? Uint32Array : Float32Array;
    arrays[name] = { data: new Type(buffer, base + a.offset, count), shape: a.shape };
  }
  return { header, arrays };
}

function errorColour(mm, out, i) {
  const t = Math.min(Math.max(mm / ERROR_MAX_MM, 0), 1);
  const c = new THREE.Color().setHSL((1 - t) * (240 / 360), 1, 0.5);
  out[3 * i] = c.r; out[3 * i + 1] = c.g; out[3 * i + 2] = c.b;
}

async function main() {
  const root = $("viewer");
  const response = await fetch(root.dataset.src, { credentials: "same-origin" });
  if (!response.ok) throw new Error(`could not load the sequence (${response.status})`);
  const { header, arrays } = parse(await response.arrayBuffer());
  $("preview-title").textContent = `Preview: ${header.title}`;
  $("viewer-notes").textContent = header.notes.join(" ");

  const canvas = $("canvas");
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(1);
  renderer.setSize(canvas.clientWidth || 800, canvas.clientHeight || 560, false);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x20242c);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x444455, 1.6));
  const sun = new THREE.DirectionalLight(0xffffff, 1.8);
  sun.position.set(-2, -3, 4);
  scene.add(sun);

  const cloth = arrays.clothing_vertices;
  const [frames, nVerts] = cloth.shape;
  state.frames = frames;
  const clothGeometry = new THREE.BufferGeometry();
  const clothPositions = new Float32Array(nVerts * 3);
  clothGeometry.setAttribute("position", new THREE.BufferAttribute(clothPositions, 3));
  clothGeometry.setIndex(new THREE.BufferAttribute(arrays.clothing_faces.data, 1));
  const colours = new Float32Array(nVerts * 3);
  clothGeometry.setAttribute("color", new THREE.BufferAttribute(colours, 3));
  const clothMaterial = new THREE.MeshStandardMaterial({ color: 0xd9825b, roughness: 0.8, side: THREE.DoubleSide });
  const clothMesh = new THREE.Mesh(clothGeometry, clothMaterial);
  clothMesh.name = "clothing";
  scene.add(clothMesh);
  state.scene = scene; // the browser tests read the drawn meshes from it

  let body = null;
  if (arrays.body_vertices) {
    const [, nBody] = arrays.body_vertices.shape;
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute("position", new THREE.BufferAttribute(new Float32Array(nBody * 3), 3));
    if (arrays.body_faces) {
      geometry.setIndex(new THREE.BufferAttribute(arrays.body_faces.data, 1));
      // semi-transparent, so that the clothing around it (and its inside) stays visible:
      // three.js draws it after the opaque clothing, depth-tested against it, and without
      // writing depth so that its own far side shows through
      body = new THREE.Mesh(geometry, new THREE.MeshStandardMaterial({
        color: 0x9aa5b1, roughness: 0.9, transparent: true, opacity: 0.55, depthWrite: false,
        side: THREE.DoubleSide }));
    } else {
      body = new THREE.Points(geometry, new THREE.PointsMaterial({ color: 0x9aa5b1, size: 0.008 }));
    }
    body.userData.n = nBody;
    body.name = "body";
    scene.add(body);
  } else {
    $("show-body").disabled = true;
    $("show-body").checked = false;
  }

  const errors = arrays.error_mm;
  if (errors) {
    $("show-error").disabled = false;
    $("show-error").checked = true;
    $("legend").hidden = false;
    $("truth").textContent = header.ground_truth;
  }

  // Frame the first frame; the data are Z-up, facing -Y: look from the front.
  const first = new THREE.Box3().setFromBufferAttribute(
    new THREE.BufferAttribute(cloth.data.subarray(0, nVerts * 3), 3));
  if (arrays.body_vertices) {
    const n = arrays.body_vertices.shape[1];
    first.union(new THREE.Box3().setFromBufferAttribute(
      new THREE.BufferAttribute(arrays.body_vertices.data.subarray(0, n * 3), 3)));
  }
  const centre = first.getCenter(new THREE.Vector3());
  const radius = Math.max(first.getSize(new THREE.Vector3()).length() / 2, 0.1);
  const camera = new THREE.PerspectiveCamera(35, canvas.width / canvas.height, radius / 50, radius * 50);
  camera.up.set(0, 0, 1);
  camera.position.set(centre.x + radius * 0.6, centre.y - radius * 3.9, centre.z + radius * 0.4);
  const controls = new OrbitControls(camera, canvas);
  controls.target.copy(centre);
  controls.update();

  function setFrame(f) {
    state.frame = f;
    clothPositions.set(cloth.data.subarray(f * nVerts * 3, (f + 1) * nVerts * 3));
    clothGeometry.attributes.position.needsUpdate = true;
    clothGeometry.computeVertexNormals();
    const useError = errors && $("show-error").checked;
    if (useError) {
      for (let i = 0; i < nVerts; i++) errorColour(errors.data[f * nVerts + i], colours, i);
      clothGeometry.attributes.color.needsUpdate = true;
    }
    if (clothMaterial.vertexColors !== Boolean(useError)) {
      clothMaterial.vertexColors = Boolean(useError);
      clothMaterial.color.set(useError ? 0xffffff : 0xd9825b);
      clothMaterial.needsUpdate = true;
    }
    if (body) {
      const n = body.userData.n;
      const pos = body.geometry.attributes.position;
      pos.array.set(arrays.body_vertices.data.subarray(f * n * 3, (f + 1) * n * 3));
      pos.needsUpdate = true;
      if (arrays.body_faces) body.geometry.computeVertexNormals();
      body.visible = $("show-body").checked;
    }
    $("scrub").value = String(f);
    $("frame").textContent = `${f + 1} / ${frames}`;
  }

  $("scrub").max = String(frames - 1);
  $("scrub").addEventListener("input", (e) => { state.playing = false; $("play").textContent = "Play"; setFrame(Number(e.target.value)); });
  $("play").addEventListener("click", () => { state.playing = !state.playing; $("play").textContent = state.playing ? "Pause" : "Play"; });
  $("speed").addEventListener("change", (e) => { state.speed = Number(e.target.value); });
  $("show-error").addEventListener("change", () => setFrame(state.frame));
  $("show-body").addEventListener("change", () => setFrame(state.frame));

  let clock = 0;
  let last = performance.now();
  setFrame(0);
  function tick(now) {
    const dt = (now - last) / 1000;
    last = now;
    if (state.playing && frames > 1) {
      clock += dt * header.fps * state.speed;
      const f = Math.floor(clock) % frames;
      if (f !== state.frame) setFrame(f);
    }
    controls.update();
    renderer.render(scene, camera);
    state.rendered += 1;
    state.ready = true;
    requestAnimationFrame(tick);
  }
  requestAnimationFrame(tick);
}

main().catch((error) => {
  state.error = String(error);
  $("viewer-notes").textContent = `Preview failed: ${error.message}`;
});
