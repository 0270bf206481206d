// Runs the Khronos glTF validator (npm `gltf-validator`) on a .glb or .gltf and prints its
// report's issue counts and messages as JSON.
//
//   node gltf_validate.mjs FILE
import { validateBytes } from 'gltf-validator';
import { readFileSync } from 'node:fs';

const report = await validateBytes(new Uint8Array(readFileSync(process.argv[2])), {
  maxIssues: 100,
});
console.log(JSON.stringify(report.issues));
