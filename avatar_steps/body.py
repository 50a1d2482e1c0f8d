"""The reference and synthetic body: Anny (MakeHuman) through body-models' NumPy API.

The model's own frame is Z up, -Y forward, +X the subject's left, root at the
pelvis. The project's world is Y up with the subject facing +Z, so a model
point ``(x, y, z)`` is the world point ``(x, z, -y)`` (:data:`MODEL_TO_WORLD`).
The model is loaded once per process, memory-mapped from the on-disk cache
(:mod:`avatar_steps.cache`; the first process on a machine builds it).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from avatar_steps import cache
from avatar_steps.io import REPO_ROOT
from avatar_steps.transforms import affine, minimal_rotation, twist_to

MODEL_TO_WORLD = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])

# HAnim joint -> MakeHuman bone whose head is that joint (docs/conventions.md).
HANIM_TO_BONE = {
    "sacroiliac": "root",
    "l_hip": "upperleg01.L",
    "l_knee": "lowerleg01.L",
    "l_ankle": "foot.L",
    "r_hip": "upperleg01.R",
    "r_knee": "lowerleg01.R",
    "r_ankle": "foot.R",
    "vl1": "spine03",
    "vc7": "neck01",
    "skullbase": "head",
    "l_shoulder": "upperarm01.L",
    "l_elbow": "lowerarm01.L",
    "l_wrist": "wrist.L",
    "r_shoulder": "upperarm01.R",
    "r_elbow": "lowerarm01.R",
    "r_wrist": "wrist.R",
}

# Body parts the paper divides; a vertex takes the part of its strongest bone.
PARTS = ("head", "neck", "torso") + tuple(
    f"{side}_{p}" for p in ("upperarm", "forearm", "hand", "thigh", "shin", "foot") for side in "lr"
)  # l_upperarm, r_upperarm, l_forearm, ..., r_foot

# Parts whose detail (fingers, toes) silhouettes cannot resolve: reshaped as a whole.
RIGID_PARTS = ("l_hand", "r_hand", "l_foot", "r_foot")


def bone_part(bone: str) -> str:
    """The body part (:data:`PARTS`) a MakeHuman bone belongs to."""
    side = "l_" if bone.endswith(".L") else "r_" if bone.endswith(".R") else ""
    b = bone.split(".")[0]
    if b.startswith(("upperarm",)):
        return side + "upperarm"
    if b.startswith(("lowerarm",)):
        return side + "forearm"
    if b.startswith(("wrist", "finger", "metacarpal")):
        return side + "hand"
    if b.startswith("upperleg"):
        return side + "thigh"
    if b.startswith("lowerleg"):
        return side + "shin"
    if b.startswith(("foot", "toe")):
        return side + "foot"
    if b.startswith("neck"):
        return "neck"
    if b.startswith(("root", "pelvis", "spine", "breast", "clavicle", "shoulder")):
        return "torso"
    return "head"  # jaw, eyes, tongue, face muscles...


def anny_model_path() -> Path:
    """Folder holding ``data/mpfb2``: ``$AVATAR_ANNY_DATA`` or the setup's ``.venv/share/anny``."""
    env = os.environ.get("AVATAR_ANNY_DATA")
    p = Path(env) if env else REPO_ROOT / ".venv" / "share" / "anny"
    if not (p / "data" / "mpfb2").is_dir():
        raise RuntimeError(
            f"{p}: data/mpfb2: the Anny body data (run `make setup`, which extracts it from the anny wheel)"
        )
    return p


@lru_cache(maxsize=1)
def model():
    """The Anny model, loaded once per process: its arrays from this package's on-disk cache
    (:mod:`avatar_steps.cache`, memory-mapped; made from body-models' own loader the first time
    on a machine), the shape targets (100 MB) left mapped rather than copied."""
    import dataclasses

    cache.anny_io()  # body-models imported without its download stack
    from body_models.anny import _model as anny_model
    from body_models.anny.numpy import ANNY

    path = anny_model_path()

    assets = cache.anny_assets(path)
    blendshapes = assets.blendshapes
    # The model copies every array it is given; give it a stand-in for the targets.
    stub = dataclasses.replace(assets, blendshapes=np.zeros((len(blendshapes), 0, 3), blendshapes.dtype))
    loader = anny_model.load_model_data_numpy
    anny_model.load_model_data_numpy = lambda *a, **k: stub
    try:
        m = ANNY(model_path=str(path))
    finally:
        anny_model.load_model_data_numpy = loader
    m._assets = dataclasses.replace(m._assets, blendshapes=blendshapes)
    return m


def identity_state(shapes, weighted_only: bool = False):
    """Blend coefficients (B, 624) and rest bone transforms (B, J, 4, 4), model frame, for shapes (B, 6).

    The library's ``_prepare_identity_state`` with its bone heads' and tails' blends as matrix
    products (its einsum took half the time); ``weighted_only`` (the fit's): over the targets a
    shape weights, as :func:`blend_targets` (8 times faster; the ground truth keeps all)."""
    from body_models.anny import _core as core  # pinned body-models==0.26.2

    m = model()
    a = m._assets
    shapes = np.asarray(shapes, np.float64).reshape(-1, 6)
    coeff = np.asarray(
        core._phenotype_to_coeffs(
            xp=m._runtime.xp,
            phenotype_mask=a.phenotype_mask,
            anchors=a.anchors,
            extrapolate_phenotypes=m.extrapolate_phenotypes,
            gender=shapes[:, 0],
            age=shapes[:, 1],
            muscle=shapes[:, 2],
            weight=shapes[:, 3],
            height=shapes[:, 4],
            proportions=shapes[:, 5],
        )
    )
    dh, dt = _bone_blendshapes()
    J = dh.shape[1] // 3
    nz = np.flatnonzero(np.any(coeff != 0, axis=0)) if weighted_only else slice(None)
    heads = np.asarray(a.template_bone_heads) + (coeff[:, nz] @ dh[nz]).reshape(-1, J, 3)
    tails = np.asarray(a.template_bone_tails) + (coeff[:, nz] @ dt[nz]).reshape(-1, J, 3)
    rest = core._skeleton_transforms_from_heads_tails(
        m._runtime.xp, heads, tails, a.bone_rolls_rotmat, a.y_axis, a.degenerate_rotation
    )
    return coeff, np.asarray(rest)


@lru_cache(maxsize=1)
def _bone_blendshapes():
    """The bone heads' and tails' shape targets, (S, 3J) each."""
    a = model()._assets
    pairs = (a.bone_heads_blendshapes, a.bone_tails_blendshapes)
    return tuple(np.ascontiguousarray(np.asarray(x).reshape(len(np.asarray(x)), -1)) for x in pairs)


def identity(shapes, vertex_indices=None, fast: bool = False) -> dict:
    """The model's phenotype-dependent state (rest skeleton, rest vertices) for shapes (B, 6).

    body-models blends its 624 shape targets through a copy of the whole target array on every
    forward call (~0.3 s); here they are blended from the stored (contiguous) array, only at
    ``vertex_indices`` when given (the other rest vertices are then the template's and must not
    be skinned). Same numbers as the library's ``prepare_identity`` (tests/test_fit.py); ``fast``
    blends the whole mesh over the targets a shape weights (:func:`blend_targets`), as a sample.
    """
    shapes = np.asarray(shapes, np.float64).reshape(-1, 6)
    key = (shapes.tobytes(), fast) if vertex_indices is None else None
    if key in _IDENTITY:  # posing one phenotype three times (its skeleton, vertices, transforms)
        return _IDENTITY[key]
    coeff, rest_skeleton = identity_state(shapes, weighted_only=fast)
    template = np.asarray(model()._assets.template_vertices)
    rest = np.repeat(template[None], len(shapes), axis=0)
    targets = _targets(None if vertex_indices is None else tuple(np.asarray(vertex_indices).tolist()))
    sel = slice(None) if vertex_indices is None else np.asarray(vertex_indices)
    # The whole mesh (the synthetic ground truth, its digest pinned) by the whole product; a
    # sample as the fit's skinned sample blends it, to the last bit.
    whole = vertex_indices is None and not fast
    blended = coeff.astype(np.float32) @ targets if whole else blend_targets(coeff, targets)
    rest[:, sel] += blended.reshape(len(shapes), -1, 3)
    out = {"rest_skeleton_transforms": rest_skeleton, "rest_vertices": rest}
    if key is not None:
        for v in out.values():
            v.setflags(write=False)
        if len(_IDENTITY) >= 8:
            _IDENTITY.pop(next(iter(_IDENTITY)))
        _IDENTITY[key] = out
    return out


_IDENTITY: dict = {}  # the whole mesh's identity state of the last few phenotypes (read-only)


def blend_targets(coeff: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """``coeff (B, S) @ targets (S, 3n)`` in float32 over the targets some row weights: a
    phenotype weights at most about a hundred of the 624 (its anchors' neighbours), so this is
    several times faster than the whole product, with the same terms (in another order)."""
    nz = np.flatnonzero(np.any(coeff != 0, axis=0))
    return coeff[:, nz].astype(np.float32) @ targets[nz]


@lru_cache(maxsize=2)
def _targets(vertex_indices: tuple | None) -> np.ndarray:
    b = np.asarray(model()._assets.blendshapes)
    if vertex_indices is not None:
        b = b[:, list(vertex_indices), :]
    return np.ascontiguousarray(b.reshape(b.shape[0], -1))  # a view when contiguous (float32, as stored)


def forward(params: dict, skeleton: bool = False, vertex_indices=None, fast: bool = False):
    """The model's vertices (B, N, 3) (or bone transforms (B, J, 4, 4)) in its own frame, from
    ``params`` as ``get_rest_pose`` gives them (with ``shape``), rows with one shape sharing its
    state. ``fast`` (the fit's): the shape and the skinning blended over the weights that are not
    zero, as the fit's sample is (2 times faster; the ground truth keeps the whole products, its
    digest pinned)."""
    m = model()
    shapes = np.asarray(params["shape"], np.float64).reshape(-1, 6)
    uniq, inv = np.unique(shapes, axis=0, return_inverse=True)
    ident = identity(uniq, vertex_indices, fast)
    ident = {k: v[inv.ravel()] for k, v in ident.items()}
    p = {k: v for k, v in params.items() if k != "shape"}
    if skeleton:
        return np.asarray(m.forward_skeleton(**p, identity=ident))
    # The library's forward_vertices, with its skinning (9 weighted gathers of a (B, V, 3, 4)
    # array per call) as one matrix product of the weights: 5 to 10 times faster.
    from body_models._common import skinning

    T = m.prepare_pose(p["body_pose"], p["head_pose"], p["hand_pose"], identity=ident)["skinning_transforms"]
    T = np.asarray(T)
    rest = ident["rest_vertices"]
    if vertex_indices is not None:
        rest = rest[:, np.asarray(vertex_indices)]
    W = _weights(None if vertex_indices is None else tuple(np.asarray(vertex_indices).tolist()), fast)
    B, J = T.shape[:2]
    blend = (
        (W @ T[:, :, :3, :].transpose(1, 0, 2, 3).reshape(J, B * 12)).reshape(W.shape[0], B, 3, 4).transpose(1, 0, 2, 3)
    )
    x = rest.astype(np.float64)
    v = affine(blend, x)
    return np.asarray(
        skinning.apply_global_transform(
            v, p.get("global_rotation"), p.get("global_translation"), m.rotation_type, xp=np
        )
    )


@lru_cache(maxsize=4)
def _weights(vertex_indices: tuple | None, sparse: bool = False):
    """(V, J) skinning weights of the model (its compact per-vertex slots, dense or, about 4
    bones a vertex, as a SciPy sparse matrix: its products cost a sixth)."""
    m = model()
    cs = m._assets.compact_skinning
    ji, jw = np.asarray(cs.joint_indices), np.asarray(cs.joint_weights, np.float64)
    if vertex_indices is not None:
        ji, jw = ji[list(vertex_indices)], jw[list(vertex_indices)]
    W = np.zeros((len(ji), len(m.joint_names)))
    rows = np.repeat(np.arange(len(ji)), ji.shape[1])
    ok = ji.ravel() >= 0
    np.add.at(W, (rows[ok], ji.ravel()[ok]), jw.ravel()[ok])
    if sparse:
        from scipy import sparse as sp

        return sp.csr_matrix(W)
    return W


@dataclass(frozen=True)
class Rig:
    """The body model's fixed structure (shared, cached: do not modify its arrays).

    Attributes
    ----------
    names : list of the model's bone names, parents first
    parents : (J,) int index of each bone's parent (-1 for the root)
    faces : (F, 3) int64 triangles (each MakeHuman quad split in two)
    parts : (N,) int index into :data:`PARTS` of each vertex (its most weighted bone's part)
    """

    names: list
    parents: np.ndarray
    faces: np.ndarray
    parts: np.ndarray


@lru_cache(maxsize=1)
def rig() -> Rig:
    """The model's :class:`Rig` (built once per process)."""
    m = model()
    names = list(m.joint_names)
    faces = np.asarray(m.faces)
    tris = np.concatenate([faces[:, [0, 1, 2]], faces[:, [0, 2, 3]]]).astype(np.int64)
    bone_of_vertex = np.asarray(m.skin_weights).argmax(axis=1)
    part_index = np.array([PARTS.index(bone_part(n)) for n in names])
    return Rig(names, np.asarray(m.parents), tris, part_index[bone_of_vertex])


@dataclass
class Body:
    """A posed body in the world frame (Y up, metres, facing +Z, feet on y = 0).

    Attributes
    ----------
    vertices : (N, 3) float
    faces : (F, 3) int (triangles; each MakeHuman quad split in two)
    parts : (N,) int index into :data:`PARTS`
    joints : dict HAnim name -> (3,) world position
    bone_transforms : (J, 4, 4) world transforms of every bone (for skinning later)
    """

    vertices: np.ndarray
    faces: np.ndarray
    parts: np.ndarray
    joints: dict
    bone_transforms: np.ndarray


@dataclass
class Posed:
    """A posed body before it is placed: world axes (Y up, facing +Z), root at the origin."""

    vertices: np.ndarray
    transforms: np.ndarray  # (J, 4, 4) bone transforms, world axes
    params: dict  # the body model's inputs (shape, body_pose, ...), for re-posing


def pose_body(shape=None, rotations_deg=None, directions=None) -> Posed:
    """Pose the Anny body by world-axis rotations or by target bone directions, parents first.

    Parameters
    ----------
    shape : 6 floats in 0..1 (gender, age, muscle, weight, height, proportions), optional.
    rotations_deg : dict bone -> (3,) rotation vector in degrees, world axes (Y up, facing +Z),
        applied at that bone after its parents have turned.
    directions : dict bone -> (child_bone, target (3,)[, (bone_a, bone_b, target2 (3,))]).
        The bone turns by the smallest rotation that points the segment from its head to
        ``child_bone``'s head along ``target`` (world axes of the unplaced body), so twist stays
        as in the rest pose; with the optional third item it then twists about ``target`` until
        the vector from ``bone_b``'s head to ``bone_a``'s head points as near ``target2`` as it can.
    """
    p = pose_params(shape, rotations_deg, directions)
    verts = forward(p)[0] @ MODEL_TO_WORLD.T
    T = forward(p, skeleton=True)[0]
    W = np.eye(4)
    W[:3, :3] = MODEL_TO_WORLD
    return Posed(verts, W @ T, {k: np.asarray(v).copy() for k, v in p.items()})


def pose_params(shape=None, rotations_deg=None, directions=None) -> dict:
    """:func:`pose_body`'s model parameters alone, without posing the mesh (a tenth of the time)."""
    from scipy.spatial.transform import Rotation

    m = model()
    rg = rig()
    names, parents = rg.names, rg.parents
    p = m.get_rest_pose(batch_dims=(1,))
    if shape is not None:
        p["shape"] = np.asarray(shape, np.float64).reshape(1, 6)
    rotations_deg = dict(rotations_deg or {})
    directions = dict(directions or {})
    if rotations_deg or directions:
        rest = forward(p, skeleton=True)[0]
        G = rest[:, :3, :3]
        heads = rest[:, :3, 3]
        idx = {n: i for i, n in enumerate(names)}
        delta = np.tile(np.eye(3), (len(names), 1, 1))  # model-frame rotation of each joint
        body_rows = {j: r for r, j in enumerate(m.pose_joint_indices["body_pose"])}
        body_pose = np.array(p["body_pose"], dtype=np.float64)
        unknown = [b for b in list(rotations_deg) + list(directions) if b not in idx]
        if unknown:
            raise KeyError(f"unknown bone {unknown[0]!r}")
        C = MODEL_TO_WORLD
        for j in range(len(names)):  # joints are ordered parents first
            par = parents[j]
            Dp = delta[par] if par >= 0 else np.eye(3)
            name = names[j]
            if name in rotations_deg or name in directions:
                if j not in body_rows:
                    raise KeyError(f"bone {name!r} is not driven by the body pose")
                Rw = np.eye(3)
                if name in rotations_deg:
                    Rw = C.T @ Rotation.from_rotvec(np.deg2rad(rotations_deg[name])).as_matrix() @ C
                if name in directions:
                    child, target, *second = directions[name]
                    seg = Dp @ (heads[idx[child]] - heads[j])
                    t = C.T @ np.asarray(target, float)
                    Rw = minimal_rotation(seg, t)
                    if second:
                        a, b, t2 = second[0]
                        Rw = twist_to(Rw, t, Dp @ (heads[idx[a]] - heads[idx[b]]), C.T @ np.asarray(t2, float))
                local = G[j].T @ Dp.T @ Rw @ Dp @ G[j]
                body_pose[0, body_rows[j]] = Rotation.from_matrix(local).as_rotvec()
                delta[j] = Rw @ Dp
            else:
                delta[j] = Dp
        p["body_pose"] = body_pose
    return p


def hanim_joints(transforms: np.ndarray, vertices: np.ndarray) -> dict:
    """HAnim joints (docs/conventions.md) from bone transforms; head_top is the head's highest vertex.

    ``vertices`` are those of the full Anny mesh (their part labels pick the head).
    """
    rg = rig()
    names, parts = rg.names, rg.parts
    idx = {n: i for i, n in enumerate(names)}
    heads = transforms[:, :3, 3]
    joints = {h: heads[idx[b]].copy() for h, b in HANIM_TO_BONE.items()}
    joints["HumanoidRoot"] = 0.5 * (joints["l_hip"] + joints["r_hip"])
    head = vertices[parts == PARTS.index("head")]
    joints["head_top"] = head[head[:, 1].argmax()].copy()
    return joints


def make_body(shape=None, rotations_deg=None, yaw_deg: float = 0.0, position_xz=(0.0, 0.0)) -> Body:
    """Pose the Anny body (:func:`pose_body`), turn it by ``yaw_deg`` and stand it on the floor.

    ``position_xz`` is where the midpoint between the hips stands, metres.
    """
    from scipy.spatial.transform import Rotation

    rg = rig()
    tris, parts = rg.faces, rg.parts
    posed = pose_body(shape, rotations_deg)
    verts, T = posed.vertices, posed.transforms.copy()
    Ry = Rotation.from_euler("y", yaw_deg, degrees=True).as_matrix()
    verts = verts @ Ry.T
    T[:, :3, :] = np.einsum("ij,njk->nik", Ry, T[:, :3, :])
    j0 = hanim_joints(T, verts)
    hips = j0["HumanoidRoot"]
    shift = np.array([position_xz[0] - hips[0], -verts[:, 1].min(), position_xz[1] - hips[2]])
    verts = verts + shift
    T[:, :3, 3] += shift
    return Body(verts, tris, parts.copy(), hanim_joints(T, verts), T)
