"""The pose search's starts: the body model faced every eighth of a turn, each arm put elsewhere, the twin.

:func:`hypotheses` gives the first round (:mod:`avatar_steps.posesearch` fits each briefly):
the facings from the hull's chest axis by both arms down or held out, scaled to the hull's height
and stood on its floor at its centre, and the geometric skeleton's start where there is one.
:func:`arm_alternatives` gives, from a fitted body, one arm at a time put elsewhere (people hold
each arm its own way); :func:`twin` the same joints facing the other way.

Frames: world metres, +Y up; rotations of the model's bones in degrees, in its local frames, the
left side's (the right side's mirrored).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from avatar_steps import body as body_mod
from avatar_steps import facing

START_SHAPE = (0.5,) * 6  # the phenotype every hypothesis starts from
ARM_ABDUCTION_DEG = (0.0, 35.0)  # both upper arms at the rest A-pose, or held out: the first round
# Facings tried, degrees from a normal of the chest's axis: every eighth of a turn. A hull of 4
# views has cross-sections shaped by the cameras more than by the chest (calibration member 6:
# its axis 43 degrees off), and a fit started further than 45 degrees off stays there.
TURNS = tuple(float(a) for a in range(0, 360, 45))
# Then each arm on its own, the left side's bones (the bones not named keep their fit): the whole
# arm at rest or level, the forearm straight; the hand on the hip (the upper arm 20 degrees out,
# the forearm bent 100 degrees and turned 60); the forearm bent 90 degrees forwards or up with the
# upper arm as fitted (the population's elbows bend up to 100 degrees, forwards or sideways, and a
# short fit from a straight forearm folds it the wrong way: calibration members 0, 32 and 68).
ARM_ALTERNATIVES = {
    "0": {"upperarm01": (0.0, 0.0, 0.0), "lowerarm01": (0.0, 0.0, 0.0)},
    "70": {"upperarm01": (0.0, 0.0, 70.0), "lowerarm01": (0.0, 0.0, 0.0)},
    "hips": {"upperarm01": (0.0, 0.0, 20.0), "lowerarm01": (60.0, 0.0, -100.0)},
    "forearm forward": {"lowerarm01": (-90.0, 0.0, 0.0)},
    "forearm up": {"lowerarm01": (0.0, 0.0, 90.0)},
}

# The pose search's scan of the winner's arms (avatar_steps.posesearch.search_pose): the upper arm from
# against the torso to above the shoulder, the forearm straight or bent 45 or 90 degrees forwards
# or up (the population's arms, -12 to 80 degrees out, elbows to 100). Every pose is scored as it
# stands, without a fit: about a twentieth of a short fit each.
SCAN_ABDUCTION_DEG = (-15.0, 5.0, 25.0, 45.0, 65.0, 85.0)
SCAN_FOREARM_DEG = {"straight": (0.0, 0.0, 0.0), "forearm forward 45": (-45.0, 0.0, 0.0),
                    "forearm forward": (-90.0, 0.0, 0.0), "forearm up 45": (0.0, 0.0, 45.0),
                    "forearm up": (0.0, 0.0, 90.0)}  # fmt: skip
ARM_GRID = {
    f"{a:.0f} {f}": {"upperarm01": (0.0, 0.0, a), "lowerarm01": r}
    for a in SCAN_ABDUCTION_DEG
    for f, r in SCAN_FOREARM_DEG.items()
}


@dataclass
class Hypothesis:
    """One start of the search and where its short fit ended."""

    name: str  # "skeleton" (the geometric one) or "yaw <deg>, arms <deg>[, <arm alternatives>]"
    start: dict  # shape, body_pose (64, 3), scale, rotation (3, 3), translation (3,)
    cost: float = float("inf")  # robust cost after the short fit (pixels^2 / 2)
    rms_px: float = float("inf")
    result: object = None  # fit.FitResult
    final_cost: float | None = None  # at full size, for the finalists
    feet_outside: float | None = None  # share of the finalist's foot vertices outside a silhouette
    yaw: float | None = None  # the facing it starts from (degrees about +Y), for the chest's starts
    arms: str = ""  # the sides ("L", "R", "LR") an arm alternative put elsewhere
    implausible: list = field(default_factory=list)  # facing.implausible of the finalist's fitted body


@lru_cache(maxsize=8)
def _start_body(arms_deg: float):
    """The body at :data:`START_SHAPE` with both arms ``arms_deg`` out (the same for every search)."""
    rot = {"upperarm01.L": (0.0, 0.0, -arms_deg), "upperarm01.R": (0.0, 0.0, arms_deg)} if arms_deg else None
    return body_mod.pose_body(START_SHAPE, rotations_deg=rot)


def _arm_rotations(kind: str, side: str) -> dict:
    """Local rotations (degrees) of one side's arm bones for a pose of :data:`ARM_ALTERNATIVES` or
    :data:`ARM_GRID` (zero rotations left out: the model's rest)."""
    flip = np.array([1.0, 1.0, 1.0]) if side == "L" else np.array([1.0, -1.0, -1.0])  # left to right
    bones = ARM_ALTERNATIVES[kind] if kind in ARM_ALTERNATIVES else ARM_GRID[kind]
    return {f"{b}.{side}": tuple(np.asarray(r) * flip) for b, r in bones.items() if any(r)}


@lru_cache(maxsize=128)  # ARM_ALTERNATIVES' and ARM_GRID's poses of each side: 75
def _alternative_pose(kind: str, sides: str) -> np.ndarray:
    """The model's body pose with ``sides``' arms at ``kind``, a pose of :data:`ARM_ALTERNATIVES`
    or :data:`ARM_GRID` (read-only)."""
    rot = {}
    for side in sides:
        rot.update(_arm_rotations(kind, side))
    pose = np.array(body_mod.pose_params(START_SHAPE, rotations_deg=rot or None)["body_pose"][0], float)
    pose.setflags(write=False)
    return pose


def start_state(height: float, floor_y: float, centre_xz, yaw_deg: float, arms_deg: float) -> dict:
    """The body model at :data:`START_SHAPE`, arms ``arms_deg`` out, turned to face ``yaw_deg``
    (about +Y, 0 facing +Z), scaled to ``height`` and stood on the floor with its hips above
    ``centre_xz``: the fit's start (``aligned.json``'s fields)."""
    posed = _start_body(float(arms_deg))
    J = body_mod.hanim_joints(posed.transforms, posed.vertices)
    scale = height / float(J["head_top"][1] - posed.vertices[:, 1].min())
    from scipy.spatial.transform import Rotation  # here: scipy.spatial is 0.2 s of every start-up

    R = Rotation.from_euler("y", yaw_deg, degrees=True).as_matrix()
    foot = posed.vertices[:, 1].min()
    root = np.array([J["HumanoidRoot"][0], foot, J["HumanoidRoot"][2]])
    t = np.array([centre_xz[0], floor_y, centre_xz[1]]) - scale * (R @ root)
    return {
        "shape": list(START_SHAPE),
        "body_pose": np.array(posed.params["body_pose"][0], float),  # a copy: the body is shared
        "scale": scale,
        "rotation": R,
        "translation": t,
    }


def hypotheses(occupancy: np.ndarray, origin, voxel_size: float, start: dict | None = None, frame=None) -> list:
    """The search's starts (:class:`Hypothesis`): ``start`` (the geometric skeleton's aligned
    reference, when there is one) first, then facings from the hull's chest axis by arm poses.
    ``frame``: the hull's :func:`avatar_steps.facing.hull_frame`, when the caller has it."""
    y0, H, c, axis, _ = facing.hull_frame(occupancy, origin, voxel_size) if frame is None else frame
    # Facing cross(left, up) = (-az, 0, ax) for the left-right axis (ax, az); its yaw about +Y
    # (0 faces +Z, 90 faces +X). Which way along the axis is left is what the search finds.
    base = float(np.degrees(np.arctan2(-axis[1], axis[0])))
    out = [Hypothesis("skeleton", start)] if start is not None else []
    for turn in TURNS:
        for arms in ARM_ABDUCTION_DEG:
            yaw = (base + turn) % 360.0
            name = f"yaw {round(yaw) % 360}, arms {arms:.0f}"
            out.append(Hypothesis(name, start_state(H, y0, c, yaw, arms), yaw=yaw))
    return out


@lru_cache(maxsize=1)  # read by every arm start: the model's rows do not change
def _arm_rows() -> dict:
    """Rows of the model's body pose of each side's bones: {"L": {"upperarm01": row, ...}, ...}."""
    m = body_mod.model()
    names = list(m.joint_names)
    rows = {j: r for r, j in enumerate(m.pose_joint_indices["body_pose"])}
    return {s: {b: rows[names.index(f"{b}.{s}")] for b in ("upperarm01", "lowerarm01")} for s in "LR"}


def state(r) -> dict:
    """A fit's result as a start."""
    return {
        "shape": r.shape,
        "body_pose": r.body_pose,
        "scale": r.similarity["scale"],
        "rotation": r.similarity["rotation"],
        "translation": r.similarity["translation"],
    }


def arm_alternatives(h: Hypothesis, done: str = "") -> list:
    """Starts from ``h``'s fitted body with an arm put elsewhere: each side's arm (but those of
    ``done``) alone at each of :data:`ARM_ALTERNATIVES`, the rest as fitted, and both hands on
    the hips. The search's first round turns both arms alike and straight; a person often holds
    them differently."""
    out = []
    for kind in ARM_ALTERNATIVES:
        for sides in ("L", "R", "LR") if kind == "hips" else ("L", "R"):
            if not set(sides) & set(done):
                out.append(arm_start(h, kind, sides))
    return out


def arm_start(h: Hypothesis, kind: str, sides: str) -> Hypothesis:
    """``h``'s fitted body with the arms of ``sides`` ("L", "R" or "LR") at ``kind`` (a name of
    :data:`ARM_ALTERNATIVES` or :data:`ARM_GRID`; the bones it does not name as fitted)."""
    rows = _arm_rows()
    bones = ARM_ALTERNATIVES[kind] if kind in ARM_ALTERNATIVES else ARM_GRID[kind]
    pose = _alternative_pose(kind, sides)
    st = state(h.result)
    bp = np.array(st["body_pose"], float)
    for side in sides:
        for b in bones:
            bp[rows[side][b]] = pose[rows[side][b]]
    st["body_pose"] = bp
    what = "hands on hips" if sides == "LR" else f"{sides} {kind}" if "forearm" in kind else f"{sides} arm {kind}"
    return Hypothesis(f"{h.name}, {what}", st, arms=sides)


def twin(h: Hypothesis, floor_y: float, limbs=("arms", "legs")) -> Hypothesis:
    """A start facing the other way from ``h``'s fitted body: the reference aligned to its joints
    with left and right exchanged (:func:`avatar_steps.facing.mirrored`), so that every joint
    stays where it is. At few views the two cast nearly the same silhouettes; only the feet and
    the profile tell them apart. ``limbs=("arms",)`` or ``("legs",)``: only those exchanged, for
    a body whose torso turned half a turn between its legs and its arms."""
    from avatar_steps import reference

    J = {k: np.asarray(v, float) for k, v in h.result.joints.items()}
    ref = reference.make_reference()
    al = reference.align(ref, facing.mirrored(J, limbs), float(J["head_top"][1] - floor_y))
    both = set(limbs) >= {"arms", "legs"}
    name = f"{h.name.split(',')[0]}, turned" if both else f"{h.name}, {' and '.join(limbs)} exchanged"
    return Hypothesis(name, aligned_start(ref, al))


def aligned_start(ref, al) -> dict:
    """The fit's start from an aligned reference (``aligned.json``'s fields)."""
    return {
        "shape": ref.shape,
        "body_pose": al.params["body_pose"][0],
        "scale": al.scale,
        "rotation": al.rotation,
        "translation": al.translation,
    }
