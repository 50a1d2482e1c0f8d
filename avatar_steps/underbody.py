"""Beyond the paper: the body under the clothes, where the silhouettes show that clothes are worn.

The fit (:mod:`avatar_steps.fit`) explains the clothed silhouettes, so under loose clothes its
body comes out as thick as the clothes: as heavy as the model can be, then scaled up. The body
model is metric and every person it can be is at scale 1 (the fit's :data:`avatar_steps.fit.SCALE_PRIOR`
keeps it near there), so a fitted scale over :data:`SCALE_GATE` says the silhouettes show clothes;
the body under them is then taken halfway between the fitted body and the model's neutral body
(every phenotype value 0.5, scale 1) in the same pose, its height that of the fitted body less
:data:`HAIR_AND_SOLES_M`, standing on the fitted body's floor at its centre.

The constants were set on the population's calibration half at 8 views, 128^3 (its 26 clothed
members against their ``gt/body.ply``; the unclothed 24 fit at scales 0.993 to 1.011, the
clothed at 1.018 to 1.103 but one, a coat at 0.985). Frames: world metres, +Y up.
"""

from __future__ import annotations

import numpy as np

from avatar_steps import body as body_mod

SCALE_GATE = 1.015  # a fitted scale over this says the silhouettes show clothes
HAIR_AND_SOLES_M = 0.03  # what hair and shoes add to a clothed person's height
PRIOR_WEIGHT = 0.5  # the neutral body's share of the body under the clothes
HEIGHTS = np.linspace(0.0, 1.0, 41)  # the height phenotype values tried


def body_under_clothes(fit) -> np.ndarray | None:
    """(N, 3) full-mesh vertices (world metres) of the body under the clothes of a
    :class:`avatar_steps.fit.FitResult`, or None where its scale says no loose clothes are worn
    (the fitted body is then the body)."""
    sim = fit.similarity
    scale = float(sim["scale"])
    if not scale > SCALE_GATE:
        return None
    A = np.asarray(sim["rotation"], float) @ body_mod.MODEL_TO_WORLD
    p = body_mod.model().get_rest_pose(batch_dims=(len(HEIGHTS),))
    p["shape"] = np.full((len(HEIGHTS), 6), 0.5)
    p["shape"][:, 4] = HEIGHTS
    p["body_pose"] = np.repeat(np.asarray(fit.body_pose, float)[None], len(HEIGHTS), axis=0)
    neutral = body_mod.forward(p) @ A.T  # (H, N, 3), at scale 1, up to a shift
    W = np.asarray(fit.vertices, float)
    want = float(np.ptp(W[:, 1])) - HAIR_AND_SOLES_M
    N = neutral[int(np.argmin(np.abs(np.ptp(neutral[..., 1], axis=1) - want)))]
    N = N - N.mean(axis=0) + W.mean(axis=0)
    N[:, 1] += W[:, 1].min() - N[:, 1].min()
    return (1.0 - PRIOR_WEIGHT) * W + PRIOR_WEIGHT * N
