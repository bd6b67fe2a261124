// Load a .glb written by clothlayer with three.js's own GLTFLoader, play its morph-target
// animation with an AnimationMixer and print, as JSON, the positions three.js would draw at
// the requested frames. tests/clothlayer/test_glb_threejs.py compares them with the sequence.
// Usage: node check_glb.mjs FILE.glb FPS FRAME [FRAME ...]
import { readFileSync } from "node:fs";
import { AnimationMixer } from "three";
import { GLTFLoader } from "three/examples/jsm/loaders/GLTFLoader.js";

const [file, fps, ...frames] = process.argv.slice(2);
const buf = readFileSync(file);
const data = buf.buffer.slice(buf.byteOffset, buf.byteOffset + buf.byteLength);
new GLTFLoader().parse(data, "", (gltf) => {
  const meshes = [];
  gltf.scene.traverse((o) => { if (o.isMesh) meshes.push(o); });
  const mesh = meshes.find((m) => m.name === "clothing") || meshes[0];
  const mixer = new AnimationMixer(gltf.scene);
  for (const clip of gltf.animations) mixer.clipAction(clip).play();
  const base = mesh.geometry.attributes.position.array;
  const deltas = mesh.geometry.morphAttributes.position || [];
  const relative = mesh.geometry.morphTargetsRelative;
  const out = {};
  for (const f of frames.map(Number)) {
    mixer.setTime(f / Number(fps));
    const w = mesh.morphTargetInfluences;
    const pos = Float64Array.from(base);
    deltas.forEach((attr, i) => {
      if (!w[i]) return;
      for (let k = 0; k < pos.length; k++) {
        pos[k] += w[i] * (relative ? attr.array[k] : attr.array[k] - base[k]);
      }
    });
    out[f] = Array.from(pos);
  }
  console.log(JSON.stringify({
    meshes: meshes.map((m) => m.name),
    morph_targets: deltas.length,
    duration: gltf.animations.length ? gltf.animations[0].duration : null,
    frames: out,
  }));
}, (err) => { console.error(String(err)); process.exit(1); });
