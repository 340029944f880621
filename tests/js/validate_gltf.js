// Validate glTF/GLB files with the Khronos glTF validator; prints one JSON report summary per file.
// usage: node validate_gltf.js FILE...   (exit 1 if any file has errors)
const fs = require("fs");
const validator = require("gltf-validator");

async function main() {
  let bad = 0;
  for (const file of process.argv.slice(2)) {
    const report = await validator.validateBytes(new Uint8Array(fs.readFileSync(file)), {
      uri: file, maxIssues: 50,
    });
    const issues = report.issues;
    console.log(JSON.stringify({ file, errors: issues.numErrors, warnings: issues.numWarnings,
      messages: issues.messages.map((m) => `${m.severity} ${m.code} ${m.pointer || ""}: ${m.message}`) }));
    if (issues.numErrors > 0) bad += 1;
  }
  process.exit(bad ? 1 : 0);
}
main().catch((e) => { console.error(e); process.exit(2); });
