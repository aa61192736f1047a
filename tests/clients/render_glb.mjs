// SPDX-License-Identifier: AGPL-3.0-or-later
// Renders a .glb with three.js (GLTFLoader + DRACOLoader, the Draco decoder served from three's
// examples/jsm/libs/draco/: no internet) in headless Chromium (Debian's /usr/bin/chromium driven by playwright-core,
// WebGL through SwiftShader), with a FIXED orthographic camera, on a white background, and saves the canvas as a PNG.
// Prints one JSON object to stdout:
//   {width, height, nonbackground_pixels (not white), bbox_px: [x0, y0, x1, y1] (inclusive, y down, null when empty),
//    meshes: [{name, vertices, triangles}] as three.js loaded them, probes_rgba,
//    errors: [console errors, page errors, failed requests, HTTP errors], aborted_requests: [URLs Chromium reported as
//    net::ERR_ABORTED although the page read them: informational]}
// Exit code 0 when the page rendered (check "errors" anyway), 1 when it did not, 2 on a usage error.
//
// usage: node render_glb.mjs FILE.glb OUT.png --view JSON
//   JSON (every key optional): {"width": 512, "height": 512,        canvas pixels
//                               "position": [0, 0, 10],             camera position, glTF metres
//                               "look_at": [0, 0, 0], "up": [0, 1, 0],
//                               "left": -0.2, "right": 0.2, "bottom": -0.2, "top": 0.2,  frustum in camera space, metres
//                               "near": 0.01, "far": 100,
//                               "probes": [[x, y], ...]}           pixels whose RGBA (0..255) to report
//   Output then also has probes_rgba: [[r, g, b, a], ...] in the order of "probes".
//   The default looks from anterior (camera on +Z looking at -Z, patient left on the viewer's right... as a glTF
//   viewer shows it: glTF +X to the right, +Y up). A pixel (px, py) covers camera-space
//   x in left + (px + [0, 1]) (right - left) / width, y in top - (py + [0, 1]) (top - bottom) / height.
// Install: npm ci --prefix tests/clients
import { createServer } from 'node:http';
import { readFile, writeFile } from 'node:fs/promises';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

const here = path.dirname(fileURLToPath(import.meta.url));
const threeRoot = path.join(here, 'node_modules', 'three');

function usage(msg) {
  console.error(`render_glb.mjs: ${msg}\nusage: node render_glb.mjs FILE.glb OUT.png --view JSON`);
  process.exit(2);
}

const args = process.argv.slice(2);
let viewJson = '{}';
const positional = [];
for (let i = 0; i < args.length; ++i) {
  if (args[i] === '--view') {
    if (i + 1 >= args.length) usage('--view needs a JSON argument');
    viewJson = args[++i];
  } else {
    positional.push(args[i]);
  }
}
if (positional.length !== 2) usage('expected FILE.glb and OUT.png');
const [glbFile, pngFile] = positional;
let view;
try {
  view = JSON.parse(viewJson);
} catch (e) {
  usage(`--view is not JSON: ${e.message}`);
}
view = {
  width: 512, height: 512, position: [0, 0, 10], look_at: [0, 0, 0], up: [0, 1, 0],
  left: -0.2, right: 0.2, bottom: -0.2, top: 0.2, near: 0.01, far: 100, ...view,
};

let glb;
try {
  glb = await readFile(glbFile);
} catch (e) {
  usage(`cannot read ${glbFile}: ${e.message}`);
}

const page_html = `<!doctype html>
<html><head><meta charset="utf-8"><style>html,body{margin:0;background:#fff}</style>
<script type="importmap">{"imports": {"three": "/three/build/three.module.js",
  "three/addons/": "/three/examples/jsm/"}}</script></head>
<body><script type="module">
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { DRACOLoader } from 'three/addons/loaders/DRACOLoader.js';
try {
  const view = await (await fetch('/view.json')).json();
  const renderer = new THREE.WebGLRenderer({ antialias: false, preserveDrawingBuffer: true });
  renderer.setPixelRatio(1);
  renderer.setSize(view.width, view.height);
  document.body.appendChild(renderer.domElement);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xffffff);
  const camera = new THREE.OrthographicCamera(view.left, view.right, view.top, view.bottom, view.near, view.far);
  camera.position.fromArray(view.position);
  camera.up.fromArray(view.up);
  camera.lookAt(new THREE.Vector3().fromArray(view.look_at));
  camera.updateMatrixWorld();
  scene.add(new THREE.AmbientLight(0xffffff, 0.8));
  const sun = new THREE.DirectionalLight(0xffffff, 2.0);
  sun.position.fromArray(view.position);
  scene.add(sun);
  const draco = new DRACOLoader();
  draco.setDecoderPath('/three/examples/jsm/libs/draco/');
  const loader = new GLTFLoader();
  loader.setDRACOLoader(draco);
  const gltf = await loader.loadAsync('/model.glb');
  scene.add(gltf.scene);
  const meshes = [];
  gltf.scene.traverse((o) => {
    if (!o.isMesh) return;
    const g = o.geometry;
    meshes.push({ name: o.name, vertices: g.attributes.position.count,
                  triangles: (g.index ? g.index.count : g.attributes.position.count) / 3 });
  });
  renderer.render(scene, camera);
  const gl = renderer.getContext();
  const w = view.width, h = view.height;
  const px = new Uint8Array(w * h * 4);
  gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
  let count = 0, x0 = w, y0 = h, x1 = -1, y1 = -1;
  for (let row = 0; row < h; ++row) {
    for (let x = 0; x < w; ++x) {
      const i = 4 * (row * w + x);
      if (px[i] > 250 && px[i + 1] > 250 && px[i + 2] > 250) continue;  // background (white)
      const y = h - 1 - row;  // readPixels starts at the bottom row
      ++count;
      x0 = Math.min(x0, x); x1 = Math.max(x1, x); y0 = Math.min(y0, y); y1 = Math.max(y1, y);
    }
  }
  const probes = (view.probes || []).map(([x, y]) => {
    const i = 4 * ((h - 1 - y) * w + x);
    return [px[i], px[i + 1], px[i + 2], px[i + 3]];
  });
  window.__result = { width: w, height: h, nonbackground_pixels: count,
                      bbox_px: count ? [x0, y0, x1, y1] : null, meshes, probes_rgba: probes,
                      png: renderer.domElement.toDataURL('image/png') };
  draco.dispose();
} catch (e) {
  window.__result = { error: String(e && e.stack ? e.stack : e) };
}
</script></body></html>`;

const types = { '.js': 'text/javascript', '.mjs': 'text/javascript', '.wasm': 'application/wasm',
                '.json': 'application/json', '.html': 'text/html' };
const server = createServer(async (req, res) => {
  try {
    const url = new URL(req.url, 'http://127.0.0.1');
    let body, type;
    if (url.pathname === '/') {
      body = page_html; type = 'text/html';
    } else if (url.pathname === '/view.json') {
      body = JSON.stringify(view); type = 'application/json';
    } else if (url.pathname === '/model.glb') {
      body = glb; type = 'model/gltf-binary';
    } else if (url.pathname === '/favicon.ico') {
      res.writeHead(204);
      res.end();
      return;
    } else if (url.pathname.startsWith('/three/')) {
      const file = path.resolve(threeRoot, '.' + decodeURIComponent(url.pathname.slice('/three'.length)));
      if (!file.startsWith(threeRoot + path.sep)) throw new Error('outside three');
      body = await readFile(file); type = types[path.extname(file)] || 'application/octet-stream';
    } else {
      throw new Error('not found');
    }
    res.writeHead(200, { 'Content-Type': type, 'Cache-Control': 'no-store' });
    res.end(body);
  } catch (e) {
    res.writeHead(404);
    res.end();
  }
});
await new Promise((resolve) => server.listen(0, '127.0.0.1', resolve));
const port = server.address().port;

const errors = [];
const aborted = [];
let browser;
let code = 1;
const guard = setTimeout(() => {
  errors.push('timed out after 120 s');
  finish(null);
}, 120000);

async function finish(result) {
  clearTimeout(guard);
  const out = { width: view.width, height: view.height, nonbackground_pixels: 0, bbox_px: null, meshes: [],
                probes_rgba: [], ...(result || {}), errors, aborted_requests: aborted };
  delete out.png;
  delete out.error;
  process.stdout.write(JSON.stringify(out) + '\n');
  try { if (browser) await browser.close(); } catch (e) { /* already gone */ }
  server.close();
  process.exit(code);
}

try {
  browser = await chromium.launch({
    executablePath: '/usr/bin/chromium',
    headless: true,
    args: ['--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist',
           '--disable-dev-shm-usage'],
  });
  const page = await browser.newPage({ viewport: { width: view.width, height: view.height }, deviceScaleFactor: 1 });
  page.on('console', (m) => { if (m.type() === 'error') errors.push(`console: ${m.text()}`); });
  page.on('pageerror', (e) => errors.push(`page: ${e.message}`));
  page.on('requestfailed', (r) => {
    const why = r.failure() ? r.failure().errorText : '';
    // Chromium now and then reports net::ERR_ABORTED for a fetch whose body three's FileLoader did read in full (it
    // streams the body for progress events): kept apart. A file that really did not arrive fails the load -> errors.
    if (why === 'net::ERR_ABORTED') aborted.push(r.url());
    else errors.push(`request failed: ${r.url()}: ${why}`);
  });
  page.on('response', (r) => { if (r.status() >= 400) errors.push(`HTTP ${r.status()}: ${r.url()}`); });
  await page.goto(`http://127.0.0.1:${port}/`);
  await page.waitForFunction(() => window.__result !== undefined, null, { timeout: 100000 });
  const result = await page.evaluate(() => window.__result);
  if (result.error) {
    errors.push(`render: ${result.error}`);
  } else {
    await writeFile(pngFile, Buffer.from(result.png.replace(/^data:image\/png;base64,/, ''), 'base64'));
    code = 0;
  }
  await finish(result);
} catch (e) {
  errors.push(`driver: ${e.message}`);
  await finish(null);
}
