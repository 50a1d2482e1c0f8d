"""The pipeline: the reconstruct settings, the stages composed on arrays, and one in-process run.

The paper's sequence (section 2) is: silhouettes, visual hull, slices and skeleton, the
reference body aligned to the skeleton, the 2D body-part mapping, colour, a skinned avatar.
Each ``*_stage`` function takes arrays and small dataclasses and returns them; the workflow's
commands (``avatar_steps.steps``) read their inputs from files, call the same functions and
write what they return, and :func:`run_pipeline` calls them in sequence in one process. No
function here touches a file except :func:`run_pipeline`, which reads the dataset folder.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from avatar_steps import (
    body,
    color,
    divide,
    fit,
    hull,
    mapping,
    pieces,
    posesearch,
    reference,
    silhouette,
    skeleton,
    skirt,
    slicing,
)
from avatar_steps.dataset import Dataset, dataset_cameras, segment_params, segment_views, select_views, view_stubs
from avatar_steps.errors import InputError
from avatar_steps.export import JOINT_ORDER, SkinnedAvatar, hanim_parents, skin_weights

MAX_RESOLUTION = 1024
MIN_REFERENCE_FACES = 500
MAX_REFERENCE_FACES = 10**6
# The range of each numeric setting, inclusive (None: unbounded); ``threshold`` must be above 0.
# The command line's flags are parsed against the same ranges (``avatar_steps.steps.bounded``).
RANGES = {
    "resolution": (8, MAX_RESOLUTION),
    "views": (1, None),
    "margin": (0, 200),  # pixels; a wide margin makes OpenCV's dilation slow and huge
    "refine": (0, 50),
    "smooth": (0, 1000),
    "faces": (MIN_REFERENCE_FACES, MAX_REFERENCE_FACES),
    "iterations": (0, 200),
    "freeform": (0, 50),
}
# The displace stage's own default: the workflow refines the paper's mapping by 4 iterations
# and keeps the better of the two (a reconstruct run refines only when asked).
DISPLACE_REFINE = 4


@dataclass(frozen=True)
class Options:
    """The settings of one reconstruction (``reconstruct``'s flags), with their defaults.

    resolution : voxels along the hull box's longest side (8..1024).
    views : use this many views taken evenly (None: all).
    backend, conservative, margin : the visual hull's carving (``hull.visual_hull``), margin in px.
    threshold : the background subtraction's colour difference threshold (Lab units; None: default).
    method : the avatar's shape: ``fit`` (the body model fitted to the silhouettes) or ``paper``.
    merge, smooth, refine : the paper's mapping (``mapping.reshape_paper``) and the iterations of
        the silhouette refinement after it (0: none).
    shape, faces : the reference's phenotype (six values in 0..1) and its decimation (triangles).
    iterations, freeform : the fit's Levenberg-Marquardt (at most; it stops at a 1 % gain) and free-form iterations.
    """

    resolution: int = 128
    views: int | None = None
    backend: str = "octree"
    conservative: bool = False
    margin: int = 0
    threshold: float | None = None
    method: str = "fit"
    merge: str = "mean"
    refine: int = 0
    smooth: int = 10
    shape: tuple | None = None
    faces: int | None = None
    iterations: int = 20  # every spec's fit stops before it (12 cut wolf at 64^3 and lean short)
    freeform: int = 3

    def validate(self) -> Options:
        """Raise InputError naming the flag when a setting is out of range; return self."""
        check_resolution(self.resolution)
        check_reference(self.shape, self.faces)
        for name, (lo, hi) in RANGES.items():
            x = getattr(self, name)
            if x is not None and not (math.isfinite(x) and lo <= x and (hi is None or x <= hi)):
                span = f"from {lo} to {hi}" if hi is not None else f"of at least {lo}"
                raise InputError("(command line)", f"--{name}", f"an integer {span} (got {x})")
        t = self.threshold
        if t is not None and not (math.isfinite(t) and t > 0):
            raise InputError("(command line)", "--threshold", f"a finite number above 0 (got {t})")
        return self


def check_resolution(n: int) -> None:
    if not 8 <= n <= MAX_RESOLUTION:
        raise InputError(
            "(command line)",
            "--resolution",
            f"an integer from 8 to {MAX_RESOLUTION} (got {n}; its "
            f"hull alone would need about {max(n, 1) ** 3 * 2 / 2**30:.1f} GiB)",
        )


def check_reference(shape, faces) -> None:
    if shape is not None and (len(shape) != 6 or not all(0 <= x <= 1 for x in shape)):
        raise InputError(
            "(command line)",
            "--shape",
            "six comma-separated values in 0..1 (gender, age, muscle, weight, height, proportions)",
        )
    if faces is not None and not MIN_REFERENCE_FACES <= faces <= MAX_REFERENCE_FACES:
        raise InputError(
            "(command line)", "--faces", f"from {MIN_REFERENCE_FACES} to {MAX_REFERENCE_FACES} triangles (got {faces})"
        )


# ---------------------------------------------------------------- stages
def carve(cams, masks, options: Options):
    """The visual hull (``hull.Hull``) of the silhouettes; a bad set becomes an InputError, and
    so does a subject too small in the images for the pose stage to read."""
    silhouette.require_subject_size(cams, masks)
    try:
        return hull.visual_hull(
            cams,
            masks,
            options.resolution,
            backend=options.backend,
            conservative=options.conservative,
            margin_px=options.margin,
        )
    except ValueError as e:
        raise InputError("(silhouettes and cameras)", "visual_hull", str(e)) from None


@dataclass
class Pose:
    """The pose stage's result: tracked slices, re-sliced discontinuities and the skeleton."""

    slices: object  # slicing.Slices
    extra: list  # re-sliced discontinuities
    skeleton: object  # skeleton.Skeleton, or the skeleton.SkeletonError that refused it
    phantoms: list  # litres of the parts apart from the main body (dropped)
    timings: dict
    occupancy: np.ndarray | None = None  # the main body's hull (X, Y, Z) bool


def slice_stage(occ, grid) -> Pose:
    """The main body's slices, their moments and tracks, and the re-sliced discontinuities
    (paper section 3.1), without the skeleton (``Pose.skeleton`` is None)."""
    t = time.perf_counter()
    occ, phantoms = pieces.main_body(occ, grid.voxel_size)
    sl = slicing.track_blobs(slicing.slice_volume(occ, grid), grid.voxel_size)
    extra = slicing.reslice_discontinuities(occ, grid, sl)
    return Pose(sl, extra, None, phantoms, {"slice_moments": time.perf_counter() - t}, occ)


def pose_stage(occ, grid, cams=None, masks=None) -> Pose:
    """Slices, tracking and skeleton of a hull (paper section 3.1); a refusal is returned, not raised.

    Where the geometric skeleton cannot read the hull (a skirt joins the legs, arms merge with the
    torso) and the views are given, the body model's pose search (:mod:`avatar_steps.posesearch`)
    finds the pose instead; a hull that is not one standing person stays refused.
    """
    pose = slice_stage(occ, grid)
    t = time.perf_counter()
    try:
        if cams is not None and len(cams) < MIN_POSE_VIEWS:
            # Two silhouettes carve a hull of four-sided cones: no limb can be read from it.
            raise skeleton.SkeletonError(
                "views", f"at least {MIN_POSE_VIEWS} views of the subject to find its pose (got {len(cams)})"
            )
        pose.skeleton = skeleton.fit_skeleton(pose.occupancy, grid, pose.slices)
    except skeleton.SkeletonError as e:
        pose.skeleton = e
    pose.timings["fit_skeleton"] = time.perf_counter() - t
    sk = pose.skeleton
    if cams is None:
        return pose
    t = time.perf_counter()
    if isinstance(sk, skeleton.SkeletonError):
        if sk.part not in NOT_SEARCHED:
            pose.skeleton = posesearch.searched_skeleton(sk, cams, masks, pose.occupancy, grid)
    else:
        pose.skeleton = posesearch.checked_skeleton(sk, cams, masks, pose.occupancy, grid)
    pose.timings["pose_search"] = time.perf_counter() - t
    return pose


# Refusals the pose search does not try to overturn: too few views, no hull, several bodies,
# too small, lying.
NOT_SEARCHED = ("views", "hull", "body")
MIN_POSE_VIEWS = 3


def skeleton_or_fail(sk, where):
    """The skeleton, or the refusal as an InputError naming ``where`` (the hull file)."""
    if isinstance(sk, skeleton.SkeletonError):
        raise InputError(where, f"skeleton.{sk.part}", sk.expected + "; see slices.json for what was found")
    return sk


def aligned_info(ref, al) -> dict:
    """aligned.json's content: the posed joints and the state a fit or an export starts from."""
    return {
        "joints": al.joints,
        "parts": list(body.PARTS),
        "shape": ref.shape,
        "faces": int(len(al.faces)),
        "scale": al.scale,
        "rotation": al.rotation,
        "translation": al.translation,
        "body_pose": al.params["body_pose"][0],
    }


def align_stage(joints: dict, height, shape=None, faces=None):
    """The reference body (paper section 3.2) posed and scaled to the skeleton: (reference, aligned)."""
    ref = reference.make_reference(shape, faces)
    return ref, reference.align(ref, joints, height)


def reference_of(info: dict):
    """The decimated reference whose topology the avatar keeps, or None for the full body mesh."""
    if info.get("faces") and info["faces"] != len(body.rig().faces):
        return reference.make_reference(info.get("shape"), info["faces"])
    return None


def rigid_parts(smooth: int) -> list:
    """Part ids moved as a whole by the smoothed mapping (hands, feet); none for the plain mean."""
    return [body.PARTS.index(p) for p in body.RIGID_PARTS] if smooth else []


@dataclass
class Paper:
    """The paper's mapping (section 3.3): its candidate avatars and the one kept."""

    candidates: dict  # "paper" (the mapping), "refined" (its outline snapped): vertices
    seen: np.ndarray  # (N,) views that saw each vertex
    scores: dict  # mean silhouette IoU per candidate (when scored)
    best: str  # the candidate kept
    timings: dict


def paper_stage(
    V,
    F,
    parts,
    cams,
    masks,
    ref_parts,
    ref_depths,
    subject_maps,
    merge="mean",
    smooth=10,
    refine=0,
    score=True,
    where="(aligned reference)",
) -> Paper:
    """The paper's 2D body-part mapping of the aligned reference, refined by ``refine``
    iterations when asked, and the candidate whose silhouettes match the masks better."""
    rigid = rigid_parts(smooth)
    t = time.perf_counter()
    res = mapping.reshape_paper(
        V, F, cams, ref_parts, ref_depths, subject_maps, len(body.PARTS), smooth, rigid, parts, merge=merge
    )
    t_paper = time.perf_counter() - t
    candidates = {"paper": res.vertices}
    t = time.perf_counter()
    if refine > 0:
        candidates["refined"] = mapping.refine_silhouettes(
            res.vertices, F, cams, masks, refine, rigid_parts=rigid, parts=parts
        )
    t_refine = time.perf_counter() - t
    for name, X in candidates.items():
        if not np.all(np.isfinite(X)):
            raise InputError(where, "vertices", f"a reshaped avatar without NaN ({name} diverged)")
    scores, best = {}, "paper"
    if score or len(candidates) > 1:
        scores, best = choose_avatar(candidates, F, cams, masks)
    return Paper(candidates, res.seen, scores, best, {"displace": t_paper, "refine": t_refine})


def choose_avatar(candidates: dict, F, cams, masks):
    """(mean silhouette IoU per candidate, the name of the best): the one choice between the
    paper's mapping and its refinement, made alike by the workflow and ``reconstruct``."""
    scores = {
        name: float(np.mean([reference.silhouette_iou(a, m) for a, m in zip(reference.silhouettes(X, F, cams), masks)]))
        for name, X in candidates.items()
    }
    return scores, max(scores, key=scores.get)


def fit_stage(cams, masks, info: dict, hull=None, ref=None, iterations: int = 12, freeform: int = 3, score=True):
    """The fit method (avatar_steps.fit) on in-memory views; (FitResult, V, F, timings, silhouette
    IoU, or None unless ``score``: ``reconstruct`` measures the avatar's once, in its check)."""
    res, V, F, times = fit.fit_avatar(cams, masks, info, hull, ref, iterations, freeform)
    if not np.all(np.isfinite(V)):
        raise InputError("(silhouettes and cameras)", "fit", "a fitted body without NaN (the fit diverged)")
    iou = None
    if score:
        iou = float(np.mean([reference.silhouette_iou(a, m) for a, m in zip(reference.silhouettes(V, F, cams), masks)]))
    return res, V, F, times, iou


def skinned_avatar(V, F, C, joints: dict, ref=None):
    """The avatar skinned to the HAnim joints (the reference body's weights), or None on a vertex mismatch."""
    jn, w = skin_weights(*((ref.map_faces, ref.map_bary) if ref is not None else (None, None)))
    if len(jn) > len(V):
        return None
    names = JOINT_ORDER
    if len(V) > len(jn):  # a skirt layer after the body's vertices
        lj, lw = skirt.layer_weights(V[len(jn) :], V[: len(jn)], jn, w, joints, names)
        jn, w = np.vstack([jn, lj]), np.vstack([w, lw])
    parents = hanim_parents()
    return SkinnedAvatar(
        V,
        F,
        C,
        names,
        np.array([joints[n] for n in names]),
        [names.index(parents[n]) if parents[n] else -1 for n in names],
        jn,
        w,
    )


# ---------------------------------------------------------------- one run in one process
@dataclass
class Reconstruction:
    """Everything one in-process run of the pipeline makes (see :func:`run_pipeline`)."""

    cameras: list
    masks: list
    hull: object  # hull.Hull
    hull_mesh: tuple  # (vertices, faces)
    pose: Pose
    aligned: object = None  # reference.Aligned
    aligned_info: dict | None = None  # aligned.json's content
    reference: object = None  # the decimated reference, or None
    paper: Paper | None = None  # the paper's mapping and its candidates
    fit: object = None  # fit.FitResult
    fit_vertices: np.ndarray | None = None
    vertices: np.ndarray | None = None  # the avatar's shape
    faces: np.ndarray | None = None  # its faces (the aligned reference's, or with a skirt layer)
    colors: np.ndarray | None = None
    joints: dict | None = None  # the avatar's skeleton (of the fit, or the aligned reference)
    glb: object = None  # export.SkinnedAvatar
    timings: dict = field(default_factory=dict)
    left_out: list = field(default_factory=list)  # ids of views left out (pieces.one_body_views)

    @property
    def skeleton(self):
        return self.pose.skeleton


def run_pipeline(ds: Dataset, options: Options = Options(), avatar: bool = True) -> Reconstruction:
    """The whole pipeline on one dataset in one process; nothing is written (the caller writes).

    Images are decoded once, the GL context and the body model are made once per process.
    Stops after the skeleton when ``avatar`` is false or the skeleton was refused
    (``rec.skeleton`` is then the SkeletonError).
    """
    o = options
    timings = {}
    t = time.perf_counter()
    images = []
    all_masks = segment_views(ds, view_stubs(ds), segment_params(o.threshold), images)
    timings["segment"] = time.perf_counter() - t
    t = time.perf_counter()
    cams_all, _ = dataset_cameras(ds, all_masks)
    timings["calibrate"] = time.perf_counter() - t
    idx = select_views(len(cams_all), o.views)
    t = time.perf_counter()
    h, kept = pieces.one_body_views(carve, [cams_all[i] for i in idx], [all_masks[i] for i in idx], o, MIN_POSE_VIEWS)
    left_out = [cams_all[i].id for j, i in enumerate(idx) if j not in kept]
    idx = [idx[i] for i in kept]
    cams, masks, images = [cams_all[i] for i in idx], [all_masks[i] for i in idx], [images[i] for i in idx]
    timings["visual_hull"] = time.perf_counter() - t
    t = time.perf_counter()
    hmesh = hull.hull_mesh(h.occupancy, h.grid.origin, h.grid.voxel_size)
    timings["hull_mesh"] = time.perf_counter() - t
    pose = pose_stage(h.occupancy, h.grid, cams, masks)
    timings.update(pose.timings)
    rec = Reconstruction(cams, masks, h, hmesh, pose, timings=timings, left_out=left_out)
    if not avatar or isinstance(pose.skeleton, Exception):
        return rec
    t = time.perf_counter()
    skj = skeleton.skeleton_to_json(pose.skeleton)
    if pose.skeleton.aligned is not None and o.shape is None and o.faces is None:
        ref, al = pose.skeleton.aligned  # the pose check aligned the same reference to the same joints
    else:
        ref, al = align_stage(skj["joints"], skj.get("height_m"), o.shape, o.faces)
    rec.aligned, rec.reference = al, (ref if ref.map_faces is not None else None)
    rec.aligned_info = aligned_info(ref, al)
    timings["align_reference"] = time.perf_counter() - t
    F, parts = al.faces, al.parts
    if o.method == "paper" or o.refine:
        t = time.perf_counter()
        ref_views = reference.render_views(al.vertices, F, parts, cams, nearest=False)
        timings["render_reference"] = time.perf_counter() - t
        t = time.perf_counter()
        sub = divide.subject_part_maps(
            cams, masks, hmesh[0], hmesh[1], divide.label_points(hmesh[0], al.vertices, parts)
        )
        timings["divide_parts"] = time.perf_counter() - t
        t = time.perf_counter()
        rec.paper = paper_stage(
            al.vertices,
            F,
            parts,
            cams,
            masks,
            [v.part for v in ref_views],
            [v.depth for v in ref_views],
            sub,
            o.merge,
            o.smooth,
            o.refine,
            score=False,
        )
        timings["displace"] = time.perf_counter() - t
        rec.vertices, rec.joints = rec.paper.candidates[rec.paper.best], al.joints
    if o.method == "fit":
        t = time.perf_counter()
        box = (h.occupancy, h.grid.origin, h.grid.voxel_size)
        args = (cams, masks, rec.aligned_info, box, rec.reference, o.iterations, o.freeform)
        res, V, F, _, _ = fit_stage(*args, score=False)
        timings["fit_body"] = time.perf_counter() - t
        rec.fit, rec.fit_vertices, rec.vertices, rec.joints = res, V, V, res.joints
    rec.faces = F
    t = time.perf_counter()
    rec.colors, _ = color.vertex_colors(rec.vertices, F, cams, images, masks)
    timings["color"] = time.perf_counter() - t
    t = time.perf_counter()
    rec.glb = skinned_avatar(rec.vertices, F, rec.colors, rec.joints, rec.reference)
    timings["export"] = time.perf_counter() - t
    return rec
