"""A population of synthetic subjects drawn from a seed (``datasets_synthetic/population.yaml``).

Each member is a synthetic spec (``workflow/schemas/synthetic.schema.yaml``): the population's
``base`` with its phenotype, pose, facing, clothing colours, garments and cameras drawn from the
``ranges`` and ``outfits`` blocks, from the member's own random streams. The members are split
once by the spec's ``split`` rule into a **calibration** half (thresholds may be set on it) and
an **evaluation** half (only reported): :func:`member_split`.

Pose draws (degrees; rotation vectors in world axes, Y up, the body facing +Z, as
:func:`avatar_steps.body.pose_body` takes them): each upper arm out (+) or in (-) from the rest
A-pose, each elbow bent in the frontal plane or forwards, hands on the hips with a probability,
the legs apart, one leg swung forwards or backwards with its knee bent, the torso turned about
the spine and leant in any direction, any facing. Cameras: the ring's azimuths jittered, its
height, focal length and image size drawn, its distance scaled so that the subject fills the
frame as in ``base``.
"""

from __future__ import annotations

import numpy as np

from avatar_steps import io
from avatar_steps.errors import require
from avatar_steps.synthetic import DEFAULT_CLOTHING

# Hands on the hips: the upper arm a little out, the forearm turned in and back so that the
# wrist rests on the side of the waist (solved on the reference body, shape 0.5).
HANDS_ON_HIPS = {"upperarm01": (0.0, 0.0, 18.5), "lowerarm01": (60.0, 0.0, -99.0)}
SPLITS = ("calibration", "evaluation")


def member_split(data: dict, member: int) -> str:
    """``calibration`` or ``evaluation``: the population's ``split`` rule applied to ``member``
    (``parity``: even members calibrate, odd ones evaluate; ``none``: every member evaluates)."""
    rule = data["population"].get("split", "parity")
    if rule == "none":
        return "evaluation"
    return SPLITS[member % 2]


def population_member(data: dict, member: int, path) -> dict:
    """The spec of subject ``member`` of a population spec (``population:`` block), drawn from
    the population's seed: each range [lo, hi] uniformly, clothing colours per channel. The
    population block is validated first (``workflow/schemas/population.schema.yaml``)."""
    io.validate(data, "population.schema.yaml", path)
    pop = data["population"]
    n = int(pop.get("count", 1))
    require(0 <= member < n, path, "population.count", f"a member from 0 to {n - 1} (got {member})")
    seed = int(pop.get("seed", 0))
    rng = np.random.default_rng([seed, member])
    R = pop.get("ranges", {})
    spec = {k: (dict(v) if isinstance(v, dict) else v) for k, v in pop.get("base", {}).items()}
    spec["name"] = f"{pop.get('name', 'pop')}_{member:02d}"
    spec["seed"] = seed * 1000 + member
    spec["description"] = f"member {member} of population {pop.get('name', 'pop')} ({member_split(data, member)})"
    subj = dict(spec.get("subject", {}))

    def draw(r):
        return float(rng.uniform(r[0], r[1]))

    subj["shape"] = {k: draw(v) for k, v in R.get("shape", {}).items()}
    subj["pose"] = draw_pose(R, np.random.default_rng([seed, member, 3]))
    subj["yaw_deg"] = draw(R.get("yaw_deg", [0, 0]))
    subj["clothing"] = {k: [float(rng.uniform(lo, hi)) for lo, hi in zip(*v)] for k, v in R.get("clothing", {}).items()}
    outfit = draw_outfit(pop.get("outfits"), np.random.default_rng([seed, member, 7]))
    if outfit:  # the body beneath shows where no garment covers it: skin, but for painted shoes
        skin = subj["clothing"].get("skin", DEFAULT_CLOTHING["skin"])
        subj["clothing"] = {**subj["clothing"], "top": list(skin), "bottom": list(skin)}
        subj["garments"] = outfit
    spec["subject"] = subj
    if "cameras" in R or "image" in R:
        spec["cameras"], spec["image"] = draw_cameras(
            dict(spec["cameras"]), dict(spec["image"]), R, np.random.default_rng([seed, member, 5])
        )
    return spec


def draw_pose(R: dict, rng: np.random.Generator) -> dict:
    """A member's pose (bone -> rotation vector, degrees, world axes) from the ``ranges`` block."""

    def draw(key):
        r = R.get(key, [0, 0])
        return float(rng.uniform(r[0], r[1]))

    pose = {}
    mirror = {"L": np.array([1.0, 1.0, 1.0]), "R": np.array([1.0, -1.0, -1.0])}  # left to right: y, z flip
    on_hips = rng.random() < float(R.get("hands_on_hips", 0.0))
    for s in ("L", "R"):
        if on_hips:
            for bone, rv in HANDS_ON_HIPS.items():
                pose[f"{bone}.{s}"] = (np.asarray(rv) * mirror[s]).tolist()
            continue
        arm, elbow = draw("arm_abduction_deg"), draw("elbow_deg")
        pose[f"upperarm01.{s}"] = (np.array([0.0, 0.0, arm]) * mirror[s]).tolist()
        forwards = rng.random() < float(R.get("elbow_forward", 0.0))
        # Forwards: the forearm turns about the body's left axis; else in the frontal plane, out.
        rv = np.array([-elbow, 0.0, 0.0]) if forwards else np.array([0.0, 0.0, elbow])
        pose[f"lowerarm01.{s}"] = (rv * mirror[s]).tolist()
    leg = draw("leg_abduction_deg")
    swing, knee = draw("leg_swing_deg"), draw("knee_deg")
    side = "L" if rng.random() < 0.5 else "R"  # the leg that swings and bends
    for s in ("L", "R"):
        rv = np.array([-swing if s == side else 0.0, 0.0, leg])  # -X: the thigh forwards
        pose[f"upperleg01.{s}"] = (rv * mirror[s]).tolist()
        if s == side and knee:
            pose[f"lowerleg01.{s}"] = [knee, 0.0, 0.0]  # +X: the shin backwards
    turn, lean = draw("torso_turn_deg"), draw("torso_lean_deg")
    if turn or lean:
        phi = float(rng.uniform(0.0, 2.0 * np.pi))  # the lean's direction: forwards, sideways, back
        rv = np.array([lean * np.cos(phi), turn, lean * np.sin(phi)]) / 2.0  # shared by two spine bones
        pose["spine02"] = rv.tolist()
        pose["spine03"] = rv.tolist()
    return {k: [round(float(x), 4) for x in v] for k, v in pose.items()}


def draw_cameras(cams: dict, image: dict, R: dict, rng: np.random.Generator):
    """The ring of cameras and the image size of a member: ``ranges.cameras`` (azimuth jitter,
    height, focal length) and ``ranges.image`` (sizes to choose from). The distance is scaled
    with the focal length and the image height so that the subject fills the frame as in base."""
    C = R.get("cameras", {})
    f0, h0 = float(cams["focal_px"]), float(image["height"])
    if "sizes" in R.get("image", {}):
        sizes = R["image"]["sizes"]
        image["width"], image["height"] = (int(x) for x in sizes[int(rng.integers(len(sizes)))])
    if "focal_px" in C:
        cams["focal_px"] = float(rng.uniform(*C["focal_px"]))
    if "height_m" in C:
        cams["height_m"] = float(rng.uniform(*C["height_m"]))
    cams["distance_m"] = float(cams["distance_m"]) * (cams["focal_px"] / f0) * (h0 / image["height"])
    jitter = float(C.get("azimuth_jitter_deg", 0.0))
    if jitter and "count" in cams:
        n, a0 = int(cams.pop("count")), float(cams.pop("start_deg", 0.0))
        cams["angles_deg"] = [round(a0 + 360.0 * i / n + float(rng.uniform(-jitter, jitter)), 3) for i in range(n)]
    return cams, image


def draw_outfit(outfits: dict | None, rng: np.random.Generator) -> list:
    """A member's garments from a population's ``outfits`` block, drawn from the member's own
    stream: with probability ``clothed`` one of the ``choices`` (uniformly), each of its garments
    with its ``probability`` (1 by default); in a garment, a [lo, hi] pair is drawn uniformly, a
    pair of colours as one point on the line between them, a list of words is a choice, a mapping
    item by item. A clothed member's body is painted skin where no garment covers it."""
    if not outfits or not outfits.get("choices") or rng.random() >= float(outfits.get("clothed", 0.5)):
        return []
    choice = outfits["choices"][int(rng.integers(len(outfits["choices"])))]
    out = []
    for g in choice:
        if rng.random() < float(g.get("probability", 1.0)):
            out.append({k: _draw(v, rng) for k, v in g.items() if k != "probability"})
    return out


def _draw(v, rng: np.random.Generator):
    if isinstance(v, dict):
        return {k: _draw(x, rng) for k, x in v.items()}
    if isinstance(v, list) and len(v) == 2 and all(isinstance(x, list) for x in v):
        t = float(rng.random())  # a colour between the two: one share for the three channels
        return [float(lo + t * (hi - lo)) for lo, hi in zip(*v)]
    if isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v):
        return float(rng.uniform(v[0], v[1]))
    if isinstance(v, list) and v and all(isinstance(x, str) for x in v):
        return v[int(rng.integers(len(v)))]
    return v
