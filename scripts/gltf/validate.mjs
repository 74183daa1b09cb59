// Validates glTF/GLB files with the Khronos glTF validator: errors, warnings, infos and the first messages.
import validator from 'gltf-validator';
import fs from 'fs';
for (const f of process.argv.slice(2)) {
  const data = new Uint8Array(fs.readFileSync(f));
  const report = await validator.validateBytes(data);
  const i = report.issues;
  console.log(f, 'errors', i.numErrors, 'warnings', i.numWarnings, 'infos', i.numInfos);
  for (const m of i.messages.slice(0, 8)) console.log('  ', m.severity, m.code, m.message, m.pointer || '');
}
