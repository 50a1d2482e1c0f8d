"""The reference and synthetic body: Anny (MakeHuman) through body-models' NumPy API.

The model's own frame is Z up, -Y forward, +X the subject's left, root at the
pelvis. The project's world is Y up with the subject facing +Z, so a model
point ``(x, y, z)`` is the world point ``(x, z, -y)`` (:data:`MODEL_TO_WORLD`).
The model is loaded once per process; the first load builds body-models'
cache (~14 s), later loads take ~2 s.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from avatar_steps.io import REPO_ROOT

MODEL_TO_WORLD = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])

# HAnim joint -> MakeHuman bone whose head is that joint (CONVENTIONS.md).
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
PARTS = (
    "head", "neck", "torso",
    "l_upperarm", "r_upperarm", "l_forearm", "r_forearm", "l_hand", "r_hand",
    "l_thigh", "r_thigh", "l_shin", "r_shin", "l_foot", "r_foot",
)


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
    """The Anny model, loaded once per process."""
    from body_models.anny.numpy import ANNY

    return ANNY(model_path=str(anny_model_path()))


@lru_cache(maxsize=1)
def _rig():
    m = model()
    names = list(m.joint_names)
    faces = np.asarray(m.faces)
    tris = np.concatenate([faces[:, [0, 1, 2]], faces[:, [0, 2, 3]]]).astype(np.int64)
    bone_of_vertex = np.asarray(m.skin_weights).argmax(axis=1)
    part_index = np.array([PARTS.index(bone_part(n)) for n in names])
    return names, np.asarray(m.parents), tris, part_index[bone_of_vertex]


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


def make_body(shape=None, rotations_deg=None, yaw_deg: float = 0.0, position_xz=(0.0, 0.0)) -> Body:
    """Pose the Anny body and place it on the floor.

    Parameters
    ----------
    shape : sequence of 6 floats in 0..1, optional
        gender, age, muscle, weight, height, proportions (0.5 each by default).
    rotations_deg : dict bone name -> (3,) rotation vector in degrees, optional
        Each is a rotation in *world* axes (Y up, subject facing +Z) applied at
        that bone after its parents have turned (parents first).
    yaw_deg : float
        Turn of the whole body about the vertical axis.
    position_xz : (2,) floats
        Where the midpoint between the hips stands on the floor, metres.
    """
    m = model()
    names, parents, tris, parts = _rig()
    p = m.get_rest_pose(batch_dims=(1,))
    if shape is not None:
        p["shape"] = np.asarray(shape, np.float64).reshape(1, 6)
    rotations_deg = dict(rotations_deg or {})
    if rotations_deg:
        rest = np.asarray(m.forward_skeleton(**p))[0]
        G = rest[:, :3, :3]
        delta = np.tile(np.eye(3), (len(names), 1, 1))  # world delta of each joint
        body_rows = {j: r for r, j in enumerate(m.pose_joint_indices["body_pose"])}
        body_pose = np.array(p["body_pose"], dtype=np.float64)
        unknown = [b for b in rotations_deg if b not in names]
        if unknown:
            raise KeyError(f"unknown bone {unknown[0]!r}")
        C = MODEL_TO_WORLD
        for j in range(len(names)):  # joints are ordered parents first
            par = parents[j]
            Dp = delta[par] if par >= 0 else np.eye(3)
            if names[j] in rotations_deg:
                if j not in body_rows:
                    raise KeyError(f"bone {names[j]!r} is not driven by the body pose")
                Rw = C.T @ Rotation.from_rotvec(np.deg2rad(rotations_deg[names[j]])).as_matrix() @ C
                local = G[j].T @ Dp.T @ Rw @ Dp @ G[j]
                body_pose[0, body_rows[j]] = Rotation.from_matrix(local).as_rotvec()
                delta[j] = Rw @ Dp
            else:
                delta[j] = Dp
        p["body_pose"] = body_pose
    verts = np.asarray(m.forward_vertices(**p))[0] @ MODEL_TO_WORLD.T
    T = np.asarray(m.forward_skeleton(**p))[0]
    W = np.eye(4)
    W[:3, :3] = MODEL_TO_WORLD
    T = W @ T
    # Yaw about the vertical axis, then stand on the floor with the hips' midpoint at position_xz.
    Ry = Rotation.from_euler("y", yaw_deg, degrees=True).as_matrix()
    verts = verts @ Ry.T
    T[:, :3, :] = np.einsum("ij,njk->nik", Ry, T[:, :3, :])
    heads = T[:, :3, 3]
    idx = {n: i for i, n in enumerate(names)}
    hips = 0.5 * (heads[idx["upperleg01.L"]] + heads[idx["upperleg01.R"]])
    shift = np.array([position_xz[0] - hips[0], -verts[:, 1].min(), position_xz[1] - hips[2]])
    verts = verts + shift
    T[:, :3, 3] += shift
    heads = T[:, :3, 3]
    joints = {h: heads[idx[b]].copy() for h, b in HANIM_TO_BONE.items()}
    joints["HumanoidRoot"] = 0.5 * (joints["l_hip"] + joints["r_hip"])
    joints["head_top"] = verts[verts[:, 1].argmax()].copy()
    return Body(verts, tris, parts.copy(), joints, T)
