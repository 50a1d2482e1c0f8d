"""The README's picture: one view of a run as subject, visual hull, skeleton and coloured avatar.

    python workflow/scripts/overview_figure.py DATASET RUN OUT.png [--view K]

e.g. ``python workflow/scripts/overview_figure.py results/datasets/wolf results/wolf/v8_r64 docs/overview.png``
after ``make reproduce``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from avatar_steps import io  # noqa: E402
from avatar_steps import runfolder as rf  # noqa: E402
from avatar_steps.dataset import Dataset  # noqa: E402
from avatar_steps.render import MeshRenderer  # noqa: E402
from avatar_steps.skeleton import LIMBS  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("run")
    ap.add_argument("out")
    ap.add_argument("--view", type=int, default=0, help="which of the run's cameras")
    args = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run, ds = Path(args.run), Dataset(args.dataset)
    cam = rf.read_cameras(run)[args.view]
    image = io.read_image(ds.image_path(cam.id), (cam.width, cam.height))
    hv, hf, _, _ = io.read_mesh(run / rf.HULL_MESH)
    hull = MeshRenderer(hv, hf, np.full((len(hv), 3), 0.75))
    hull_img = hull.render(cam).rgb
    hull.release()
    V, F, C, _ = io.read_mesh(run / rf.AVATAR)
    avatar = MeshRenderer(V, F, C)
    avatar_img = avatar.render(cam, shade=False).rgb
    avatar.release()
    joints = io.read_json(run / rf.SKELETON)["joints"]
    uv = {k: cam.project(np.asarray([v], float))[0][0] for k, v in joints.items()}
    fig, axes = plt.subplots(1, 4, figsize=(8, 4.2))
    panels = (("subject", image), ("visual hull", hull_img), ("skeleton", hull_img), ("avatar", avatar_img))
    for ax, (name, img) in zip(axes, panels):
        ax.imshow(img)
        ax.set_title(name, fontsize=10)
        ax.set_axis_off()
    for a, b in LIMBS:
        if a in uv and b in uv:
            axes[2].plot([uv[a][0], uv[b][0]], [uv[a][1], uv[b][1]], "r-", lw=1.5)
    axes[2].plot([p[0] for p in uv.values()], [p[1] for p in uv.values()], "r.", ms=4)
    fig.tight_layout()
    with io.atomic_path(args.out) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
    print(f"wrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
