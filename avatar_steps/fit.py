"""Beyond the paper: the body model itself fitted to the silhouettes (``--method fit``).

The paper reshapes its reference by a 2D mapping per body part, which assumes a
vertex keeps its depth. Here the reference body is instead *fitted*: starting
from the paper's aligned reference (:func:`avatar_steps.reference.align`), its
phenotype (the 6 Anny shape values), the rotations of its limbs and a global
similarity are found by robust non-linear least squares (SciPy's
Levenberg-Marquardt on Huber-reweighted normal equations) so that the projected body and the
masks agree in both directions, in every view:

* **body outside the mask**: every model vertex must project inside every
  silhouette (that is the visual-hull constraint); residual = the mask's outside
  distance transform at the projected vertex (pixels, zero inside);
* **mask not covered by the body**: every outline pixel of a mask should have a
  projected vertex on it; residual = the signed distance, along the outline's
  normal, from the outline pixel to the nearest projected vertex (pixels);
* **priors**: phenotype and limb rotations near the start, and the scale near 1 (:data:`SCALE_PRIOR`).

Jacobians: the vertices' exact derivatives through the skinning and the shape blend
(:class:`avatar_steps.skinning.SkinnedPoints`), chained through the projection and the
distance transforms' gradients; the iterations stop when one gains less than 1 % of the cost.
Vertices inside every mask give no rows. A free-form layer then moves the outline onto the
silhouettes (:func:`avatar_steps.freeform.refine_surface`), smooth and inside the visual hull.

Frames: world metres, +Y up; pixels with (0, 0) the centre of the top-left pixel.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from avatar_steps import body as body_mod
from avatar_steps.cameras import Camera
from avatar_steps.freeform import refine_surface
from avatar_steps.lsq import huber_loss, levenberg_marquardt
from avatar_steps.mapping import outline_samples, sample_image, silhouette_fields
from avatar_steps.skinning import FD_STEP, SkinnedPoints
from avatar_steps.skirt import skirt_layer, with_layer
from avatar_steps.underbody import body_under_clothes

# Bones whose rotation the fit adjusts: the HAnim limbs of the reference (their heads are the
# skeleton's joints), and the lower spine, so that a leaning or turned torso can bend.
FIT_BONES = tuple(
    "spine02 spine03 neck01 neck02 upperleg01.L lowerleg01.L foot.L upperleg01.R"
    " lowerleg01.R foot.R upperarm01.L lowerarm01.L wrist.L upperarm01.R lowerarm01.R wrist.R".split()
)
SAMPLE_SPACING_M = 0.03  # one fitted vertex per 3 cm cell of the body: about 2000 points
OUTLINE_STRIDE = 2  # every second outline pixel of each mask
POSE_PRIOR = 4.0  # pixels of residual per radian of limb rotation away from the start
SHAPE_PRIOR = 2.0  # pixels per unit of phenotype away from the start
# Pixels per unit of log scale away from 1 at 8 views (x sqrt(views / 8)), not capped by the robust loss:
# the model is metric; a coat was a baby scaled 2.4 times without it. 100, 300, 1000 tried: 300.
SCALE_PRIOR = 300.0
# Coarse to fine: (vertex spacing m, outline stride px, relative gain that ends the level). One
# level: a coarse one first saved no time and moved wolf's MPJPE by 10 % (docs/performance.md);
# a gain of 1 % ends it (3 %: wolf's fit MPJPE 3.5 mm instead of 2.6 at 64^3, for 0.1 s less).
LEVELS = ((SAMPLE_SPACING_M, OUTLINE_STRIDE, 1e-2),)
# A small gain ends the fit where it is at least a quarter of the linear model's prediction (a trust
# region's usual bound): sit_on_air's fit once stopped at its first step, 3.1 px rms (0.35 px on).
MIN_GAIN_RATIO = 0.25


@dataclass
class FitResult:
    """The fitted body: full-mesh vertices (world), its parameters and how the fit went."""

    vertices: np.ndarray  # (N, 3) the full Anny mesh, world metres
    joints: dict  # HAnim joints of the fitted body, world metres
    shape: np.ndarray  # (6,) phenotype
    body_pose: np.ndarray  # (64, 3) the model's local rotation vectors
    similarity: dict  # scale, rotation (3, 3), translation (3,) of the placement
    cost: list = field(default_factory=list)  # [start, end] robust cost (pixels^2 / 2)
    evaluations: int = 0
    rms_px: float = 0.0  # rms of the data residuals at the end
    # The fitted body in the avatar's topology (the decimated reference's, or the full mesh)
    # before the free-form layer: set by :func:`fit_avatar`, None from :func:`fit_body` alone.
    body_vertices: np.ndarray | None = None
    body_faces: np.ndarray | None = None  # its faces (the avatar's may add a skirt layer)
    under_vertices: np.ndarray | None = None  # the body under clothes that show (avatar_steps.underbody), else None


@lru_cache(maxsize=4)
def _template_sample(spacing: float) -> np.ndarray:
    """:func:`sample_vertices` of the model's template mesh (the same whatever the start)."""
    idx = sample_vertices(np.asarray(body_mod.model()._assets.template_vertices), spacing)
    idx.setflags(write=False)
    return idx


def sample_vertices(vertices: np.ndarray, spacing: float = SAMPLE_SPACING_M) -> np.ndarray:
    """Indices of about one vertex per ``spacing`` cube of the surface (deterministic)."""
    cell = np.floor((vertices - vertices.min(0)) / spacing).astype(np.int64)
    _, first = np.unique(cell, axis=0, return_index=True)
    return np.sort(first)


def _rows(a: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Each row of a (N, A) times its matrix of M (N, A, B): (N, B)."""
    return (a[:, None, :] @ M)[:, 0]


def _projection_jacobian(cam: Camera, xc: np.ndarray) -> np.ndarray:
    """d uv / d X (N, 2, 3) of a pinhole camera at camera-frame points xc (N, 3) (distortion
    ignored in the derivative), as two rows of R scaled per point (no batched product)."""
    z = xc[:, 2]
    fx, fy = cam.K[0, 0], cam.K[1, 1]
    R = cam.R
    J = np.empty((len(xc), 2, 3))
    J[:, 0] = (fx / z)[:, None] * R[0] - (fx * xc[:, 0] / z**2)[:, None] * R[2]
    J[:, 1] = (fy / z)[:, None] * R[1] - (fy * xc[:, 1] / z**2)[:, None] * R[2]
    return J


def _skinned_points(idx: np.ndarray, bones: tuple, rows: tuple) -> SkinnedPoints:
    """The model at the sampled vertices (kept for the last few samples: the search fits many bodies)."""
    key = (idx.tobytes(), bones, rows)
    if key not in _POINTS:
        while len(_POINTS) >= 4:
            _POINTS.pop(next(iter(_POINTS)))
        _POINTS[key] = SkinnedPoints(idx, list(bones), list(rows))
    return _POINTS[key]


_POINTS: dict = {}
_TERMS: dict = {}  # id(fields) -> (fields, outside distances, outlines by stride): the last two sets of views


def _view_terms(fields):
    """Per view, the outside distance and its gradient, and a cache of outline samples by stride:
    made once for a set of views, which the pose search fits many times."""
    import cv2

    hit = _TERMS.get(id(fields))
    if hit is not None and hit[0] is fields:
        return hit[1], hit[2]
    d = []
    for fld in fields:
        d_out = np.maximum(fld[0], 0.0).astype(np.float32)
        gx = cv2.Sobel(d_out, cv2.CV_32F, 1, 0, ksize=1, scale=0.5)
        gy = cv2.Sobel(d_out, cv2.CV_32F, 0, 1, ksize=1, scale=0.5)
        d.append(np.ascontiguousarray(np.dstack([d_out, gx, gy])))  # one remap samples all three
    while len(_TERMS) >= 2:
        _TERMS.pop(next(iter(_TERMS)))
    _TERMS[id(fields)] = (fields, d, {})
    return d, _TERMS[id(fields)][2]


class _Problem:
    """Residuals and Jacobian of the silhouette fit for one set of views."""

    def __init__(self, cameras, masks, fields, shape0, body_pose0, scale0, rotation0, translation0, idx):
        self.m, self.scale_prior, self.log_scale0 = body_mod.model(), 0.0, float(np.log(scale0))
        names = list(self.m.joint_names)
        pose_joints = self.m.pose_joint_indices["body_pose"]
        rows = {j: r for r, j in enumerate(pose_joints)}
        self.pose_rows = [rows[names.index(b)] for b in FIT_BONES]
        self.cams = cameras
        self.shape0 = np.asarray(shape0, float).reshape(6)
        self.pose0 = np.asarray(body_pose0, float).reshape(-1, 3)
        self.A = scale0 * np.asarray(rotation0, float) @ body_mod.MODEL_TO_WORLD  # model -> world linear part
        self.t0 = np.asarray(translation0, float)
        self.d_out, self._outlines = _view_terms(fields)
        self.masks, self.fields_ = masks, fields
        self.n_pose = 3 * len(FIT_BONES)
        self.set_level(idx, OUTLINE_STRIDE)
        self.centre = self._world(self.x0()).mean(0)

    def set_level(self, idx: np.ndarray, stride: int) -> None:
        """Fit at these model vertices and every ``stride``-th outline pixel (coarse to fine)."""
        if getattr(self, "idx", None) is idx and stride in self._outlines:
            self.outlines = self._outlines[stride]
            return
        self.idx, self._last_world = idx, None
        self.body = _skinned_points(idx, tuple(self.pose_joint(r) for r in self.pose_rows), tuple(self.pose_rows))
        if stride not in self._outlines:
            self._outlines[stride] = [outline_samples(mk, f, stride) for mk, f in zip(self.masks, self.fields_)]
        self.outlines = self._outlines[stride]

    def pose_joint(self, row: int) -> int:
        return int(self.m.pose_joint_indices["body_pose"][row])

    def x0(self) -> np.ndarray:
        return np.concatenate([self.shape0, self.pose0[self.pose_rows].ravel(), np.zeros(7)])

    def _pose(self, x: np.ndarray) -> np.ndarray:
        pose = self.pose0.copy()
        pose[self.pose_rows] = x[6 : 6 + self.n_pose].reshape(-1, 3)
        return pose

    def _params(self, X: np.ndarray) -> dict:
        B = len(X)
        p = self.m.get_rest_pose(batch_dims=(B,))
        p["shape"] = X[:, :6]
        p["body_pose"] = np.stack([self._pose(x) for x in X])
        return p

    def _world(self, x: np.ndarray) -> np.ndarray:
        """World vertices (n, 3) before the global correction, read-only; the last x's kept."""
        key = x.tobytes()
        if self._last_world is None or self._last_world[0] != key:
            W = self.body.forward(np.clip(x[:6], 0.0, 1.0), self._pose(x)) @ self.A.T + self.t0
            W.setflags(write=False)
            self._last_world = (key, W)
        return self._last_world[1]

    def similarity(self, g: np.ndarray):
        """(scale, rotation, translation) of the global correction g = (rotvec 3, shift 3, log scale)."""
        from scipy.spatial.transform import Rotation

        return float(np.exp(g[6])), Rotation.from_rotvec(g[:3]).as_matrix(), g[3:6]

    def place(self, W: np.ndarray, g: np.ndarray) -> np.ndarray:
        s, R, tau = self.similarity(g)
        return s * (W - self.centre) @ R.T + self.centre + tau

    def vertices(self, x: np.ndarray) -> np.ndarray:
        return self.place(self._world(x), x[-7:])

    def vertex_jacobian(self, x: np.ndarray):
        """V (N, 3) and dV/dx (N, 3, P): the body model's analytic derivatives (:class:`avatar_steps.skinning.SkinnedPoints`)."""
        P = len(x)
        k = 6 + self.n_pose
        v, dshape, dpose = self.body.forward(x[:6], self._pose(x), derivatives=True)
        W0 = v @ self.A.T + self.t0
        V = self.place(W0, x[-7:])
        s, R, _ = self.similarity(x[-7:])
        J = np.zeros((len(V), 3, P))
        J[:, :, :k] = (s * R @ self.A) @ np.concatenate([dshape, dpose], axis=2)
        # The global correction, by finite differences of the cheap placement.
        for c in range(7):
            g = x[-7:].copy()
            g[c] += FD_STEP
            J[:, :, k + c] = (self.place(W0, g) - V) / FD_STEP
        return V, J

    def sample(self, V: np.ndarray, every: bool = False) -> list:
        """Per view: the projections, the outside distance and its gradient there, the rows kept
        and each outline pixel's nearest projected vertex. Vertices inside a mask, where the
        outside distance and its gradient are both zero, give no row unless ``every``: they
        change neither the cost nor the normal equations, and they are most of them."""
        from scipy.spatial import cKDTree

        out = []
        for cam, terms, (q, _) in zip(self.cams, self.d_out, self.outlines):
            xc = cam.to_camera(V)
            uv, _ = cam.project(V)
            dg = sample_image(terms, uv)  # (n, 3): the outside distance and its gradient
            d, gvec = dg[:, 0], dg[:, 1:]
            keep = (d > 0) | (gvec != 0).any(axis=1) | every
            # An unbalanced tree builds faster and finds the same nearest vertices.
            near = cKDTree(uv, balanced_tree=False, compact_nodes=False).query(q)[1] if len(q) else None
            out.append((uv, xc, d, gvec, keep, near))
        return out

    def residuals(self, V: np.ndarray, J: np.ndarray | None = None, samples=None, every: bool = False):
        """Data residuals (pixels) and, given dV/dx J, their Jacobian; ``samples``: :meth:`sample`'s
        at these vertices when the caller has them."""
        res, jac = [], []
        samples = self.sample(V, every) if samples is None else samples
        for cam, (q, n), (uv, xc, d, gvec, keep, j) in zip(self.cams, self.outlines, samples):
            # Body outside the mask: the outside distance at every projected vertex.
            res.append(d[keep])
            if J is not None:
                jac.append(_rows(_rows(gvec[keep], _projection_jacobian(cam, xc[keep])), J[keep]))
            # Mask not covered: each outline pixel to its nearest projected vertex, along the normal.
            if j is not None:
                res.append(((uv[j] - q) * n).sum(axis=1))
                if J is not None:
                    jac.append(_rows(_rows(n, _projection_jacobian(cam, xc[j])), J[j]))
        r = np.concatenate(res)
        return (r, np.concatenate(jac)) if J is not None else r

    def prior(self, x: np.ndarray):
        k = 6 + self.n_pose
        scale = self.scale_prior * (self.log_scale0 + x[-1])  # the last row: the log of the whole scale
        r = np.concatenate([SHAPE_PRIOR * (x[:6] - self.shape0), POSE_PRIOR * (x[6:k] - self.x0()[6:k]), [scale]])
        Jr = np.zeros((k + 1, len(x)))
        Jr[:6, :6] = SHAPE_PRIOR * np.eye(6)
        Jr[6:k, 6:k] = POSE_PRIOR * np.eye(k - 6)
        Jr[k, -1] = self.scale_prior
        return r, Jr


def fit_body(
    cameras,
    masks,
    shape0,
    body_pose0,
    scale0,
    rotation0,
    translation0,
    max_iterations: int = 12,
    fields=None,
    tol=None,
    min_ratio: float = MIN_GAIN_RATIO,
    scale_prior: float | None = None,
) -> FitResult:
    """Fit the Anny body (phenotype, limb rotations, similarity) to silhouettes.

    Level by level (:data:`LEVELS`), each stopping when a step gains less than its tolerance.

    Parameters
    ----------
    cameras, masks : the views; masks (H, W) bool.
    shape0, body_pose0, scale0, rotation0, translation0 : the start, as the aligned reference's
        ``aligned.json`` gives it (phenotype (6,), body pose (64, 3) local rotation vectors, and the
        placement ``world = scale * rotation @ model_to_world(model) + translation``).
    max_iterations : Levenberg-Marquardt iterations (each one Jacobian) of the finest level;
        the coarser levels take at most as many.
    fields : the masks' :func:`avatar_steps.mapping.silhouette_fields`, when the caller has them.
    tol : the relative gain that ends every level, instead of :data:`LEVELS`' own.
    min_ratio : a gain under the tolerance ends a level only where it is at least this share of
        the one the linear model predicted (:func:`avatar_steps.lsq.levenberg_marquardt`).
    scale_prior : pixels per unit of the placement's log scale away from 1 at 8 views (None: :data:`SCALE_PRIOR`).
    """
    fields = silhouette_fields(masks) if fields is None else fields
    # Sampled on the template mesh: the same vertices whatever the start.
    levels = [(_template_sample(sp), stride, t if tol is None else tol) for sp, stride, t in LEVELS]
    prob = _Problem(cameras, masks, fields, shape0, body_pose0, scale0, rotation0, translation0, levels[-1][0])
    prob.scale_prior = (SCALE_PRIOR if scale_prior is None else scale_prior) * np.sqrt(len(cameras) / 8.0)

    last = {}  # the samples of the last residuals: a Jacobian at an accepted step reuses them

    def evaluate(x, want_jac):
        key = (x.tobytes(), id(prob.body))
        if want_jac:
            V, J = prob.vertex_jacobian(x)
            r, Jd = prob.residuals(V, J, last.get(key))
        else:
            V = prob.vertices(x)
            last.clear()
            last[key] = prob.sample(V)
            r, Jd = prob.residuals(V, None, last[key]), None
        rp, Jp = prob.prior(x)
        return np.concatenate([r, rp]), None if Jd is None else np.vstack([Jd, Jp])

    x = prob.x0()
    x[:6] = np.clip(x[:6], 0.0, 1.0)
    lo, hi = _bounds(len(x))
    evaluations, costs = 0, []
    for idx, stride, gain in levels:
        prob.set_level(idx, stride)
        x, e, c = levenberg_marquardt(
            evaluate, x, lower=lo, upper=hi, max_iterations=max_iterations, tol=gain, min_ratio=min_ratio, plain=1
        )
        evaluations += e
        costs = costs or c[:1]
        costs = [costs[0], c[-1]]
    # The rms over every vertex and outline pixel: the rows a residual leaves out are zeros, so
    # the samples of the accepted step's residuals at x serve where it was the last evaluated.
    samples = last.get((x.tobytes(), id(prob.body))) or prob.sample(prob.vertices(x))
    r = prob.residuals(None, None, samples)
    n_data = sum(len(uv) + (0 if near is None else len(near)) for uv, *_, near in samples)
    # The fitted full mesh and its joints, placed as the sampled vertices were.
    pp = prob._params(x[None])
    g = x[-7:]
    verts = prob.place(body_mod.forward(pp, fast=True)[0] @ prob.A.T + prob.t0, g)
    T = body_mod.forward(pp, skeleton=True, fast=True)[0]
    heads = prob.place(T[:, :3, 3] @ prob.A.T + prob.t0, g)
    Tw = np.tile(np.eye(4), (len(T), 1, 1))
    Tw[:, :3, 3] = heads
    joints = body_mod.hanim_joints(Tw, verts)
    s, R, tau = prob.similarity(g)
    sim = {
        "scale": float(s * scale0),
        "rotation": R @ np.asarray(rotation0, float),
        "translation": s * (np.asarray(translation0, float) - prob.centre) @ R.T + prob.centre + tau,
    }
    return FitResult(
        verts,
        joints,
        x[:6].copy(),
        pp["body_pose"][0].copy(),
        sim,
        costs,
        evaluations,
        float(np.sqrt(np.sum(r**2) / max(n_data, 1))),
    )


def robust_costs(cameras, masks, fields, start: dict, body_poses) -> np.ndarray:
    """The robust data cost (pixels^2 / 2, no prior) of the body at ``start`` (``aligned.json``'s
    fields) with each of ``body_poses`` ((B, 64, 3)) in place of its own: no fitting. The same
    residuals as the fit's (:meth:`_Problem.residuals`), the B bodies (at least one) skinned at once."""
    keys = ("shape", "body_pose", "scale", "rotation", "translation")
    prob = _Problem(cameras, masks, fields, *(start[k] for k in keys), _template_sample(SAMPLE_SPACING_M))
    W = prob.body.forward_many(np.clip(prob.shape0, 0.0, 1.0), body_poses) @ prob.A.T + prob.t0  # (B, n, 3)
    return np.array([0.5 * float(np.sum(huber_loss(prob.residuals(V)))) for V in W])


def _bounds(n: int):
    lo, hi = np.full(n, -np.inf), np.full(n, np.inf)
    lo[:6], hi[:6] = 0.0, 1.0  # the phenotype's range
    return lo, hi


def fit_avatar(cameras, masks, start: dict, hull=None, reference=None, iterations: int = 12, freeform: int = 3):
    """The fit method end to end: the body fitted to the silhouettes, then its free-form refinement.

    Parameters
    ----------
    cameras, masks : the views.
    start : the aligned reference's state (``aligned.json``): shape, body_pose, scale, rotation,
        translation.
    hull : (occupancy, origin, voxel_size) the visual hull the refinement keeps to, or None.
    reference : a decimated :class:`avatar_steps.reference.Reference` whose topology the avatar
        keeps, or None for the full body mesh.
    iterations, freeform : Levenberg-Marquardt iterations; free-form refinement iterations (0: none).

    Returns
    -------
    (FitResult, vertices (N, 3), faces (F, 3), timings_s dict): the body after the free-form
    layer, then a skirt layer's vertices where the silhouettes bridge the legs (appended, the
    body's faces inside it left out); ``FitResult.body_vertices``/``body_faces`` the body model
    at the fitted parameters, ``under_vertices`` the body under the clothes, in that topology.
    """
    from threadpoolctl import threadpool_limits

    # One BLAS thread: the fit's products are small (61 parameters, a few thousand rows), and
    # BLAS's threads cost more than they give on a shared machine (3 times on 2 busy cores).
    with threadpool_limits(1, user_api="blas"):
        return _fit_avatar(cameras, masks, start, hull, reference, iterations, freeform)


def _fit_avatar(cameras, masks, start, hull, reference, iterations, freeform):
    t = time.perf_counter()
    fields = silhouette_fields(masks)  # one distance transform per mask, for the fit and the refinement
    keys = ("shape", "body_pose", "scale", "rotation", "translation")
    res = fit_body(cameras, masks, *(start[k] for k in keys), max_iterations=iterations, fields=fields)
    t_fit = time.perf_counter() - t
    topology = reference is not None and reference.map_faces is not None
    follow = reference.follow if topology else np.asarray
    F, parts = (reference.faces, reference.parts) if topology else (body_mod.rig().faces, body_mod.rig().parts)
    V = follow(res.vertices)
    res.body_vertices, res.body_faces = V, F  # refine_surface works on a copy
    under = body_under_clothes(res)
    res.under_vertices = None if under is None else follow(under)
    times = {"fit_body": t_fit, "fit_freeform": 0.0, "fit_skirt": 0.0}
    if freeform > 0:
        t = time.perf_counter()
        V = refine_surface(V, F, cameras, masks, hull, freeform, fields=fields)
        times["fit_freeform"] = time.perf_counter() - t
        t = time.perf_counter()
        V, F = with_layer(V, F, skirt_layer(V, res.body_vertices, res.joints, cameras, masks, parts))
        times["fit_skirt"] = time.perf_counter() - t
    return res, V, F, times
