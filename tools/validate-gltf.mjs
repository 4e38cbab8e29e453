// Validates a .glb/.gltf with the Khronos glTF validator; prints the report summary as JSON and
// exits non-zero when the validator reports errors.
import { readFile } from 'node:fs/promises';
import validator from 'gltf-validator';

const path = process.argv[2];
const bytes = new Uint8Array(await readFile(path));
const report = await validator.validateBytes(bytes, { maxIssues: 100 });
console.log(JSON.stringify({ issues: report.issues, info: report.info }, null, 1));
process.exit(report.issues.numErrors > 0 ? 1 : 0);
