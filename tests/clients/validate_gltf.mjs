// SPDX-License-Identifier: AGPL-3.0-or-later
// Runs the Khronos glTF validator (npm gltf-validator) on one .glb/.gltf file and prints its JSON report to stdout
// (issues.numErrors, issues.numWarnings, issues.messages, info, ...). Exit code 0 when the validator ran (whatever it
// found), 2 on a usage error or when the file cannot be read, 3 when the validator itself rejected the input.
// usage: node validate_gltf.mjs FILE
// Install: npm ci --prefix tests/clients
import { readFile } from 'node:fs/promises';
import path from 'node:path';
import validator from 'gltf-validator';

const file = process.argv[2];
if (!file || process.argv.length > 3) {
  console.error('usage: node validate_gltf.mjs FILE');
  process.exit(2);
}
let bytes;
try {
  bytes = new Uint8Array(await readFile(file));
} catch (e) {
  console.error(`validate_gltf.mjs: cannot read ${file}: ${e.message}`);
  process.exit(2);
}
try {
  const report = await validator.validateBytes(bytes, {
    uri: path.basename(file),
    maxIssues: 0,  // unlimited
    writeTimestamp: false,
    externalResourceFunction: (uri) => readFile(path.resolve(path.dirname(file), decodeURIComponent(uri)))
        .then((b) => new Uint8Array(b)),
  });
  process.stdout.write(JSON.stringify(report, null, 2) + '\n');
} catch (e) {
  console.error(`validate_gltf.mjs: the validator rejected ${file}: ${e}`);
  process.exit(3);
}
