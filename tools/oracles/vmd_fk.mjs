// Reads a MikuMikuDance motion (.vmd) with mmd-parser (the parser three.js's MMD loader uses,
// converting MMD's left-handed axes to right-handed ones) and poses a model with it: every
// bone turns by its key relative to the model's rest pose, world rotations composing from the
// root down, as MMD does with IK off. The model (MODEL.json: [{name, parent, position}], rest
// positions in metres) comes from the caller. Prints, as JSON, every bone's world position at
// every keyed frame, the key rate and the IK switches of the file's first IK key.
//
//   node vmd_fk.mjs FILE.vmd MODEL.json
import { readFileSync } from 'node:fs';
import { createRequire } from 'node:module';
import * as THREE from 'three';

const { Parser } = createRequire(import.meta.url)('mmd-parser');
const UNITS_PER_METRE = 12.5;

const bytes = readFileSync(process.argv[2]);
const model = JSON.parse(readFileSync(process.argv[3], 'utf8'));
const buffer = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
const vmd = new Parser().parseVmd(buffer, true);

// Keys by bone and frame.
const keys = new Map();
let last = 0;
for (const m of vmd.motions) {
  if (!keys.has(m.boneName)) keys.set(m.boneName, new Map());
  keys.get(m.boneName).set(m.frameNum, m);
  last = Math.max(last, m.frameNum);
}
for (const bone of model) {
  if (!keys.has(bone.name)) throw new Error(`no keys for bone ${bone.name}`);
}

const frames = [];
for (let f = 0; f <= last; f++) {
  const world = [];
  const position = [];
  const out = {};
  model.forEach((bone, i) => {
    const key = keys.get(bone.name).get(f);
    if (key == null) throw new Error(`bone ${bone.name} has no key at frame ${f}`);
    const local = new THREE.Quaternion().fromArray(key.rotation);
    const moved = new THREE.Vector3().fromArray(key.position).divideScalar(UNITS_PER_METRE);
    const rest = new THREE.Vector3().fromArray(bone.position);
    if (bone.parent == null) {
      position[i] = rest.clone().add(moved);
      world[i] = local;
    } else {
      const p = bone.parent;
      const offset = rest.clone().sub(new THREE.Vector3().fromArray(model[p].position)).add(moved);
      position[i] = position[p].clone().add(offset.applyQuaternion(world[p]));
      world[i] = world[p].clone().multiply(local);
    }
    out[bone.name] = position[i].toArray();
  });
  frames.push(out);
}

// The sections mmd-parser stops before: lights (28 bytes each), self-shadows (9), then the
// visibility-and-IK keys.
const dv = new DataView(buffer);
let at = 30 + 20 + 4 + 111 * vmd.motions.length + 4 + 23 * vmd.morphs.length + 4 + 61 * vmd.cameras.length;
const u32 = () => { const v = dv.getUint32(at, true); at += 4; return v; };
const lights = u32(); at += 28 * lights;
const shadows = u32(); at += 9 * shadows;
const ik = {};
if (at < buffer.byteLength && u32() > 0) {
  at += 4 + 1; // frame, shown
  const count = u32();
  const decoder = new TextDecoder('shift_jis');
  for (let i = 0; i < count; i++) {
    const raw = new Uint8Array(buffer, at, 20);
    const end = raw.indexOf(0);
    ik[decoder.decode(raw.subarray(0, end < 0 ? 20 : end))] = dv.getUint8(at + 20) !== 0;
    at += 21;
  }
}
console.log(JSON.stringify({ fps: 30, frames, ik, model: vmd.metadata.name }));
