// Validate glTF/GLB files with the Khronos glTF-Validator.
// Usage: node validate-gltf.js FILE...   Prints one JSON line per file:
// {"file", "errors", "warnings", "infos", "messages": [...]}. Exit 1 if any file has errors.
'use strict';
const fs = require('fs');
const path = require('path');
const validator = require('gltf-validator');

async function main() {
  const files = process.argv.slice(2);
  if (files.length === 0) {
    console.error('usage: node validate-gltf.js FILE...');
    process.exit(2);
  }
  let failed = false;
  for (const file of files) {
    const bytes = new Uint8Array(fs.readFileSync(file));
    const report = await validator.validateBytes(bytes, {
      uri: path.basename(file),
      maxIssues: 50,
      externalResourceFunction: (uri) => Promise.reject(new Error('external resources are not used: ' + uri)),
    });
    const issues = report.issues;
    const messages = issues.messages.map((m) => `${m.severity === 0 ? 'error' : m.severity === 1 ? 'warning' : 'info'} ${m.code} ${m.pointer || ''}: ${m.message}`);
    console.log(JSON.stringify({ file, errors: issues.numErrors, warnings: issues.numWarnings, infos: issues.numInfos, messages }));
    if (issues.numErrors > 0) failed = true;
  }
  process.exit(failed ? 1 : 0);
}

main().catch((e) => { console.error(e && e.stack || String(e)); process.exit(3); });
