// Validate a .gltf/.glb with the Khronos validator; prints the report as JSON.
// Usage: node validate_gltf.mjs FILE   (exit 0 = no errors, 1 = errors, 2 = usage)
import { readFile } from "node:fs/promises";
import path from "node:path";
import validator from "gltf-validator";

const file = process.argv[2];
if (!file) {
  console.error("usage: node validate_gltf.mjs FILE");
  process.exit(2);
}
const data = new Uint8Array(await readFile(file));
const report = await validator.validateBytes(data, {
  uri: path.basename(file),
  externalResourceFunction: (uri) =>
    readFile(path.resolve(path.dirname(file), decodeURIComponent(uri))).then((b) => new Uint8Array(b)),
});
console.log(JSON.stringify(report.issues, null, 1));
process.exit(report.issues.numErrors > 0 ? 1 : 0);
