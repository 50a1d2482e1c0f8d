// The Khronos glTF Validator on one file: prints {errors, warnings, infos, codes} as JSON.
const fs = require("fs");
const validator = require("gltf-validator");
validator
  .validateBytes(new Uint8Array(fs.readFileSync(process.argv[2])))
  .then((report) => {
    const codes = {};
    for (const m of report.issues.messages) codes[m.code] = (codes[m.code] || 0) + 1;
    const i = report.issues;
    console.log(JSON.stringify({ errors: i.numErrors, warnings: i.numWarnings, infos: i.numInfos, codes }));
  })
  .catch((e) => {
    console.error(String(e));
    process.exit(1);
  });
