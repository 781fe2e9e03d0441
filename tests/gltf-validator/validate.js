// validate.js -- Khronos's glTF validator (npm gltf-validator) over the
// .glb files named on the command line.  Prints one line per file (its
// error, warning, info and hint counts) and every error and warning
// message; exits 1 when any file has an error or a warning, 2 on a file
// it cannot read.  Run by tests/test_gltf_validator.c.
'use strict';
const fs = require('fs');
const validator = require('gltf-validator');

async function main(files) {
  let bad = 0;
  for (const f of files) {
    let data;
    try {
      data = new Uint8Array(fs.readFileSync(f));
    } catch (e) {
      console.log(`${f}: cannot read: ${e.message}`);
      process.exit(2);
    }
    const r = await validator.validateBytes(data, { uri: f, maxIssues: 100 });
    const i = r.issues;
    console.log(`${f}: ${i.numErrors} errors, ${i.numWarnings} warnings, ${i.numInfos} infos, ` +
                `${i.numHints} hints`);
    for (const m of i.messages)
      if (m.severity <= 1)
        console.log(`  ${m.severity === 0 ? 'error' : 'warning'} ${m.code} at ${m.pointer}: ${m.message}`);
    if (i.numErrors || i.numWarnings)
      bad = 1;
  }
  process.exit(bad);
}

main(process.argv.slice(2)).catch((e) => {
  console.log(`validator failed: ${e && e.stack ? e.stack : e}`);
  process.exit(2);
});
