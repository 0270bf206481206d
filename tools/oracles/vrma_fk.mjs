// Reads a VRM Animation (.vrma) the way a VRM avatar does: three.js's GLTFLoader with
// three-vrm's VRMAnimationLoaderPlugin, which turns every humanoid rotation into one relative
// to the T-pose and the humanoid parent. Poses the file's own humanoid rest skeleton with those
// tracks (forward kinematics over the VRM bone hierarchy) and prints, as JSON, the world
// position of every humanoid bone at every key time.
//
//   node vrma_fk.mjs FILE.vrma
import { readFileSync } from 'node:fs';
import * as THREE from 'three';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';
import { VRMAnimationLoaderPlugin } from '@pixiv/three-vrm-animation';
import { VRMHumanBoneParentMap } from '@pixiv/three-vrm-core';

const bytes = readFileSync(process.argv[2]);
const loader = new GLTFLoader();
loader.register((parser) => new VRMAnimationLoaderPlugin(parser));
const buffer = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
const gltf = await loader.parseAsync(buffer, '');
const animation = gltf.userData.vrmAnimations[0];
const ext = gltf.parser.json.extensions.VRMC_vrm_animation;

// Rest world positions of the humanoid bones.
gltf.scene.updateWorldMatrix(true, true);
const rest = {};
for (const [bone, { node }] of Object.entries(ext.humanoid.humanBones)) {
  const object = await gltf.parser.getDependency('node', node);
  rest[bone] = object.getWorldPosition(new THREE.Vector3());
}
const parentOf = (bone) => {
  let p = VRMHumanBoneParentMap[bone];
  while (p != null && rest[p] == null) p = VRMHumanBoneParentMap[p];
  return p;
};
// Parents before children.
const order = [];
const visit = (bone) => {
  if (order.includes(bone)) return;
  const p = parentOf(bone);
  if (p != null) visit(p);
  order.push(bone);
};
Object.keys(rest).forEach(visit);

const hipsTrack = animation.humanoidTracks.translation.get('hips');
const times = hipsTrack.times;
const sample = (track, k, width) => Array.from(track.values.slice(k * width, (k + 1) * width));
const frames = [];
for (let k = 0; k < times.length; k++) {
  const world = {};
  const position = {};
  for (const bone of order) {
    const track = animation.humanoidTracks.rotation.get(bone);
    const local = track ? new THREE.Quaternion().fromArray(sample(track, k, 4)) : new THREE.Quaternion();
    const p = parentOf(bone);
    if (p == null) {
      position[bone] = new THREE.Vector3().fromArray(sample(hipsTrack, k, 3));
      world[bone] = local;
    } else {
      const offset = rest[bone].clone().sub(rest[p]).applyQuaternion(world[p]);
      position[bone] = position[p].clone().add(offset);
      world[bone] = world[p].clone().multiply(local);
    }
  }
  frames.push(Object.fromEntries(order.map((b) => [b, position[b].toArray()])));
}
console.log(JSON.stringify({ times: Array.from(times), frames }));
