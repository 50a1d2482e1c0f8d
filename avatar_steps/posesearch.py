"""Beyond the paper: the pose found by the body model where the geometric skeleton cannot read the hull.

The geometric skeleton (:mod:`avatar_steps.skeleton`, paper section 3.1) reads limbs from the
hull's slices: two legs that split at a crotch, arms that stand clear of the torso. A dress or a
skirt joins the legs, a coat hides the crotch, arms held against the torso merge with it. There
the body model itself is posed from several starting hypotheses and fitted to every silhouette by
the fit method's robust least squares (:func:`avatar_steps.fit.fit_body`); the hypothesis with the
lowest robust cost wins. Left and right come out of the fit, against the silhouettes of the
labelled model, never from the order in which blobs were found.

The hypotheses (:mod:`avatar_steps.posestarts`): the facing from the hull's horizontal principal
axes at chest height (the shoulders' line runs left-right, so the body faces along one of the two
perpendiculars) and every eighth of a turn from it, both arms down or held out, scaled to the
hull's height and stood on its floor at its centre; the geometric skeleton, where it was found,
is one more. Each gets a short fit on views at half size. The best start of each of the two
leading facings is then refined alike (:func:`refine_arms`): one arm put elsewhere (down, level,
on the hip, its forearm bent forwards or up), the best kept, then the other arm likewise, since
people hold each arm its own way; then fitted on at full size; the lowest robust cost wins, and
its arms are refined once more from where its full-size fit ended (it may be a twin, whose arms
were refined facing the other way), each arm then also scanned over a grid of poses scored as they
stand (:func:`avatar_steps.fit.robust_costs`), the best of them fitted beside the alternatives.

Frames: world metres, +Y up, the subject standing on the hull's lowest voxels.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from avatar_steps import body as body_mod
from avatar_steps import facing, fit, mapping, posestarts, workers
from avatar_steps.posestarts import Hypothesis, aligned_start, arm_alternatives, hypotheses, state, twin
from avatar_steps.skeleton import LIMBS, Skeleton

SEARCH_ITERATIONS = 4  # Levenberg-Marquardt iterations per hypothesis
FINAL_ITERATIONS = 6  # for the finalists, from where their short fits ended
SEARCH_TOL = 3e-2  # a fit of the search ends at a gain under 3 % (the fit method's own rule: 1 %)
SIDE_ITERATIONS = 0  # the sides check compares the two poses as they stand
REFINE_ITERATIONS = 12  # an accepted skeleton's body model fit (:func:`refined`), on the small views
# The hypotheses are told apart on views of this scale (a quarter of the pixels: the distance
# transforms and outlines cost a quarter); the winner is fitted on at full size.
SEARCH_SCALE = 0.5
MIN_SEARCH_SIDE = 100  # pixels: views are not scaled below this on their shorter side
SCAN_KEEP = 2  # the winner's arm scan: its poses fitted briefly, per arm, those of the lowest cost as they stand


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


def finalists(ranked: list, facings: list) -> list:
    """The best hypothesis of each of the two leading facings. A hypothesis faces where its fit
    turned the body (the skeleton's start too), to the nearest of ``facings`` (yaws, degrees)."""
    best = {}
    for h in ranked:
        y = facing.fitted_yaw(h.result.joints)
        best.setdefault(min(facings, key=lambda f: facing.angle(y, f)), h)
    return sorted(best.values(), key=lambda h: h.cost)[:2]


def _fit(h: Hypothesis, cameras, masks, fields, iterations: int, scale_prior: float | None = None):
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
        min_ratio=0.0,  # the search's short fits end at their first small gain (set on the calibration half)
        scale_prior=scale_prior,
    )
    return res if np.all(np.isfinite(res.vertices)) and np.isfinite(res.cost[-1]) else None


# The views of the short fits and of the final ones, each (cameras, masks, fields): set before
# the workers fork, which read them from there.
_VIEWS: dict = {}


def _short_fit(start: dict):
    """The short fit of one start on the small views (a worker's task): fit.FitResult or None."""
    return _fit(Hypothesis("", start), *_VIEWS["short"], SEARCH_ITERATIONS)


def _final_fit(start: dict):
    """A finalist's fit at full size from where its short fit ended (a worker's task)."""
    return _fit(Hypothesis("", start), *_VIEWS["final"], FINAL_ITERATIONS)


def _scan_costs(task):
    """The robust costs on the small views of one start with each of several body poses (a worker's task)."""
    start, poses = task
    cams, masks, fields = _VIEWS["short"]
    return fit.robust_costs(cams, masks, fields, start, poses)


def refine_arms(leads: list, shorts, scan=None) -> tuple[list, list]:
    """Each of ``leads`` with its arms put elsewhere where that lowers the short fit's robust
    cost: each of :func:`avatar_steps.posestarts.arm_alternatives` is fitted by ``shorts`` (a
    callable that fits hypotheses and says for each whether it gave a finite body) and the best
    kept, then the other arm's alternatives are tried from it. One arm at a time: the first round
    turned both arms alike, and a short fit moves one arm's local minimum, not two. The leads are
    refined side by side, each on its own (one call of ``shorts`` a round, for the workers).
    ``scan(h, done)``: more starts for each round, where given (:func:`search_pose`'s arm scan).
    Returns the refined leads and, for each, every start it tried."""
    best, done = list(leads), [""] * len(leads)
    tried = [[] for _ in leads]
    going = list(range(len(leads)))
    while going:
        alts = {i: arm_alternatives(best[i], done[i]) + (scan(best[i], done[i]) if scan else []) for i in going}
        ok = iter(shorts([h for i in going for h in alts[i]]))
        for i in list(going):
            tried[i] += alts[i]
            group = [best[i]] + [h for h in alts[i] if next(ok)]
            pick = min(group, key=lambda g: g.cost)
            if pick is best[i]:
                going.remove(i)
                continue
            best[i], done[i] = pick, done[i] + pick.arms
            if len(done[i]) >= 2:
                going.remove(i)
    return best, tried


def search_pose(cameras, masks, occupancy, origin, voxel_size: float, start: dict | None = None) -> PoseSearch:
    """The pose of the body model that best explains the silhouettes, from :func:`hypotheses`.

    Parameters
    ----------
    cameras, masks : the views; masks (H, W) bool.
    occupancy, origin, voxel_size : the main body's visual hull (X, Y, Z) bool and its grid.
    start : the geometric skeleton's aligned reference (``aligned.json``'s fields), or None.

    Every hypothesis gets :data:`SEARCH_ITERATIONS` of the robust fit on views at
    :data:`SEARCH_SCALE`; the best of the two leading facings (:func:`finalists`) and each one's
    :func:`twin` are refined and fitted on for :data:`FINAL_ITERATIONS` at full size; the lowest cost there, times one plus the share of
    its feet outside the silhouettes (:func:`avatar_steps.facing.feet_outside`), wins; its arms
    are refined again from its full-size fit (:func:`refine_arms`), the refined body winning where
    its full-size cost is lower. Raises ValueError when no hypothesis gives a finite body (cameras
    that do not look at the hull).

    The short fits of a round run in :func:`avatar_steps.workers.worker_count` processes, every
    fit in one BLAS thread: the same result for any number of workers.
    """
    from threadpoolctl import threadpool_limits

    t = time.perf_counter()
    small_cams, small_masks = scaled_views(cameras, masks)
    _VIEWS["short"] = (small_cams, small_masks, mapping.silhouette_fields(small_masks))
    _VIEWS["final"] = (cameras, masks, mapping.silhouette_fields(masks))
    try:
        with threadpool_limits(1), workers.Fits(workers.worker_count()) as pool:

            def shorts(hs: list) -> list:
                """The short fits of ``hs`` on the small views; whether each gave a finite body."""
                results = pool.map(_short_fit, [h.start for h in hs])
                for h, res in zip(hs, results):
                    if res is not None:
                        h.cost, h.rms_px, h.result = float(res.cost[-1]), float(res.rms_px), res
                return [res is not None for res in results]

            def scan(h: Hypothesis, done: str) -> list:
                """Each arm not in ``done`` put at every pose of :data:`~avatar_steps.posestarts.ARM_GRID`
                and scored as it stands on the small views: the :data:`SCAN_KEEP` lowest, as starts.
                A short fit moves an arm within its basin; the grid looks in all the others."""
                sides = [s for s in "LR" if s not in done]
                starts = {s: [posestarts.arm_start(h, k, s) for k in posestarts.ARM_GRID] for s in sides}
                tasks = [(state(h.result), [a.start["body_pose"] for a in starts[s]]) for s in sides]
                costs = pool.map(_scan_costs, tasks)
                return [starts[s][i] for s, c in zip(sides, costs) for i in np.argsort(c, kind="stable")[:SCAN_KEEP]]

            def fulls(hs: list) -> list:
                """The full-size fits of ``hs`` from where their short fits ended (None: not finite)."""
                return pool.map(_final_fit, [state(h.result) for h in hs])

            ps = _search(occupancy, origin, voxel_size, start, shorts, fulls, scan)
    finally:
        _VIEWS.clear()
    ps.elapsed_s = time.perf_counter() - t
    return ps


def _search(occupancy, origin, voxel_size, start, shorts, fulls, scan=None) -> PoseSearch:
    """:func:`search_pose`'s rounds, with ``shorts`` and ``fulls`` its short and full-size fits and
    ``scan`` its arm scan."""
    from avatar_steps import reference  # silhouettes: the renderer, only where a search runs

    cameras, masks, fields = _VIEWS["final"]
    frame = facing.hull_frame(occupancy, origin, voxel_size)
    tried = hypotheses(occupancy, origin, voxel_size, start, frame)
    shorts(tried)
    ranked = sorted((h for h in tried if h.result is not None), key=lambda h: h.cost)
    if not ranked:
        raise ValueError("no posed body model gives a finite projection in every view")
    # The two leading facings, each refined alike: its arms put elsewhere (refine_arms), then
    # fitted on at full size; and each one's twin facing the other way. Refining only the
    # leader would hand it the win: a short fit can rank a body facing backwards first; and
    # the second's twin too (fresh members at 4 views were won by a second finalist facing
    # backwards whose twin was never fitted).
    facings = [h.yaw for h in tried if h.yaw is not None]

    def final(hs) -> list:
        """The full-size fits of ``hs``: for each, (its cost raised by its feet outside, it, the
        fit), or None where the fit is not finite."""
        out = []
        for h, f in zip(hs, fulls(hs)):
            if f is not None:
                h.final_cost, h.feet_outside = float(f.cost[-1]), facing.feet_outside(f.vertices, cameras, fields)
                h.implausible = facing.implausible(f.joints, f.vertices)
            out.append(None if f is None else (h.final_cost * (1.0 + h.feet_outside), h, f))
        return out

    def turned(pairs, before=lambda i: None) -> list:
        """For each (hypothesis, limbs), its twin (:func:`twin`) where no start of that name was
        tried, short-fitted then fitted at full size: its :func:`final` entry, or None. The names
        are checked in order, ``before(i)`` called first (what the i-th adds to ``tried``)."""
        tws = []
        for i, (h, limbs) in enumerate(pairs):
            before(i)
            tw = twin(h, frame[0], limbs)
            new = tw.name not in {t.name for t in tried}
            tried.extend([tw] if new else [])
            tws.append(tw if new else None)
        ok = iter(shorts([tw for tw in tws if tw is not None]))
        fitted = [tw if tw is not None and next(ok) else None for tw in tws]
        done = iter(final([tw for tw in fitted if tw is not None]))
        return [next(done) if tw is not None else None for tw in fitted]

    # Each finalist refined, fitted at full size, then its twin; the finalists side by side, in
    # the order of one after the other (tried, finals), so that any number of workers agrees.
    leads, alternatives = refine_arms(finalists(ranked, facings), shorts)
    lead_fits = final(leads)
    twin_fits = turned([(h, ("arms", "legs")) for h in leads], lambda i: tried.extend(alternatives[i]))
    finals = [c for pair in zip(lead_fits, twin_fits) for c in pair if c is not None]
    # A finalist no person could stand as (facing.implausible) gets the starts that would mend
    # it: its arms' or its legs' sides exchanged where its torso turned half a turn between them,
    # its twin where a knee or a foot points backwards; the winner is a plausible body wherever
    # one was fitted (silhouettes alone cannot tell a body from its twin at few views).
    mend = []
    for _, h, _ in finals:
        if any(x.startswith("torso") for x in h.implausible):
            mend += [(h, ("arms",)), (h, ("legs",))]
        elif h.implausible:
            mend.append((h, ("arms", "legs")))
    finals += [c for c in turned(mend) if c is not None]
    if not finals:
        raise ValueError("no posed body model gives a finite projection in every view")
    plausible = [c for c in finals if not c[1].implausible]
    score, best, fitted = min(plausible or finals, key=lambda c: c[0])
    # The winner's arms put elsewhere once more, from its full-size fit: a twin or a mended start
    # carries the arms of the body it was turned from, refined while that one faced the other way
    # (on the calibration half at 4 views this took the MPJPE's p90 from 8.0 to 5.5 cm).
    again = Hypothesis(best.name, state(fitted))
    if shorts([again])[0]:
        (arms,), more = refine_arms([again], shorts, scan)
        tried.extend(more[0])
        got = final([arms])[0] if arms is not again else None
        if got is not None and not arms.implausible and got[0] < score:
            score, best, fitted = got
    winner = best.name
    sil = reference.silhouettes(fitted.vertices, body_mod.rig().faces, cameras)
    iou = float(np.mean([reference.silhouette_iou(a, m) for a, m in zip(sil, masks)]))
    inside = float(np.mean([(a & m).sum() / max(a.sum(), 1) for a, m in zip(sil, masks)]))
    J = fitted.joints
    fwd = facing.pelvis_forward(J)
    y0 = frame[0]
    return PoseSearch(
        {k: np.asarray(v, float) for k, v in J.items()},
        fwd,
        float(J["head_top"][1] - y0),
        fitted,
        winner,
        [
            {
                "name": h.name,
                "cost": h.cost,
                "rms_px": h.rms_px,
                "final_cost": h.final_cost,
                "feet_outside": h.feet_outside,
                "implausible": h.implausible,
            }
            for h in tried
        ],
        iou,
        inside,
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


def checked_skeleton(sk: Skeleton, cams, masks, occ, grid) -> Skeleton:
    """The geometric skeleton checked against the silhouettes.

    The reference aligned to it gives its mean silhouette IoU (``sk.agreement``). Above
    :data:`VERIFY_IOU`, its sides are confirmed: the body model posed by the skeleton and by its
    mirror image (left and right exchanged, so facing the other way) get a short fit each, and
    the lower robust cost, raised by the share of the feet outside (:func:`avatar_steps.facing.feet_outside`), must
    be the skeleton's (``sk.sides``); its joints are then moved to the body model's, fitted from
    them for :data:`REFINE_ITERATIONS` (:func:`refined`). Under the IoU (a limb misread)
    or where the mirror fits better, the pose search runs with the aligned skeleton as one of its
    hypotheses; the lowest robust cost wins (the skeleton's, refined by its fit, or the search's)."""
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
            _fit(Hypothesis(n, aligned_start(ref, a)), small_cams, small_masks, fields, SIDE_ITERATIONS)
            for n, a in (("as read", al), ("mirrored", reference.align(ref, facing.mirrored(joints), sk.height)))
        ]
        # The same rule as the search's final: the robust cost, raised by the feet outside.
        cost = [
            float(f.cost[-1]) * (1.0 + facing.feet_outside(f.vertices, small_cams, fields))
            if f is not None
            else float("inf")
            for f in fits
        ]
        # A skeleton whose arms or legs are read the wrong way round is searched, whatever its cost.
        odd = facing.implausible(fits[0].joints, fits[0].vertices) if fits[0] is not None else []
        sk.sides = {"as_read": cost[0], "mirrored": cost[1], "implausible": odd}
        if cost[0] <= cost[1] and not odd:
            # No scale prior: the aligned reference's scale is the height's over the neutral body's, not
            # near 1, and its short fit moves joints, not the phenotype (wolf's MPJPE 3.0 to 3.7 mm with it).
            f = _fit(
                Hypothesis("as read", aligned_start(ref, al)), small_cams, small_masks, fields, REFINE_ITERATIONS, 0.0
            )
            if f is None or facing.implausible(f.joints, f.vertices):
                sk.aligned = (ref, al)  # the neutral reference aligned to these joints: what align_stage makes
                return sk
            return refined(sk, f.joints, ref)
    try:
        ps = search_pose(cams, masks, occ, grid.origin, grid.voxel_size, start=aligned_start(ref, al))
    except ValueError:
        return sk
    if ps.winner == "skeleton":
        sk.search = ps.summary()
        return refined(sk, ps.joints, ref)
    out = as_skeleton(ps)
    out.agreement, out.sides = sk.agreement, sk.sides
    return out


def refined(sk: Skeleton, fitted: dict, ref) -> Skeleton:
    """``sk`` with each joint moved to the body model's fitted from it (``fitted``, HAnim joints):
    the slices place a joint within a few centimetres (an elbow's bend, a shoulder under a
    sleeve), the posed body to under one on the calibration half. The slices' joints stay in
    ``sk.read``; ``sk.source`` is ``"refined"``, ``sk.aligned`` the reference aligned to the
    new joints (what :func:`avatar_steps.pipeline.align_stage` makes of them)."""
    from avatar_steps import reference, skeleton

    sk.read = dict(sk.joints)
    moved = {k: np.asarray(fitted[k], float) for k in sk.joints if k in fitted}
    # A tip the model has no joint for moves with its limb's end: the foot and the hand keep their direction.
    for k, v in sk.read.items():
        end = k.replace("toe_tip", "ankle").replace("hand_tip", "wrist")
        moved.setdefault(k, v + moved[end] - sk.read[end] if end in moved else v)
    sk.joints = {k: moved[k] for k in sk.read}
    sk.source = "refined"
    sk.aligned = (ref, reference.align(ref, skeleton.skeleton_to_json(sk)["joints"], sk.height))
    return sk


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
