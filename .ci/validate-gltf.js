#!/usr/bin/env node
// Validates one .glb/.gltf file with the Khronos glTF-Validator and prints its JSON report.
// Usage: node validate-gltf.js FILE     (exit 0 when the report has no errors, 1 otherwise)
//        node validate-gltf.js --version
'use strict';
const fs = require('fs');
const path = require('path');
const validator = require('gltf-validator');

async function main(argv) {
  if (argv[0] === '--version') {
    console.log(`gltf-validator ${validator.version()}`);
    return 0;
  }
  if (argv.length !== 1) {
    console.error('usage: validate-gltf.js FILE');
    return 2;
  }
  const file = path.resolve(argv[0]);
  const report = await validator.validateBytes(new Uint8Array(fs.readFileSync(file)), {
    uri: path.basename(file),
    maxIssues: 0,
    writeTimestamp: false,
    externalResourceFunction: (uri) => new Promise((resolve, reject) => {
      fs.readFile(path.resolve(path.dirname(file), decodeURIComponent(uri)),
                  (err, data) => (err ? reject(err.toString()) : resolve(new Uint8Array(data))));
    }),
  });
  console.log(JSON.stringify(report, null, 2));
  return report.issues.numErrors === 0 ? 0 : 1;
}

main(process.argv.slice(2)).then((code) => { process.exitCode = code; },
                                 (err) => { console.error(String(err)); process.exitCode = 2; });
