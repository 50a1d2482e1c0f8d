"""The textured avatar.glb in a real client: three.js's GLTFLoader in headless Chromium.

The page is the report's viewer (workflow/scripts/viewer_html.py: three.js inlined, the glb
inside); skipped, with the reason, where Chromium or three.js is missing (make setup installs
both where apt and npm are present).
"""

import shutil
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

NODE = REPO / ".venv" / "node" / "node_modules"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
W, H, FOCAL = 300, 600, 560.0

pytestmark = pytest.mark.skipif(
    CHROMIUM is None
    or not (NODE / "three" / "build" / "three.core.js").is_file()
    or not (NODE / ".bin" / "esbuild").is_file(),
    reason="chromium, three.js or esbuild is missing (make setup installs them where apt and npm are present)",
)


def chromium(url: str, *extra, budget_ms: int = 15000) -> subprocess.CompletedProcess:
    flags = ["--headless=new", "--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader"]
    flags += ["--force-device-scale-factor=1", "--hide-scrollbars", f"--window-size={W},{H}"]
    cmd = [CHROMIUM, *flags, f"--virtual-time-budget={budget_ms}", *extra, url]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def avatar(tmp_path_factory):
    """A textured, skinned avatar.glb of the body model (texture from its vertex colours) and its viewer."""
    from avatar_steps import body, export, pipeline, texture

    b = body.make_body([0.5, 0.5, 0.5, 0.5, 0.5, 0.5], {"upperarm01.L": [0, 0, 8], "upperarm01.R": [0, 0, -8]}, 0.0)
    colors = np.full((len(b.vertices), 3), 180, np.uint8)
    av = pipeline.skinned_avatar(b.vertices, b.faces, colors, b.joints)
    av.atlas = texture.uv_atlas(b.vertices, b.faces)
    av.texture = texture.bake(b.vertices, b.faces, av.atlas, [], [], [], colors, size=512).texture
    out = tmp_path_factory.mktemp("browser")
    export.write_glb(out / "avatar.glb", av)
    html = out / "viewer.html"
    rc = subprocess.run(
        [sys.executable, str(REPO / "workflow" / "scripts" / "viewer_html.py"), out / "avatar.glb", html]
    )
    assert rc.returncode == 0
    return out, html


def camera():
    from avatar_steps.cameras import turntable_cameras

    return turntable_cameras([30], 3.2, 1.0, 0.9, W, H, FOCAL)[0]


def query(cam, bend="") -> str:
    fov = np.degrees(2 * np.arctan(H / 2 / FOCAL))
    eye = ",".join(f"{x:.6f}" for x in cam.center)
    return f"?w={W}&h={H}&fov={fov:.6f}&eye={eye}&target=0,0.9,0&still&flat" + (f"&bend={bend}" if bend else "")


def screenshot_mask(html, q, path):
    r = chromium(html.as_uri() + q, f"--screenshot={path}")
    assert path.is_file(), r.stderr[-2000:]
    import cv2

    img = cv2.imread(str(path))
    assert img.shape[:2] == (H, W)
    return img.max(axis=2) > 128


def iou(a, b):
    return float((a & b).sum() / max((a | b).sum(), 1))


def test_three_loads_the_skin_and_a_turned_bone_moves_the_limb(avatar):
    from scipy.spatial.transform import Rotation

    from avatar_steps import export
    from avatar_steps.render import MeshRenderer

    out, html = avatar
    cam = camera()
    dom = chromium(html.as_uri() + query(cam), "--dump-dom").stdout
    assert "<title>ready: 17 bones</title>" in dom, dom[:300]
    av, ibm, _ = export.read_glb(out / "avatar.glb")
    rest = MeshRenderer(av.vertices, av.faces).render(cam, need=("mask",)).mask
    posed_v, _ = export.pose_vertices(av, ibm, {"l_elbow": Rotation.from_euler("x", -70, degrees=True).as_matrix()})
    posed = MeshRenderer(posed_v, av.faces).render(cam, need=("mask",)).mask
    assert iou(rest, posed) < 0.97  # the bend shows in this view
    shot_rest = screenshot_mask(html, query(cam), out / "rest.png")
    shot_posed = screenshot_mask(html, query(cam, "l_elbow:-70:x"), out / "posed.png")
    assert iou(shot_rest, rest) >= 0.97, iou(shot_rest, rest)
    assert iou(shot_posed, posed) >= 0.97, iou(shot_posed, posed)
    assert iou(shot_posed, rest) < iou(shot_posed, posed) - 0.01


def test_the_viewer_turns_the_avatar_without_console_errors(avatar):
    import re

    import cv2

    out, html = avatar
    dom = chromium(html.as_uri(), "--dump-dom", budget_ms=6000).stdout
    assert "<title>ready: 17 bones</title>" in dom, dom[:300]  # console.error would set "error: ..."
    # It turns by itself: the turn the page reports has grown from 0 (how far depends on the
    # machine's speed under virtual time, so only its sign is asserted).
    yaw = re.search(r'data-yaw="([-0-9.]+)"', dom)
    assert yaw and float(yaw.group(1)) > 0, dom[:300]
    shots = []
    for deg in (0, 90):
        p = out / f"turn_{deg}.png"
        chromium(html.as_uri() + f"?yaw={deg}&still", f"--screenshot={p}")
        shots.append(cv2.imread(str(p)).astype(int))
    bg = np.array([0x2A, 0x24, 0x20])  # BGR of the page's background
    drawn = [np.abs(s - bg).max(axis=2) > 30 for s in shots]
    assert all(0.03 < d.mean() < 0.6 for d in drawn), [d.mean() for d in drawn]
    # A quarter turn shows the body from the side: the silhouettes differ.
    assert iou(drawn[0], drawn[1]) < 0.8, iou(drawn[0], drawn[1])


HARNESS = """<!DOCTYPE html><html><head><title>harness</title><style>body{margin:0}</style></head><body>
<iframe id="r" src="REPORT" style="border:0;width:WIDTHpx;height:HEIGHTpx"></iframe>
<script>
const r = document.getElementById("r");
const errors = [];
let shown = false, viewer = null;
// Once the report's app is up (a global binding of its scripts), open the first 3D viewer as a
// click on it in the Avatar category does, and listen to the report's errors and to what the
// viewer, in its own frame (a data: URL, another origin), tells its parent.
const poll = setInterval(() => {
  const w = r.contentWindow;
  let app, results;
  try { app = w.eval("typeof app === 'undefined' ? null : app"); results = w.eval("results"); } catch (e) { return; }
  if (!app || !app.setView || shown) return;
  shown = true;
  clearInterval(poll);
  w.addEventListener("error", (e) => errors.push(String(e.message)));
  w.addEventListener("message", (e) => { if (e.data && e.data.title) viewer = e.data; });
  const ce = w.console.error;
  w.console.error = (...a) => { errors.push(a.join(" ")); ce(...a); };
  const path = Object.keys(results).find((k) => k.endsWith("viewer.html"));
  if (!path) { document.title = "errors: no viewer.html in the report"; return; }
  app.setView({ content: "html", contentPath: results[path].data_uri, resultPath: path });
  const done = setInterval(() => {
    if (errors.length) document.title = "errors: " + errors.join("; ");
    else if (viewer && viewer.title.startsWith("error")) document.title = "errors: " + viewer.title;
    else if (viewer && viewer.yaw > 0) document.title = "shown: " + viewer.title + " yaw " + viewer.yaw.toFixed(1);
    else return;
    clearInterval(done);
  }, 100);
}, 100);
</script></body></html>"""


def report_shots(report, out, size=(1000, 800)):
    """The report with its first 3D viewer open: the page's DOM, and a screenshot."""
    import cv2

    page = out / "harness.html"
    html = HARNESS.replace("REPORT", report.as_uri()).replace("WIDTH", str(size[0])).replace("HEIGHT", str(size[1]))
    page.write_text(html)
    flags = ("--allow-file-access-from-files", f"--window-size={size[0]},{size[1]}")
    dom = chromium(page.as_uri(), *flags, "--enable-logging=stderr", "--v=0", "--dump-dom", budget_ms=20000)
    p = out / "report.png"
    chromium(page.as_uri(), *flags, f"--screenshot={p}", budget_ms=20000)
    return dom, cv2.imread(str(p)).astype(int)


def check_report(report, dom, shot):
    import base64
    import io
    import re

    from PIL import Image

    # The viewer inside the report drew the skin and turned it, with no error in either page.
    assert "<title>shown: ready: 17 bones yaw " in dom.stdout, dom.stdout[:500]
    assert "Uncaught" not in dom.stderr, [ln for ln in dom.stderr.splitlines() if "Uncaught" in ln][:3]
    # The viewer on the page: its background colour and the avatar on it.
    bg = np.array([0x2A, 0x24, 0x20])
    pane = np.abs(shot - bg).max(axis=2) <= 3
    assert pane.mean() > 0.05, pane.mean()
    rows, cols = np.nonzero(pane)
    box = (slice(rows.min(), rows.max() + 1), slice(cols.min(), cols.max() + 1))
    drawn = np.abs(shot[box] - bg).max(axis=2) > 30
    assert 0.01 < drawn.mean() < 0.7, drawn.mean()
    # The report also holds the turntable, an animated PNG whose frames a quarter turn apart differ.
    uri = re.search(r"turntable\.png;base64,([A-Za-z0-9+/=]+)", report.read_text()).group(1)
    im = Image.open(io.BytesIO(base64.b64decode(uri)))
    assert im.n_frames >= 12
    sil = []
    for k in (0, im.n_frames // 4):
        im.seek(k)
        sil.append(np.abs(np.asarray(im.convert("RGB"), int) - bg[::-1]).max(axis=2) > 30)
    assert iou(sil[0], sil[1]) < 0.9, iou(sil[0], sil[1])


def test_a_snakemake_report_shows_the_turning_avatar(avatar, tmp_path):
    """The report's path on a one-rule workflow (the report rule's two scripts): Snakemake's
    report opened in Chromium shows the viewer inline, turning the avatar, with no error."""
    out, _ = avatar
    wf = tmp_path / "wf"
    wf.mkdir()
    shutil.copy(out / "avatar.glb", wf / "avatar.glb")
    (wf / "caption.rst").write_text("The avatar.\n")
    scripts = REPO / "workflow" / "scripts"
    (wf / "Snakefile").write_text(
        'rule viewer:\n    input: "avatar.glb"\n'
        '    output: html=report("viewer.html", caption="caption.rst", category="Avatar"),\n'
        '            turntable=report("turntable.png", caption="caption.rst", category="Avatar")\n'
        f'    shell: "{sys.executable} {scripts}/viewer_html.py {{input}} {{output.html}} && "\n'
        f'           "{sys.executable} {scripts}/turntable_png.py {{input}} {{output.turntable}}"\n'
    )
    smk = [str(REPO / ".venv" / "bin" / "snakemake"), "--cores", "1", "-d", str(wf), "-s", str(wf / "Snakefile")]
    for extra in ([], ["--report", str(wf / "report.html")]):
        r = subprocess.run(smk + extra, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr[-2000:]
    check_report(wf / "report.html", *report_shots(wf / "report.html", tmp_path))
    # Inline: the page fits Chromium's 2 MB data: URL.
    assert len((wf / "viewer.html").read_bytes()) * 4 / 3 < 2 * 1024 * 1024


REPORT = REPO / "results" / "report.html"


@pytest.mark.skipif(not REPORT.is_file(), reason="results/report.html is made by make reproduce")
def test_the_reproduced_report_shows_the_turning_avatar(tmp_path):
    check_report(REPORT, *report_shots(REPORT, tmp_path))
