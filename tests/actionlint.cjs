// Lint GitHub workflow files with actionlint (its WebAssembly build, the npm package `actionlint`, which make setup
// installs): node tests/actionlint.cjs <the package's node.cjs> FILE...; prints each finding, exits 1 when there is one.
const { createLinter } = require(process.argv[2]);
const fs = require("fs");
(async () => {
  const lint = await createLinter();
  let n = 0;
  for (const f of process.argv.slice(3)) {
    for (const r of lint(fs.readFileSync(f, "utf8"), f)) { console.log(`${r.file}:${r.line}:${r.column}: ${r.message} [${r.kind}]`); n++; }
  }
  process.exit(n ? 1 : 0);
})();
