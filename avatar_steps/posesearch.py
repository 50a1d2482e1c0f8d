"""Beyond the paper: the pose found by the body model where the geometric skeleton cannot read the hull.

The geometric skeleton (:mod:`avatar_steps.skeleton`, paper section 3.1) reads limbs from the
hull's slices: two legs that split at a crotch, arms that stand clear of the torso. A dress or a
skirt joins the legs, a coat hides the crotch, arms held against the torso merge with it. There
the body model itself is posed from several starting hypotheses and fitted to every silhouette by
the fit method's robust least squares (:func:`avatar_steps.fit.fit_body`); the hypothesis with the
lowest robust cost wins. Left and right come out of the fit, against the silhouettes of the
labelled model, never from the order in which blobs were found.

The hypotheses (:func:`hypotheses`): the facing from the hull's horizontal principal axes at
chest height (the shoulders' line runs left-right, so the body faces along one of the two
perpendiculars; the other two directions are tried as well when the chest's cross-section is
nearly round), both arms down or held out, scaled to the hull's height and stood on its floor at
its centre; the geometric skeleton, where it was found, is one more. Each gets a short fit on
views at half size. The best start of each of the two leading facings is then refined alike:
each arm alone put down and level (:func:`arm_alternatives`), since people hold their arms
differently, and fitted on at full size; the lowest robust cost wins.

Frames: world metres, +Y up, the subject standing on the hull's lowest voxels.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from avatar_steps import body as body_mod
from avatar_steps import facing, fit, mapping
from avatar_steps.skeleton import LIMBS, Skeleton

START_SHAPE = (0.5,) * 6  # the phenotype every hypothesis starts from
ARM_ABDUCTION_DEG = (0.0, 35.0)  # both upper arms at the rest A-pose, or held out: the first round
ARM_ALTERNATIVES = ("0", "70", "hips")  # then each arm on its own: at rest, level, on the hip
# Hands on the hips: the upper arm 20 degrees out, the forearm bent 100 degrees and turned 60.
HANDS_ON_HIPS_DEG = {"upperarm01": (0.0, 0.0, 20.0), "lowerarm01": (60.0, 0.0, -100.0)}
SEARCH_ITERATIONS = 4  # Levenberg-Marquardt iterations per hypothesis
FINAL_ITERATIONS = 6  # for the finalists, from where their short fits ended
SEARCH_TOL = 3e-2  # a fit of the search ends at a gain under 3 % (the fit method's own rule: 1 %)
SIDE_ITERATIONS = 0  # the sides check compares the two poses as they stand
# Facings tried, degrees from a normal of the chest's axis: every eighth of a turn. A hull of 4
# views has cross-sections shaped by the cameras more than by the chest (calibration member 6:
# its axis 43 degrees off), and a fit started further than 45 degrees off stays there.
TURNS = tuple(float(a) for a in range(0, 360, 45))
# The hypotheses are told apart on views of this scale (a quarter of the pixels: the distance
# transforms and outlines cost a quarter); the winner is fitted on at full size.
SEARCH_SCALE = 0.5
MIN_SEARCH_SIDE = 100  # pixels: views are not scaled below this on their shorter side


@dataclass
class Hypothesis:
    """One start of the search and where its short fit ended."""

    name: str  # "skeleton" (the geometric one) or "yaw <deg>, arms <deg>"
    start: dict  # shape, body_pose (64, 3), scale, rotation (3, 3), translation (3,)
    cost: float = float("inf")  # robust cost after the short fit (pixels^2 / 2)
    rms_px: float = float("inf")
    result: object = None  # fit.FitResult
    final_cost: float | None = None  # at full size, for the finalists
    feet_outside: float | None = None  # share of the finalist's foot vertices outside a silhouette
    yaw: float | None = None  # the facing it starts from (degrees about +Y), for the chest's starts


@dataclass
class PoseSearch:
    """The search's result: the winner's fitted joints and the ranking of every hypothesis."""

    joints: dict  # HAnim joints of the fitted body, world metres
    forward: np.ndarray  # (3,) unit facing, horizontal
    height: float  # floor to head top, metres
    fit: object  # fit.FitResult of the winner (after its final iterations)
    winner: str
    hypotheses: list = field(default_factory=list)  # [{"name", "cost", "rms_px"}], in the order tried
    iou: float = 0.0  # mean silhouette IoU of the winner's body
    inside: float = 0.0  # mean share of the winner's silhouettes inside the masks
    elapsed_s: float = 0.0

    def summary(self) -> dict:
        return {
            "winner": self.winner,
            "silhouette_iou": self.iou,
            "silhouette_inside": self.inside,
            "rms_px": float(self.fit.rms_px),
            "hypotheses": self.hypotheses,
            "elapsed_s": self.elapsed_s,
        }


@lru_cache(maxsize=8)
def _start_body(arms_deg: float):
    """The body at :data:`START_SHAPE` with both arms ``arms_deg`` out (the same for every search)."""
    rot = {"upperarm01.L": (0.0, 0.0, -arms_deg), "upperarm01.R": (0.0, 0.0, arms_deg)} if arms_deg else None
    return body_mod.pose_body(START_SHAPE, rotations_deg=rot)


@lru_cache(maxsize=16)
def _alternative_pose(kind: str, sides: str) -> np.ndarray:
    """The model's body pose with ``sides``' arms at :data:`ARM_ALTERNATIVES` ``kind`` (read-only)."""
    rot = {}
    for side in sides:
        rot.update(_arm_rotations(kind, side))
    pose = np.array(body_mod.pose_body(START_SHAPE, rotations_deg=rot or None).params["body_pose"][0], float)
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


def scaled_views(cameras, masks, scale: float = SEARCH_SCALE):
    """The views at ``scale`` (cameras and masks, a mask pixel kept where over half of it is
    inside), or as they are where that would make a side shorter than :data:`MIN_SEARCH_SIDE`."""
    import cv2

    out_c, out_m = [], []
    for cam, m in zip(cameras, masks):
        w, h = round(cam.width * scale), round(cam.height * scale)
        if min(w, h) < MIN_SEARCH_SIDE:
            out_c.append(cam)
            out_m.append(m)
            continue
        out_c.append(cam.with_size(w, h))
        out_m.append(cv2.resize(m.astype(np.float32), (w, h), interpolation=cv2.INTER_AREA) > 0.5)
    return out_c, out_m


def _arm_rows() -> dict:
    """Rows of the model's body pose of each side's upper and lower arm: {"L": (upper, lower), ...}."""
    m = body_mod.model()
    names = list(m.joint_names)
    rows = {j: r for r, j in enumerate(m.pose_joint_indices["body_pose"])}
    return {s: (rows[names.index(f"upperarm01.{s}")], rows[names.index(f"lowerarm01.{s}")]) for s in "LR"}


def _state(r) -> dict:
    """A fit's result as a start."""
    return {
        "shape": r.shape,
        "body_pose": r.body_pose,
        "scale": r.similarity["scale"],
        "rotation": r.similarity["rotation"],
        "translation": r.similarity["translation"],
    }


def _arm_rotations(kind: str, side: str) -> dict:
    """Local rotations (degrees) of one side's arm bones for an :data:`ARM_ALTERNATIVES` pose."""
    flip = np.array([1.0, 1.0, 1.0]) if side == "L" else np.array([1.0, -1.0, -1.0])  # left to right
    if kind == "hips":
        return {f"{b}.{side}": tuple(np.asarray(r) * flip) for b, r in HANDS_ON_HIPS_DEG.items()}
    return {f"upperarm01.{side}": tuple(np.array([0.0, 0.0, float(kind)]) * flip)} if float(kind) else {}


def arm_alternatives(h: Hypothesis) -> list:
    """Starts from ``h``'s fitted body with its arms put elsewhere: each side's arm alone at each
    of :data:`ARM_ALTERNATIVES` (the rest as fitted; a raised arm's forearm straight), and both
    hands on the hips. The search's first round turns both arms alike and straight; a person
    often holds them differently."""
    rows = _arm_rows()
    out = []
    for kind in ARM_ALTERNATIVES:
        for sides in ("L", "R", "LR") if kind == "hips" else ("L", "R"):
            pose = _alternative_pose(kind, sides)
            st = _state(h.result)
            bp = np.array(st["body_pose"], float)
            for side in sides:
                up, low = rows[side]
                bp[up], bp[low] = pose[up], pose[low]
            st["body_pose"] = bp
            what = "hands on hips" if sides == "LR" else f"{sides} arm {kind}"
            out.append(Hypothesis(f"{h.name.split(',')[0]}, {what}", st))
    return out


def finalists(ranked: list, facings: list) -> list:
    """The best hypothesis of each of the two leading facings. A hypothesis faces where its fit
    turned the body (the skeleton's start too), to the nearest of ``facings`` (yaws, degrees)."""
    best = {}
    for h in ranked:
        y = facing.fitted_yaw(h.result.joints)
        best.setdefault(min(facings, key=lambda f: facing.angle(y, f)), h)
    return sorted(best.values(), key=lambda h: h.cost)[:2]


def twin(h: Hypothesis, floor_y: float) -> Hypothesis:
    """A start facing the other way from ``h``'s fitted body: the reference aligned to its joints
    with left and right exchanged (:func:`avatar_steps.facing.mirrored`), so that every joint stays where it is. At
    few views the two cast nearly the same silhouettes; only the feet and the profile tell them
    apart."""
    from avatar_steps import reference

    J = {k: np.asarray(v, float) for k, v in h.result.joints.items()}
    ref = reference.make_reference()
    al = reference.align(ref, facing.mirrored(J), float(J["head_top"][1] - floor_y))
    return Hypothesis(f"{h.name.split(',')[0]}, turned", _start(ref, al))


def _fit(h: Hypothesis, cameras, masks, fields, iterations: int):
    s = h.start
    res = fit.fit_body(
        cameras,
        masks,
        s["shape"],
        s["body_pose"],
        s["scale"],
        s["rotation"],
        s["translation"],
        max_iterations=iterations,
        fields=fields,
        tol=SEARCH_TOL,
    )
    return res if np.all(np.isfinite(res.vertices)) and np.isfinite(res.cost[-1]) else None


def search_pose(cameras, masks, occupancy, origin, voxel_size: float, start: dict | None = None) -> PoseSearch:
    """The pose of the body model that best explains the silhouettes, from :func:`hypotheses`.

    Parameters
    ----------
    cameras, masks : the views; masks (H, W) bool.
    occupancy, origin, voxel_size : the main body's visual hull (X, Y, Z) bool and its grid.
    start : the geometric skeleton's aligned reference (``aligned.json``'s fields), or None.

    Every hypothesis gets :data:`SEARCH_ITERATIONS` of the robust fit on views at
    :data:`SEARCH_SCALE`; the best of the two leading facings (:func:`finalists`) and the
    leader's :func:`twin` are refined and fitted on for :data:`FINAL_ITERATIONS` at full size; the lowest cost there, times one plus the share of
    its feet outside the silhouettes (:func:`avatar_steps.facing.feet_outside`), wins. Raises ValueError when no hypothesis
    gives a finite body (cameras that do not look at the hull).
    """
    from avatar_steps import reference  # silhouettes: the renderer, only where a search runs

    t = time.perf_counter()
    small_cams, small_masks = scaled_views(cameras, masks)
    small_fields = mapping.silhouette_fields(small_masks)
    frame = facing.hull_frame(occupancy, origin, voxel_size)
    tried = hypotheses(occupancy, origin, voxel_size, start, frame)
    for h in tried:
        res = _fit(h, small_cams, small_masks, small_fields, SEARCH_ITERATIONS)
        if res is not None:
            h.cost, h.rms_px, h.result = float(res.cost[-1]), float(res.rms_px), res
    ranked = sorted((h for h in tried if h.result is not None), key=lambda h: h.cost)
    if not ranked:
        raise ValueError("no posed body model gives a finite projection in every view")
    # The two leading facings, each refined alike: one arm at a time put elsewhere (kept where it
    # lowers the cost), then fitted on at full size; and the leader's twin facing the other way.
    # Refining only the leader would hand it the win: a short fit can rank a body facing
    # backwards first.
    fields = mapping.silhouette_fields(masks)
    finals = []
    facings = [h.yaw for h in tried if h.yaw is not None]

    def final(h):
        f = _fit(Hypothesis(h.name, _state(h.result)), cameras, masks, fields, FINAL_ITERATIONS)
        if f is not None:
            h.final_cost, h.feet_outside = float(f.cost[-1]), facing.feet_outside(f.vertices, cameras, fields)
            finals.append((h.final_cost * (1.0 + h.feet_outside), h.name, f))

    for i, lead in enumerate(finalists(ranked, facings)):
        group = [lead]
        for h in arm_alternatives(lead):
            res = _fit(h, small_cams, small_masks, small_fields, SEARCH_ITERATIONS)
            if res is not None:
                h.cost, h.rms_px, h.result = float(res.cost[-1]), float(res.rms_px), res
                group.append(h)
            tried.append(h)
        h = min(group, key=lambda g: g.cost)
        final(h)
        if i == 0:
            tw = twin(h, frame[0])
            res = _fit(tw, small_cams, small_masks, small_fields, SEARCH_ITERATIONS)
            tried.append(tw)
            if res is not None:
                tw.cost, tw.rms_px, tw.result = float(res.cost[-1]), float(res.rms_px), res
                final(tw)
    if not finals:
        raise ValueError("no posed body model gives a finite projection in every view")
    _, winner, final = min(finals, key=lambda c: c[0])
    sil = reference.silhouettes(final.vertices, body_mod.rig().faces, cameras)
    iou = float(np.mean([reference.silhouette_iou(a, m) for a, m in zip(sil, masks)]))
    inside = float(np.mean([(a & m).sum() / max(a.sum(), 1) for a, m in zip(sil, masks)]))
    J = final.joints
    left = np.asarray(J["l_hip"]) - np.asarray(J["r_hip"])
    fwd = np.cross(left, [0.0, 1.0, 0.0])
    fwd[1] = 0.0
    fwd /= max(np.linalg.norm(fwd), 1e-12)
    y0 = frame[0]
    return PoseSearch(
        {k: np.asarray(v, float) for k, v in J.items()},
        fwd,
        float(J["head_top"][1] - y0),
        final,
        winner,
        [
            {
                "name": h.name,
                "cost": h.cost,
                "rms_px": h.rms_px,
                "final_cost": h.final_cost,
                "feet_outside": h.feet_outside,
            }
            for h in tried
        ],
        iou,
        inside,
        time.perf_counter() - t,
    )


VERIFY_IOU = 0.7  # the aligned reference's mean silhouette IoU under which the search re-examines a skeleton
MIN_SEARCH_IOU = 0.7  # mean silhouette IoU below which the searched body does not explain the views
# ... unless the body stands inside the silhouettes, the rest being loose clothes (a long dress
# at 4 views: IoU 0.66-0.69, 90-92 % inside, on the population's calibration half).
CLOTHED_MIN_IOU = 0.6
CLOTHED_MIN_INSIDE = 0.85


def explains(ps: PoseSearch) -> bool:
    """Whether the searched body explains the silhouettes: mean IoU at least :data:`MIN_SEARCH_IOU`,
    or :data:`CLOTHED_MIN_IOU` with :data:`CLOTHED_MIN_INSIDE` of its silhouettes inside the masks."""
    return ps.iou >= MIN_SEARCH_IOU or (ps.iou >= CLOTHED_MIN_IOU and ps.inside >= CLOTHED_MIN_INSIDE)


def _start(ref, al) -> dict:
    """The fit's start from an aligned reference (``aligned.json``'s fields)."""
    return {
        "shape": ref.shape,
        "body_pose": al.params["body_pose"][0],
        "scale": al.scale,
        "rotation": al.rotation,
        "translation": al.translation,
    }


def checked_skeleton(sk: Skeleton, cams, masks, occ, grid) -> Skeleton:
    """The geometric skeleton checked against the silhouettes.

    The reference aligned to it gives its mean silhouette IoU (``sk.agreement``). Above
    :data:`VERIFY_IOU`, its sides are confirmed: the body model posed by the skeleton and by its
    mirror image (left and right exchanged, so facing the other way) get a short fit each, and
    the lower robust cost, raised by the share of the feet outside (:func:`avatar_steps.facing.feet_outside`), must
    be the skeleton's (``sk.sides``). Under the IoU (a limb misread)
    or where the mirror fits better, the pose search runs with the aligned skeleton as one of its
    hypotheses; the lowest robust cost wins."""
    from avatar_steps import reference, skeleton

    ref = reference.make_reference()
    joints = skeleton.skeleton_to_json(sk)["joints"]
    al = reference.align(ref, joints, sk.height)
    small_cams, small_masks = scaled_views(cams, masks)  # the agreement at half size: a quarter of the pixels
    sil = reference.silhouettes(al.vertices, al.faces, small_cams)
    sk.agreement = float(np.mean([reference.silhouette_iou(a, m) for a, m in zip(sil, small_masks)]))
    if sk.agreement >= VERIFY_IOU:
        fields = mapping.silhouette_fields(small_masks)
        fits = [
            _fit(Hypothesis(n, _start(ref, a)), small_cams, small_masks, fields, SIDE_ITERATIONS)
            for n, a in (("as read", al), ("mirrored", reference.align(ref, facing.mirrored(joints), sk.height)))
        ]
        # The same rule as the search's final: the robust cost, raised by the feet outside.
        cost = [
            float(f.cost[-1]) * (1.0 + facing.feet_outside(f.vertices, small_cams, fields))
            if f is not None
            else float("inf")
            for f in fits
        ]
        sk.sides = {"as_read": cost[0], "mirrored": cost[1]}
        if cost[0] <= cost[1]:
            sk.aligned = (ref, al)  # the neutral reference aligned to these joints: what align_stage makes
            return sk
    try:
        ps = search_pose(cams, masks, occ, grid.origin, grid.voxel_size, start=_start(ref, al))
    except ValueError:
        return sk
    if ps.winner == "skeleton":
        sk.search = ps.summary()
        return sk
    out = as_skeleton(ps)
    out.agreement, out.sides = sk.agreement, sk.sides
    return out


def searched_skeleton(refusal, cams, masks, occ, grid):
    """The pose search's skeleton where the geometric one was refused, or the refusal (its
    message extended) when the best posed body does not explain the silhouettes either."""
    from avatar_steps.errors import SkeletonError

    try:
        ps = search_pose(cams, masks, occ, grid.origin, grid.voxel_size)
    except ValueError as e:
        return SkeletonError(refusal.part, f"{refusal.expected}; nor does the body model fit ({e})")
    if not explains(ps):
        return SkeletonError(
            refusal.part,
            f"{refusal.expected}; nor does the posed body model explain the silhouettes "
            f"(mean IoU {ps.iou:.2f} with {ps.inside:.0%} of it inside them; at least {MIN_SEARCH_IOU}, "
            f"or {CLOTHED_MIN_IOU} with {CLOTHED_MIN_INSIDE:.0%} inside, expected)",
        )
    return as_skeleton(ps)


def as_skeleton(ps: PoseSearch) -> Skeleton:
    """The search's joints as the pose stage's :class:`avatar_steps.skeleton.Skeleton` (the 18
    limbs; no body-part boundaries or centroid curves: those are the slices', not the model's)."""
    return Skeleton(dict(ps.joints), LIMBS, {}, {}, ps.forward, ps.height, "search", ps.summary())
