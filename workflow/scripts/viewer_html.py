"""One self-contained HTML page that shows an avatar.glb in 3D (three.js, inlined: no network).

    python workflow/scripts/viewer_html.py AVATAR.glb OUT.html [--three DIR]

three.js (``three.core.js``, ``three.module.js``, ``GLTFLoader.js`` and the one helper it
imports) is taken from ``.venv/node/node_modules/three`` (``make setup``, pinned in
workflow/node/package.json) and put in the page as ``data:`` modules behind an import map,
the glb as base64: the page works offline and from a cluster's file system. The avatar turns
about its vertical axis (drag to turn it by hand); a slider bends the left elbow. The page's
title says ``ready: N bones`` once drawn, or ``error: ...``; the body's ``data-yaw`` the
current turn in degrees.

Query parameters (for tests): ``w``, ``h`` (canvas pixels), ``fov`` (vertical, degrees),
``eye`` and ``target`` (``x,y,z`` metres), ``bend`` (``joint:degrees:axis``, axis x, y or z),
``yaw`` (the starting turn, degrees), ``still`` (no turning), ``flat`` (unlit white on black: the silhouette).
"""

from __future__ import annotations

import argparse
import base64
import json
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
THREE = REPO / ".venv" / "node" / "node_modules" / "three"

PAGE = """<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>loading</title>
<style>html,body{margin:0;overflow:hidden;background:#20242a;color:#ddd;font:13px sans-serif}
#ui{position:absolute;left:10px;top:8px}canvas{display:block}</style>
<script type="importmap">IMPORTMAP</script></head>
<body><div id="ui">left elbow <input id="bend" type="range" min="0" max="120" value="0"> <span id="deg">0</span>&deg;</div>
<script type="module">
import * as THREE from "three";
import { GLTFLoader } from "three/addons/GLTFLoader.js";
const q = new URLSearchParams(location.search);
const vec = (s, d) => (s ? s.split(",").map(Number) : d);
const W = Number(q.get("w") || innerWidth), H = Number(q.get("h") || innerHeight);
const flat = q.has("flat");
if (flat) document.getElementById("ui").style.display = "none";
window.addEventListener("error", (e) => { document.title = "error: " + e.message; });
const consoleError = console.error;
console.error = (...a) => { document.title = "error: " + a.join(" "); consoleError(...a); };
// The texture through an <img> rather than createImageBitmap, which headless Chromium's
// virtual time never completes; the same PNG, decoded the same.
window.createImageBitmap = undefined;
const renderer = new THREE.WebGLRenderer({ antialias: !flat, preserveDrawingBuffer: true });
renderer.setPixelRatio(1);
renderer.setSize(W, H);
renderer.setClearColor(flat ? 0x000000 : 0x20242a);
document.body.appendChild(renderer.domElement);
const scene = new THREE.Scene();
const camera = new THREE.PerspectiveCamera(Number(q.get("fov") || 30), W / H, 0.05, 50);
const target = new THREE.Vector3(...vec(q.get("target"), [0, 0.9, 0]));
camera.position.set(...vec(q.get("eye"), [0, 1.0, 4.2]));
camera.lookAt(target);
if (!flat) {
  scene.add(new THREE.HemisphereLight(0xffffff, 0x444444, 2.0));
  const sun = new THREE.DirectionalLight(0xffffff, 1.5);
  sun.position.set(1, 2, 2);
  scene.add(sun);
}
const GLB = "GLB_BASE64";
const bytes = Uint8Array.from(atob(GLB), (c) => c.charCodeAt(0));
const root = new THREE.Group();
scene.add(root);
let bones = {}, mesh = null, yaw = (Number(q.get("yaw")) || 0) * Math.PI / 180, drag = null;
new GLTFLoader().parse(bytes.buffer, "", (gltf) => {
  root.add(gltf.scene);
  gltf.scene.traverse((o) => {
    if (o.isSkinnedMesh) {
      mesh = o;
      o.frustumCulled = false;
      if (flat) o.material = new THREE.MeshBasicMaterial({ color: 0xffffff, side: THREE.DoubleSide });
    }
  });
  for (const b of mesh.skeleton.bones) bones[b.name] = b;
  const bend = (q.get("bend") || "").split(":");
  if (bend[0]) turn(bend[0], Number(bend[1]), bend[2] || "x");
  draw();
  document.title = "ready: " + mesh.skeleton.bones.length + " bones";
}, (e) => { document.title = "error: " + e; });
function turn(name, deg, axis) {
  const a = new THREE.Vector3(axis === "x" ? 1 : 0, axis === "y" ? 1 : 0, axis === "z" ? 1 : 0);
  bones[name].quaternion.setFromAxisAngle(a, (deg * Math.PI) / 180);
}
function draw() {
  root.rotation.y = yaw;
  document.body.dataset.yaw = ((yaw * 180) / Math.PI).toFixed(1);
  renderer.render(scene, camera);
}
document.getElementById("bend").addEventListener("input", (e) => {
  document.getElementById("deg").textContent = e.target.value;
  turn("l_elbow", Number(e.target.value), "x");
  draw();
});
renderer.domElement.addEventListener("pointerdown", (e) => { drag = e.clientX; });
addEventListener("pointerup", () => { drag = null; });
addEventListener("pointermove", (e) => { if (drag !== null) { yaw += (e.clientX - drag) * 0.01; drag = e.clientX; draw(); } });
let last = performance.now();
function tick(t) {
  if (!q.has("still") && drag === null && mesh) { yaw += (t - last) * 0.0006; draw(); }
  last = t;
  requestAnimationFrame(tick);
}
requestAnimationFrame(tick);
</script></body></html>
"""


def data_module(text: str) -> str:
    return "data:text/javascript;base64," + base64.b64encode(text.encode()).decode()


def import_map(three: Path) -> dict:
    """The import map: three (its core a module of its own) and GLTFLoader with its helper, as data: URLs."""
    core = (three / "build" / "three.core.js").read_text()
    module = (three / "build" / "three.module.js").read_text().replace("'./three.core.js'", "'three/core'")
    jsm = three / "examples" / "jsm"
    loader = (jsm / "loaders" / "GLTFLoader.js").read_text()
    helpers = sorted(set(re.findall(r"'\.\./utils/(\w+\.js)'", loader)))
    loader = re.sub(r"'\.\./utils/(\w+\.js)'", r"'three/utils/\1'", loader)
    if not helpers or "'three/core'" not in module:
        raise SystemExit(f"viewer: unexpected three.js layout under {three} (want three@0.187.0)")
    imports = {"three": data_module(module), "three/core": data_module(core)}
    for h in helpers:  # the helpers import only "three"
        imports[f"three/utils/{h}"] = data_module((jsm / "utils" / h).read_text())
    imports["three/addons/GLTFLoader.js"] = data_module(loader)
    return {"imports": imports}


def viewer_html(glb: bytes, three: Path = THREE) -> str:
    """The page's text for the glb's bytes."""
    page = PAGE.replace("IMPORTMAP", json.dumps(import_map(three)))
    return page.replace("GLB_BASE64", base64.b64encode(glb).decode())


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("glb")
    p.add_argument("out")
    p.add_argument("--three", default=str(THREE), help="the three package folder (node_modules/three)")
    a = p.parse_args(argv)
    three = Path(a.three)
    if not (three / "build" / "three.core.js").is_file():
        print(f"error: {three}: (folder): three.js 0.187.0 (make setup installs it with npm)", file=sys.stderr)
        return 2
    glb = Path(a.glb)
    if not glb.is_file():
        print(f"error: {glb}: (file): an avatar.glb from the export stage", file=sys.stderr)
        return 2
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_text(viewer_html(glb.read_bytes(), three))
    tmp.replace(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
