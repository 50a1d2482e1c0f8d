"""The body under the clothes (avatar_steps.underbody): the fitted body where no clothes show,
halfway to the neutral body of its height where the fit's scale says clothes inflate it."""

from types import SimpleNamespace

import numpy as np

from avatar_steps import body as body_mod
from avatar_steps import underbody


def _fit(scale: float, weight: float = 0.5, height: float = 0.5):
    """A fit of the body of that ``weight`` and ``height`` phenotype (else neutral) in its rest
    pose, placed at ``scale``. A clothed fit comes out heavy and scaled up: the jacket's at
    weight 1.0, height 0.47, scale 1.06 (docs/method.md)."""
    p = body_mod.model().get_rest_pose(batch_dims=(1,))
    p["shape"] = np.full((1, 6), 0.5)
    p["shape"][0, 3:5] = weight, height
    V = scale * body_mod.forward(p)[0] @ body_mod.MODEL_TO_WORLD.T + np.array([0.2, 0.0, -0.1])
    V[:, 1] -= V[:, 1].min()
    sim = {"scale": scale, "rotation": np.eye(3), "translation": np.zeros(3)}
    return SimpleNamespace(vertices=V, body_pose=p["body_pose"][0], similarity=sim)


def test_no_clothes_shown_leaves_the_fitted_body():
    assert underbody.body_under_clothes(_fit(1.0)) is None
    assert underbody.body_under_clothes(_fit(underbody.SCALE_GATE)) is None


def test_an_inflated_fit_gets_halfway_to_the_neutral_body_of_its_height():
    fit = _fit(1.06, weight=1.0, height=0.47)
    W = fit.vertices
    U = underbody.body_under_clothes(fit)
    assert U.shape == W.shape and np.all(np.isfinite(U))
    N = 2.0 * U - W  # the neutral body it went halfway to
    # 3 cm shorter than the fit, within the height grid's step (a 40th of the phenotype's range).
    assert abs(np.ptp(N[:, 1]) - (np.ptp(W[:, 1]) - underbody.HAIR_AND_SOLES_M)) < 0.03
    assert abs(N[:, 1].min() - W[:, 1].min()) < 1e-9  # on the fit's floor
    assert np.allclose(N.mean(axis=0)[[0, 2]], W.mean(axis=0)[[0, 2]], atol=1e-9)  # at its place
    # The model's neutral body at scale 1, shifted: every phenotype value 0.5 but the height.
    p = body_mod.model().get_rest_pose(batch_dims=(len(underbody.HEIGHTS),))
    p["shape"] = np.full((len(underbody.HEIGHTS), 6), 0.5)
    p["shape"][:, 4] = underbody.HEIGHTS
    bodies = body_mod.forward(p) @ body_mod.MODEL_TO_WORLD.T
    spread = [float(np.abs((N - B) - (N - B).mean(axis=0)).max()) for B in bodies]
    assert min(spread) < 1e-6 and underbody.HEIGHTS[int(np.argmin(spread))] > 0.4, min(spread)
