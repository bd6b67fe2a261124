// Copy the pinned browser libraries from node_modules into the app's static folder, so that the
// dashboard never loads code from a CDN (studios often run air-gapped). OrbitControls imports the
// bare specifier 'three'; it is rewritten to the vendored file so no import map is needed (the
// dashboard's Content-Security-Policy allows no inline script).
import { copyFileSync, mkdirSync, readFileSync, writeFileSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";

const here = dirname(fileURLToPath(import.meta.url));
const three = join(here, "node_modules", "three");
const out = join(here, "..", "app", "dashboard", "static", "vendor");
mkdirSync(out, { recursive: true });
for (const name of ["three.module.js", "three.core.js"]) {
  copyFileSync(join(three, "build", name), join(out, name));
}
const controls = readFileSync(join(three, "examples", "jsm", "controls", "OrbitControls.js"), "utf8");
writeFileSync(join(out, "OrbitControls.js"), controls.replace(/from 'three';/g, "from './three.module.js';"));
const version = JSON.parse(readFileSync(join(three, "package.json"), "utf8")).version;
writeFileSync(join(out, "VERSION"), `three ${version}\n`);
console.log(`vendored three ${version} into ${out}`);
