"""The texture map against the vertex colours, and the bake's time.

    .venv/bin/python benchmarks/bench_texture.py [--work DIR] [--repeats 5]

Renders datasets_synthetic/hires.yaml (8 views of 1024x2048, fine prints) and its held-out
views, and wolf.yaml (256x512) and its held-out views, reconstructs each with the
``reconstruct`` command (its texture 2048x2048), then prints, per dataset, the held-out views'
PSNR over the subject's pixels of the vertex-coloured and of the textured avatar, the textured
one's SSIM, and the median time (wall and CPU) of baking the 2048x2048 texture from the input
views (texture.bake: texel map, views, fill, padding; the atlas apart).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from avatar_steps import color, io, texture  # noqa: E402
from avatar_steps import runfolder as rf  # noqa: E402
from avatar_steps.dataset import Dataset  # noqa: E402


def cli(*args):
    subprocess.run([sys.executable, "-m", "avatar_steps", *map(str, args)], check=True, cwd=REPO)


def views(ds: Dataset, cams, truth_masks=True):
    imgs = [io.read_image(ds.image_path(c.id), (c.width, c.height)) for c in cams]
    plates = [io.read_image(ds.background_path(c.id), (c.width, c.height)) for c in cams]
    masks = [io.read_mask(ds.root / "gt" / "masks" / f"{c.id}.png", (c.width, c.height)) for c in cams]
    return imgs, plates, masks


def measure(name: str, work: Path, repeats: int) -> dict:
    spec = REPO / "datasets_synthetic" / f"{name}.yaml"
    data, held, run = work / name, work / f"{name}_heldout", work / f"{name}_run"
    for path, extra in ((data, ()), (held, ("--heldout",))):
        if not path.is_dir():
            cli("render", spec, path, *extra)
    if not (run / rf.GLB).is_file():
        cli("reconstruct", data, run)
    V, F, C, _ = io.read_mesh(run / rf.AVATAR)
    atlas, tex = rf.read_texture(run, len(V), len(F))
    hd = Dataset(held)
    hc = hd.cameras()
    args = views(hd, hc)
    vc = [v[1] for v in color.compare_views(V, F, C, hc, *args)]
    tx = texture.compare_textured(V, F, atlas, tex, hc, *args)
    ds = Dataset(data)
    cams = rf.read_cameras(run)
    imgs = [io.read_image(ds.image_path(c.id), (c.width, c.height)) for c in cams]
    masks = rf.read_masks(run, cams)
    texture.bake(V, F, atlas, cams[:1], imgs[:1], masks[:1], C)  # the GL context and programs, once
    wall, cpu = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        texture.bake(V, F, atlas, cams, imgs, masks, C, size=2048)
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return {
        "dataset": name,
        "views": f"{len(cams)} x {cams[0].width}x{cams[0].height}",
        "heldout_psnr_vertex_db": float(np.mean(vc)),
        "heldout_psnr_texture_db": float(np.mean([t[0] for t in tx])),
        "heldout_ssim_texture": float(np.mean([t[1] for t in tx])),
        "bake_wall_s": statistics.median(wall),
        "bake_cpu_s": statistics.median(cpu),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--work", default=None, help="folder for the datasets and runs (kept; default: a temporary one)")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--datasets", default="hires,wolf")
    a = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(a.work or tmp)
        work.mkdir(parents=True, exist_ok=True)
        print(
            "| dataset | views | held-out PSNR, vertex colours (dB) | held-out PSNR, texture (dB) | SSIM, texture "
            f"| bake 2048^2, median of {a.repeats} (wall s) | (CPU s) |"
        )
        print("|---|---|---|---|---|---|---|")
        for name in a.datasets.split(","):
            m = measure(name, work, a.repeats)
            print(
                f"| {m['dataset']} | {m['views']} | {m['heldout_psnr_vertex_db']:.2f} | {m['heldout_psnr_texture_db']:.2f} "
                f"| {m['heldout_ssim_texture']:.3f} | {m['bake_wall_s']:.2f} | {m['bake_cpu_s']:.2f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
