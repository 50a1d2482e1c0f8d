"""One self-contained HTML page that shows an avatar.glb in 3D (three.js, inlined: no network).

    python workflow/scripts/viewer_html.py AVATAR.glb OUT.html [--node DIR]

three.js (0.187.0) and its GLTFLoader are bundled and minified with esbuild, both from
``.venv/node`` (``make setup``, pinned in workflow/node/package.json). The page carries that
bundle and a lighter copy of the glb (see ``viewer_glb``), each gzipped and base64-encoded, and
unpacks them with fflate's gunzip (three.js's copy, 5 kB): about 1.2 MB in all, so that it
works offline, from a cluster's file system and inside Snakemake's report, whose embedded pages
Chromium caps at 2 MB of ``data:`` URL. The avatar turns about its vertical axis (drag to turn
it by hand); a slider bends the left elbow. The page's title says ``ready: N bones`` once drawn,
or ``error: ...``; the body's ``data-yaw`` the current turn in degrees. Inside a frame it also
tells its parent (``postMessage``: ``{title, yaw}``), since a report's frame has its own origin.

Query parameters (for tests): ``w``, ``h`` (canvas pixels), ``fov`` (vertical, degrees),
``eye`` and ``target`` (``x,y,z`` metres), ``bend`` (``joint:degrees:axis``, axis x, y or z),
``yaw`` (the starting turn, degrees), ``still`` (no turning), ``flat`` (unlit white on black: the silhouette).
"""

from __future__ import annotations

import argparse
import base64
import gzip
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
NODE = REPO / ".venv" / "node"
# Chromium's longest URL; the report embeds the page as a base64 data: URL.
DATA_URL_LIMIT = 2 * 1024 * 1024
TEXTURE_SIZE = 1024  # the viewer's texture, at most (the glb keeps its own)

SHELL = """<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>loading</title>
<style>html,body{margin:0;overflow:hidden;background:#20242a;color:#ddd;font:13px sans-serif}
#ui{position:absolute;left:10px;top:8px}canvas{display:block}</style></head>
<body><div id="ui">left elbow <input id="bend" type="range" min="0" max="120" value="0"> <span id="deg">0</span>&deg;</div>
<script>INFLATE</script>
<script>
// The bundle and the glb, gzipped: unpacked here at once (no promise for a headless browser's
// virtual time to run past), then the bundle runs as a script of the page.
const unzip = (b64) => inflate.gunzipSync(Uint8Array.from(atob(b64), (c) => c.charCodeAt(0)));
try {
  window.AVATAR_GLB = unzip("GLB_GZ");
  const code = document.createElement("script");
  code.textContent = new TextDecoder().decode(unzip("CODE_GZ"));
  document.body.appendChild(code);
} catch (e) { document.title = "error: " + e; }
</script></body></html>
"""

VIEWER_JS = """
import * as THREE from "three";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
const q = new URLSearchParams(location.search);
const vec = (s, d) => (s ? s.split(",").map(Number) : d);
const W = Number(q.get("w") || innerWidth), H = Number(q.get("h") || innerHeight);
const flat = q.has("flat");
if (flat) document.getElementById("ui").style.display = "none";
let yaw = (Number(q.get("yaw")) || 0) * Math.PI / 180;
const tell = (title) => {
  if (title) document.title = title;
  if (parent !== window) parent.postMessage({ title: document.title, yaw: (yaw * 180) / Math.PI }, "*");
};
window.addEventListener("error", (e) => tell("error: " + e.message));
const consoleError = console.error;
console.error = (...a) => { tell("error: " + a.join(" ")); consoleError(...a); };
// The texture through an <img> rather than createImageBitmap, which headless Chromium's
// virtual time never completes; the same image, decoded the same.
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
const root = new THREE.Group();
scene.add(root);
let bones = {}, mesh = null, drag = null, told = 0;
new GLTFLoader().parse(window.AVATAR_GLB.buffer, "", (gltf) => {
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
  tell("ready: " + mesh.skeleton.bones.length + " bones");
}, (e) => tell("error: " + e));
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
  if (!q.has("still") && drag === null && mesh) {
    yaw += (t - last) * 0.0006;
    draw();
    if (t - told > 250) { told = t; tell(); }
  }
  last = t;
  requestAnimationFrame(tick);
}
requestAnimationFrame(tick);
"""


def bundle(source: str, node: Path = NODE, name: str = "") -> str:
    """``source`` with what it imports (three.js, GLTFLoader, fflate) as one minified script (esbuild).

    ``name``: the global the script's exports go to (none where empty).
    """
    esbuild = node / "node_modules" / ".bin" / "esbuild"
    cmd = [str(esbuild), "--bundle", "--minify", "--format=iife", "--log-level=error", "--sourcefile=viewer.js"]
    r = subprocess.run(
        cmd + ([f"--global-name={name}"] if name else []), input=source, capture_output=True, text=True, cwd=node
    )
    if r.returncode != 0:
        raise SystemExit(f"viewer: esbuild could not bundle three.js under {node}: {r.stderr.strip()[:300]}")
    return r.stdout


def viewer_glb(glb: bytes, texture_size: int = TEXTURE_SIZE) -> bytes:
    """A lighter copy of an avatar.glb for the page, the same avatar as three.js draws it.

    The texture is scaled to at most ``texture_size`` and stored as JPEG; normals (int8),
    texture coordinates (uint16), joint indices (uint8, 0 where their weight rounds to 0) and
    weights (uint8, summing to 255) are quantized as glTF's KHR_mesh_quantization and core
    rules allow; indices are uint16 where the vertices fit. Positions and the skin stay float, so the shape and the bending
    are the glb's.
    """
    import cv2
    import pygltflib as g

    gl = g.GLTF2.load_from_bytes(glb)
    blob = gl.binary_blob()
    views = [blob[v.byteOffset : v.byteOffset + v.byteLength] for v in gl.bufferViews]
    dtype = {g.FLOAT: np.float32, g.UNSIGNED_INT: np.uint32, g.UNSIGNED_SHORT: np.uint16, g.UNSIGNED_BYTE: np.uint8}
    width = {g.SCALAR: 1, g.VEC2: 2, g.VEC3: 3, g.VEC4: 4}

    def read(i):
        a = gl.accessors[i]
        return np.frombuffer(views[a.bufferView], dtype[a.componentType]).reshape(a.count, width[a.type])

    def put(i, arr, component, normalized=False):
        a = gl.accessors[i]
        views[a.bufferView] = np.ascontiguousarray(arr).tobytes()
        a.componentType, a.normalized, a.byteOffset = component, normalized or None, None

    prim = gl.meshes[0].primitives[0]
    at = prim.attributes
    if at.NORMAL is not None:
        n8 = np.zeros((gl.accessors[at.NORMAL].count, 4), np.int8)  # a vertex's attribute on 4 bytes
        n8[:, :3] = np.round(np.clip(read(at.NORMAL), -1, 1) * 127)
        put(at.NORMAL, n8, g.BYTE, True)
        gl.bufferViews[gl.accessors[at.NORMAL].bufferView].byteStride = 4
    if at.TEXCOORD_0 is not None:
        put(
            at.TEXCOORD_0,
            np.round(np.clip(read(at.TEXCOORD_0), 0, 1) * 65535).astype(np.uint16),
            g.UNSIGNED_SHORT,
            True,
        )
    w = read(at.WEIGHTS_0).astype(np.float64)
    w8 = np.round(w / np.maximum(w.sum(1, keepdims=True), 1e-12) * 255).astype(int)
    top = w8.argmax(1)
    w8[np.arange(len(w8)), top] += 255 - w8.sum(1)  # each vertex's weights sum to 255 exactly
    put(at.WEIGHTS_0, w8.astype(np.uint8), g.UNSIGNED_BYTE, True)
    put(at.JOINTS_0, np.where(w8 > 0, read(at.JOINTS_0), 0).astype(np.uint8), g.UNSIGNED_BYTE)
    if gl.accessors[at.POSITION].count < 65536:
        put(prim.indices, read(prim.indices).astype(np.uint16), g.UNSIGNED_SHORT)
    for im in gl.images:
        tex = cv2.imdecode(np.frombuffer(views[im.bufferView], np.uint8), cv2.IMREAD_COLOR)
        if max(tex.shape[:2]) > texture_size:
            tex = cv2.resize(tex, (texture_size, texture_size), interpolation=cv2.INTER_AREA)
        views[im.bufferView] = cv2.imencode(".jpg", tex, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes()
        im.mimeType = "image/jpeg"
    out = b""
    for v, data in zip(gl.bufferViews, views):
        out += b"\x00" * ((-len(out)) % 4)
        v.byteOffset, v.byteLength = len(out), len(data)
        out += data
    out += b"\x00" * ((-len(out)) % 4)
    gl.buffers[0].byteLength = len(out)
    gl.extensionsUsed = gl.extensionsRequired = ["KHR_mesh_quantization"]
    gl.set_binary_blob(out)
    return b"".join(gl.save_to_bytes())


def packed(data: bytes) -> str:
    """gzip (no timestamp: the same page for the same glb), then base64."""
    return base64.b64encode(gzip.compress(data, 9, mtime=0)).decode()


def viewer_html(glb: bytes, node: Path = NODE) -> str:
    """The page's text for the glb's bytes."""
    # gunzip from fflate (three.js's own copy), small enough to go in as it is.
    inflate = bundle('export { gunzipSync } from "three/addons/libs/fflate.module.js";', node, "inflate")
    page = SHELL.replace("INFLATE", inflate).replace("CODE_GZ", packed(bundle(VIEWER_JS, node).encode()))
    return page.replace("GLB_GZ", packed(viewer_glb(glb)))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("glb")
    p.add_argument("out")
    p.add_argument("--node", default=str(NODE), help="the npm folder holding node_modules/three and esbuild")
    a = p.parse_args(argv)
    node = Path(a.node)
    if (
        not (node / "node_modules" / "three" / "build" / "three.core.js").is_file()
        or not (node / "node_modules" / ".bin" / "esbuild").is_file()
    ):
        print(
            f"error: {node}: (folder): three.js 0.187.0 and esbuild (make setup installs them with npm)",
            file=sys.stderr,
        )
        return 2
    glb = Path(a.glb)
    if not glb.is_file():
        print(f"error: {glb}: (file): an avatar.glb from the export stage", file=sys.stderr)
        return 2
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    page = viewer_html(glb.read_bytes(), node)
    url = 4 * -(-len(page.encode()) // 3) + len("data:text/html;base64,")
    if url > DATA_URL_LIMIT:  # still a page of its own, but a report cannot show it inline
        print(f"warning: {out}: the page is {url / 2**20:.1f} MB as a data: URL, over Chromium's 2 MB", file=sys.stderr)
    tmp.write_text(page)
    tmp.replace(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
