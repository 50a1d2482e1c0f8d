"""Shared fixtures: the real wolf spec rendered once per test session."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
WOLF_SPEC = REPO / "datasets_synthetic" / "wolf.yaml"


@pytest.fixture(scope="session")
def wolf_spec_dict():
    return yaml.safe_load(WOLF_SPEC.read_text())


@pytest.fixture(scope="session")
def wolf(tmp_path_factory, wolf_spec_dict):
    """The wolf dataset folder, rendered by the real renderer."""
    from avatar_steps import synthetic

    spec = synthetic.parse_spec(wolf_spec_dict, WOLF_SPEC)
    ds = synthetic.render_spec(spec)
    out = tmp_path_factory.mktemp("data") / "wolf"
    synthetic.write_dataset(ds, spec, out, WOLF_SPEC)
    return out


@pytest.fixture(scope="session")
def wolf_views(wolf):
    """(cameras, segmented masks, true masks) of all wolf views."""
    from avatar_steps import io
    from avatar_steps.dataset import Dataset, segment_views
    from avatar_steps.silhouette import SegmentParams

    ds = Dataset(wolf)
    cams = ds.cameras()
    masks = segment_views(ds, cams, SegmentParams())
    truth = [io.read_mask(wolf / "gt" / "masks" / f"{c.id}.png") for c in cams]
    return cams, masks, truth


@pytest.fixture(scope="session")
def wolf_mesh(wolf):
    import trimesh

    m = trimesh.load(wolf / "gt" / "mesh.ply", process=False)
    return np.asarray(m.vertices), np.asarray(m.faces)


def run_cli(*args, cwd=None):
    """Run ``python -m avatar_steps ARGS``; return (returncode, stdout, stderr)."""
    p = subprocess.run(
        [sys.executable, "-m", "avatar_steps", *map(str, args)], capture_output=True, text=True, cwd=cwd or REPO
    )
    return p.returncode, p.stdout, p.stderr


POSES = ["arms_raised", "arms_forward", "legs_apart", "step", "turned_torso", "turned_away"]


@pytest.fixture(scope="session")
def pose_fits():
    """Each pose spec rendered, carved at 128^3 from its 8 views and fitted: name -> (render, hull, skeleton)."""
    from avatar_steps import hull, skeleton, slicing, synthetic

    out = {}
    for name in POSES:
        p = REPO / "datasets_synthetic" / f"{name}.yaml"
        ds = synthetic.render_spec(synthetic.parse_spec(yaml.safe_load(p.read_text()), p))
        h = hull.visual_hull(ds.cameras, ds.masks, 128)
        sl = slicing.track_blobs(slicing.slice_volume(h.occupancy, h.grid), h.grid.voxel_size)
        out[name] = (ds, h, skeleton.fit_skeleton(h.occupancy, h.grid, sl))
    return out
