"""Calibrate the reference skeleton's offsets on the reference body's own hull.

Renders the neutral Anny body (shape 0.5, rest A-pose) from the wolf rig (8 views,
its true silhouettes), carves its hull at 128^3, fits the skeleton with zero
offsets, and prints the offsets (body frame, fractions of the height, or of the
chest's semi-axis for the shoulders) that move the fitted joints onto the body's
own joints. The printed values are pasted into ``REFERENCE`` in
avatar_steps/skeleton.py; no test subject is used.

    .venv/bin/python workflow/scripts/calibrate_skeleton.py
"""

import numpy as np
import yaml

from avatar_steps import hull, skeleton, slicing, synthetic
from avatar_steps.io import REPO_ROOT

spec_d = yaml.safe_load((REPO_ROOT / "datasets_synthetic" / "wolf.yaml").read_text())
spec_d["subject"] = {"texture": 0.0}
spec = synthetic.parse_spec(spec_d, "reference")
ds = synthetic.render_spec(spec)
h = hull.visual_hull(ds.cameras, ds.masks, 128)
sl = slicing.track_blobs(slicing.slice_volume(h.occupancy, h.grid), h.grid.voxel_size)
ref = dict(skeleton.REFERENCE)
for k in ("sacroiliac_forward", "vl1_forward", "vc7_forward", "skullbase_forward", "shoulder_forward"):
    ref[k] = 0.0
ref["hip_offset"] = (0.0, 0.0)
ref["shoulder_width"] = 1.0
sk = skeleton.fit_skeleton(h.occupancy, h.grid, sl, reference=ref)
J, G, H, F = sk.joints, ds.body.joints, sk.height, sk.forward
L = np.cross(skeleton.UP, F)
out = {}
for name, key in (
    ("sacroiliac", "sacroiliac_forward"),
    ("vl1", "vl1_forward"),
    ("vc7", "vc7_forward"),
    ("skullbase", "skullbase_forward"),
):
    out[key] = float(np.dot(G[name] - J[name], F) / H)
out["hip_offset"] = (
    float(np.mean([np.dot(G[s + "_hip"] - J[s + "_hip"], F) for s in "lr"]) / H),
    float(np.mean([sg * np.dot(G[s + "_hip"] - J[s + "_hip"], L) for s, sg in (("l", 1), ("r", -1))]) / H),
)
out["shoulder_forward"] = float(np.mean([np.dot(G[s + "_shoulder"] - J[s + "_shoulder"], F) for s in "lr"]) / H)
# Shoulder width: the true outward distance over the chest's semi-axis the fit used (width 1).
centre_dist = [abs(np.dot(J[s + "_shoulder"] - 0.5 * (J["l_shoulder"] + J["r_shoulder"]), L)) for s in "lr"]
true_dist = [abs(np.dot(G[s + "_shoulder"] - 0.5 * (J["l_shoulder"] + J["r_shoulder"]), L)) for s in "lr"]
out["shoulder_width"] = float(np.mean(true_dist) / np.mean(centre_dist))
for k, v in out.items():
    print(f"    {k!r}: {tuple(round(x, 4) for x in v) if isinstance(v, tuple) else round(v, 4)},")
errs = skeleton.joint_errors(J, G)
print(f"# uncalibrated MPJPE on the reference: {np.mean(list(errs.values())):.4f} m")
