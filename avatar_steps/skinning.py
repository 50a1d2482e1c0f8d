"""The body model at a sample of its vertices, with the vertices' exact derivatives.

For the fit (:mod:`avatar_steps.fit`): the vertices of Anny (model frame, metres) at some of its
vertices, and their derivatives by the 6 phenotype values and the rotation vectors of chosen
bones, through the model's linear blend skinning and its shape blend (no finite differences of
the whole model).
"""

from __future__ import annotations

import numpy as np

from avatar_steps import body as body_mod
from avatar_steps.transforms import affine, right_jacobian, skew

FD_STEP = 1e-3  # finite-difference step (radians, phenotype units)


class SkinnedPoints:
    """The body model at a set of its vertices, with derivatives (model frame, metres).

    A vertex is ``v = sum_j w_j G_j x``, x its rest position (the template plus the blended
    shape targets), G_j the bones' skinning transforms. A turn of bone b by its rotation vector
    turns every bone below it about b's head p_b along the axes a_c = R_b J_r(theta_b) e_c (R_b its
    posed frame), so ``dv / dtheta_bc = a_c x (sum_{j below b} w_j G_j x - (sum_{j below b} w_j) p_b)``:
    exact, from one skinning. The shape moves the rest vertices through the blend's coefficients
    (linear in the targets, so exact given the coefficients' derivatives) and the rest skeleton;
    those two small functions of the 6 values (624 coefficients, 163 bones) are differenced.
    """

    def __init__(self, idx: np.ndarray, bones: list, rows: list):
        m = self.m = body_mod.model()
        key = tuple(np.asarray(idx).tolist())
        self.template = np.asarray(m._assets.template_vertices)[idx]
        self.targets = body_mod._targets(key)  # (S, 3n) float32
        # Each vertex's bones (its non-zero weights; the model keeps 9 slots, about 3 are used).
        cs = m._assets.compact_skinning
        ji, jw = np.asarray(cs.joint_indices)[idx], np.asarray(cs.joint_weights, np.float64)[idx]
        order = np.argsort(-jw, axis=1, kind="stable")
        ji, jw = np.take_along_axis(ji, order, 1), np.take_along_axis(jw, order, 1)
        k = max(int((jw > 0).sum(axis=1).max()), 1)
        self.ji, self.jw = np.where(jw[:, :k] > 0, ji[:, :k], 0), np.where(jw[:, :k] > 0, jw[:, :k], 0.0)
        parents = body_mod.rig().parents
        below = np.zeros((len(parents), len(bones)), bool)  # bone j at or below fitted bone b
        for j in range(len(parents)):  # parents first
            below[j] = below[parents[j]] if parents[j] >= 0 else False
            below[j] |= np.asarray(bones) == j
        self.w_below = self.jw[:, :, None] * below[self.ji]  # (n, k, nb)
        self.s_below = self.w_below.sum(axis=1)  # (n, nb)
        self.bones, self.rows = list(bones), list(rows)
        self.W = body_mod._weights(key, sparse=True)  # (n, J)

    def _blend(self, T: np.ndarray) -> np.ndarray:
        """The skinning transforms (B, J, 3, 4) blended at each vertex (B, n, 3, 4): the blends of
        all B skeletons as one product of the weights (n, J)."""
        B, nj = T.shape[:2]
        return (self.W @ T.transpose(1, 0, 2, 3).reshape(nj, B * 12)).reshape(-1, B, 3, 4).transpose(1, 0, 2, 3)

    def forward_many(self, shape: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """Vertices (B, n, 3) at one phenotype (6,) in each of ``poses`` (B, 64, 3): one skinning."""
        coeff, rest = body_mod.identity_state(np.asarray(shape, float).reshape(1, 6), weighted_only=True)
        B = len(poses)
        p = self.m.get_rest_pose(batch_dims=(B,))
        identity = {"rest_skeleton_transforms": np.repeat(rest, B, axis=0)}
        tf = self.m.prepare_pose(np.asarray(poses, float), p["head_pose"], p["hand_pose"], identity=identity)
        x = self.template + body_mod.blend_targets(coeff, self.targets).reshape(-1, 3)
        return affine(self._blend(np.asarray(tf["skinning_transforms"])[:, :, :3, :]), x.astype(np.float64)[None])

    def forward(self, shape: np.ndarray, pose: np.ndarray, derivatives: bool = False):
        """Vertices (n, 3); with ``derivatives`` also d v / d shape (n, 3, 6) and
        d v / d pose (n, 3, 3 nb) for the bones' rotation vectors (their rows of ``pose``)."""
        m = self.m
        shapes = np.repeat(np.asarray(shape, float).reshape(1, 6), 7 if derivatives else 1, axis=0)
        h = np.where(shape + FD_STEP <= 1.0, FD_STEP, -FD_STEP)  # stay in the phenotype's range
        if derivatives:
            shapes[1:] += np.diag(h)
        coeff, rest_skeleton = body_mod.identity_state(shapes, weighted_only=True)
        B = len(shapes)
        p = m.get_rest_pose(batch_dims=(B,))
        tf = m.prepare_pose(
            np.repeat(pose[None], B, axis=0),
            p["head_pose"],
            p["hand_pose"],
            identity={"rest_skeleton_transforms": rest_skeleton},
        )
        T = np.asarray(tf["skinning_transforms"])[:, :, :3, :]  # (B, J, 3, 4)
        blend = self._blend(T)
        n = len(self.ji)
        x = (self.template + body_mod.blend_targets(coeff[:1], self.targets).reshape(n, 3)).astype(np.float64)
        v = affine(blend[0], x)
        if not derivatives:
            return v
        dcoeff = (coeff[1:] - coeff[0]) / h[:, None]
        dx = body_mod.blend_targets(dcoeff, self.targets).reshape(6, n, 3).astype(np.float64)
        dblend = (blend[1:] - blend[:1]) / h[:, None, None, None]  # (6, n, 3, 4)
        dshape = affine(blend[0, None, :, :, :3], dx) + affine(dblend, x[None])  # (6, n, 3)
        dshape = dshape.transpose(1, 2, 0)
        # Pose: each vertex's point skinned by each of its bones, summed over those below b.
        G = T[0][self.ji]  # (n, k, 3, 4)
        gx = affine(G, x[:, None])  # (n, k, 3)
        below = self.w_below.transpose(0, 2, 1) @ gx  # (n, nb, 3)
        S = np.asarray(tf["skeleton_transforms"])[0]
        axes = S[self.bones, :3, :3] @ right_jacobian(pose[self.rows])
        u = below - self.s_below[:, :, None] * S[self.bones, :3, 3][None]  # (n, nb, 3)
        # d v / d theta_bc = a_c x u = [a_c]_x u: axes (nb, 3, 3), column c the axis a_c; the
        # nb (9, 3) matrices [a_c]_x stacked by (row i, axis c), one batched product.
        A = skew(axes.transpose(0, 2, 1)).transpose(0, 2, 1, 3).reshape(len(self.bones), 9, 3)  # (nb, i c, j)
        dpose = (A @ u.transpose(1, 2, 0)).reshape(len(self.bones), 3, 3, n)  # (nb, i, c, n)
        return v, dshape, dpose.transpose(3, 1, 0, 2).reshape(n, 3, -1)
