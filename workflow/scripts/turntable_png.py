"""An animated PNG of the textured avatar turning, for the report (which shows images inline).

    python workflow/scripts/turntable_png.py AVATAR.glb OUT.png [--frames 24]

The avatar of ``avatar.glb`` (its texture where it has one, else its vertex colours) rendered
unlit by the project's renderer from cameras around it, one frame each (APNG through Pillow,
looping). Snakemake's report shows HTML results in an iframe whose data: URL Chromium caps at
2 MB, under the size of the 3D viewer (three.js and the glb inside); the report shows this
beside it, and the viewer opens from the run folder (figures/viewer.html).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from avatar_steps import export, texture  # noqa: E402
from avatar_steps.cameras import turntable_cameras  # noqa: E402
from avatar_steps.render import MeshRenderer  # noqa: E402


def frames(glb: Path, n: int, width: int = 240, height: int = 480) -> list:
    av, _, _ = export.read_glb(glb)
    c = av.vertices.mean(0)
    cams = turntable_cameras(np.arange(n) * 360.0 / n, 3.2, 1.0, float(c[1]), width, height, 520.0)
    cams = [type(k)(k.id, k.width, k.height, k.K, k.R, k.R @ np.array([-c[0], 0, -c[2]]) + k.t) for k in cams]
    bg = np.array([42, 36, 32], np.uint8)[::-1]
    if av.texture is not None:
        shots = texture.render_textured(av.vertices, av.faces, av.atlas, av.texture, cams)
    else:
        r = MeshRenderer(av.vertices, av.faces, av.colors)
        shots = [(g.rgb, g.mask) for g in (r.render(k, shade=False) for k in cams)]
        r.release()
    return [np.where(m[..., None], rgb, bg) for rgb, m in shots]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("glb")
    p.add_argument("out")
    p.add_argument("--frames", type=int, default=24)
    a = p.parse_args(argv)
    glb = Path(a.glb)
    if not glb.is_file():
        print(f"error: {glb}: (file): an avatar.glb from the export stage", file=sys.stderr)
        return 2
    from PIL import Image

    imgs = [Image.fromarray(f) for f in frames(glb, max(2, a.frames))]
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    imgs[0].save(tmp, format="PNG", save_all=True, append_images=imgs[1:], duration=120, loop=0)
    tmp.replace(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
