"""Synthetic datasets: a spec (``datasets_synthetic/NAME.yaml``) rendered into a dataset folder.

The subject is the Anny body, posed and dressed with a colour per body region,
optionally clothed in garments and hair as geometry (:mod:`avatar_steps.garments`),
lit by one directional light plus ambient, over a procedural background; the
plate of each view is the same background with its own sensor noise. All
randomness comes from the spec's seed, so a spec renders to the same bytes.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from avatar_steps import body as body_mod
from avatar_steps import garments as garments_mod
from avatar_steps import io
from avatar_steps import patterns as patterns_mod
from avatar_steps.cameras import Camera, turntable_cameras
from avatar_steps.errors import require
from avatar_steps.render import MeshRenderer

# Colour groups: a clothing key may name a group or a single body part.
CLOTHING_GROUPS = {
    "skin": ("head", "neck", "l_forearm", "r_forearm", "l_hand", "r_hand"),
    "top": ("torso", "l_upperarm", "r_upperarm"),
    "bottom": ("l_thigh", "r_thigh", "l_shin", "r_shin"),
    "shoes": ("l_foot", "r_foot"),
}
DEFAULT_CLOTHING = {"skin": [214, 170, 140], "top": [40, 90, 170], "bottom": [60, 60, 70], "shoes": [30, 25, 20]}
SHAPE_KEYS = ("gender", "age", "muscle", "weight", "height", "proportions")


@dataclass
class Spec:
    name: str
    seed: int
    shape: list
    pose: dict
    yaw_deg: float
    clothing: dict
    texture: float
    cameras: list
    background: dict
    noise_sigma: float
    light_dir: tuple
    ambient: float
    heldout: bool = False
    capture: dict | None = None  # captured-style rendering (see :func:`render_spec`)
    nominal: list | None = None  # the turntable's nominal cameras (what a user would measure)
    target_height_m: float = 0.85
    garments: list = field(default_factory=list)  # garments.parse_garments's, inside out
    patterns: list = field(default_factory=list)  # patterns.KINDS printed on the subject


def parse_spec(data: dict, path, heldout: bool = False) -> Spec:
    """Validate a spec (``workflow/schemas/synthetic.schema.yaml``) and fill defaults.

    ``heldout``: the cameras halfway between the spec's own (same ring, angles shifted by
    half a step, ids ``heldout_NN``), for views that no reconstruction saw; the subject,
    background and noise are the same, with a different noise draw.
    """
    io.validate(data, "synthetic.schema.yaml", path)
    subj = data.get("subject", {})
    shp = subj.get("shape", {})
    shape = [float(shp.get(k, 0.5)) for k in SHAPE_KEYS]
    names = set(body_mod.rig().names) if subj.get("pose") else set()
    for bone in subj.get("pose", {}):
        require(
            bone in names, path, f"subject.pose.{bone}", "a MakeHuman bone name of the Anny rig (e.g. upperarm01.L)"
        )
    clothing = dict(DEFAULT_CLOTHING)
    clothing.update(subj.get("clothing", {}))
    cam = data["cameras"]
    img = data["image"]
    if "angles_deg" in cam:
        angles = list(cam["angles_deg"])
    else:
        n = cam["count"]
        angles = [cam.get("start_deg", 0.0) + i * 360.0 / n for i in range(n)]
    pp = cam.get("principal_point")
    ids = None
    if heldout:
        a = sorted(a % 360 for a in angles)
        gaps = [((a[(i + 1) % len(a)] - a[i]) % 360) or 360 for i in range(len(a))]
        angles = [a[i] + gaps[i] / 2 for i in range(len(a))]
        ids = [f"heldout_{i:02d}" for i in range(len(angles))]
    cams = turntable_cameras(
        angles,
        cam["distance_m"],
        cam["height_m"],
        cam.get("target_height_m", 0.85),
        img["width"],
        img["height"],
        cam["focal_px"],
        principal_point=pp,
        ids=ids,
    )
    light = data.get("lighting", {})
    capture = data.get("capture")
    nominal = None
    if capture is not None:
        # The cameras are where the turntable's nominal numbers put them, give or take a
        # rough set-up: each true camera is jittered (seeded), and only the nominal numbers
        # reach dataset.yaml.
        nominal = cams
        jit = capture.get("jitter", {})
        jr = np.random.default_rng([int(data.get("seed", 0)), 2, 1 if heldout else 0])
        true_cams = []
        for a in angles:
            d = cam["distance_m"] + jr.normal(0, jit.get("distance_m", 0.0))
            h = cam["height_m"] + jr.normal(0, jit.get("height_m", 0.0))
            th = a + jr.normal(0, jit.get("angle_deg", 0.0))
            f = cam["focal_px"] * (1 + jr.normal(0, jit.get("focal", 0.0)))
            true_cams.append(
                turntable_cameras(
                    [th], d, h, cam.get("target_height_m", 0.85), img["width"], img["height"], f, principal_point=pp
                )[0]
            )
        cams = [type(c)(n.id, c.width, c.height, c.K, c.R, c.t) for c, n in zip(true_cams, nominal)]
    return Spec(
        name=data["name"] + ("_heldout" if heldout else ""),
        seed=int(data.get("seed", 0)),
        heldout=heldout,
        shape=shape,
        pose=dict(subj.get("pose", {})),
        yaw_deg=float(subj.get("yaw_deg", 0.0)),
        clothing=clothing,
        texture=float(subj.get("texture", 0.04)),
        cameras=cams,
        background=dict(data.get("background", {"kind": "gradient"})),
        noise_sigma=float(data.get("noise", {}).get("sigma", 1.5)),
        light_dir=tuple(light.get("direction", (0.3, 0.8, 0.5))),
        ambient=float(light.get("ambient", 0.35)),
        capture=capture,
        nominal=nominal,
        target_height_m=float(cam.get("target_height_m", 0.85)),
        garments=garments_mod.parse_garments(subj.get("garments", []), path),
        patterns=list(subj.get("patterns", [])),
    )


def vertex_colors(parts: np.ndarray, clothing: dict, texture: float, rng: np.random.Generator) -> np.ndarray:
    """Per-vertex RGB in 0..1 from the clothing colours, with a little seeded texture."""
    table = np.zeros((len(body_mod.PARTS), 3))
    for key, rgb in clothing.items():
        if key in CLOTHING_GROUPS:
            for part in CLOTHING_GROUPS[key]:
                table[body_mod.PARTS.index(part)] = rgb
    for key, rgb in clothing.items():  # single parts override their group
        if key in body_mod.PARTS:
            table[body_mod.PARTS.index(key)] = rgb
    c = table[parts] / 255.0
    c = c * (1.0 + texture * rng.standard_normal((len(parts), 1)))
    return np.clip(c, 0, 1)


def background_image(cam: Camera, bg: dict, rng: np.random.Generator) -> np.ndarray:
    """A procedural background (H, W, 3) float 0..1 for one view.

    ``uniform``: one colour; ``gradient``: top to bottom between two colours;
    ``texture``: smooth seeded noise between the two colours (a cluttered scene).
    """
    import cv2

    h, w = cam.height, cam.width
    c1 = np.asarray(bg.get("color", [90, 100, 110]), float) / 255.0
    c2 = np.asarray(bg.get("color2", [150, 155, 160]), float) / 255.0
    kind = bg.get("kind", "gradient")
    if kind == "uniform":
        return np.broadcast_to(c1, (h, w, 3)).copy()
    if kind == "gradient":
        a = np.linspace(0, 1, h)[:, None, None]
        return np.broadcast_to(c1 * (1 - a) + c2 * a, (h, w, 3)).copy()
    # texture: a few octaves of upsampled noise
    acc = np.zeros((h, w), np.float32)
    for octave, amp in ((8, 0.5), (24, 0.3), (64, 0.2)):
        small = rng.random((max(2, h * octave // max(h, w)), max(2, w * octave // max(h, w)))).astype(np.float32)
        acc += amp * cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)
    a = np.clip(acc, 0, 1)[..., None]
    out = c1 * (1 - a) + c2 * a
    if kind == "clutter":
        # A room: furniture-like boxes of random colours over the textured wall, a floor below.
        floor = int(h * rng.uniform(0.80, 0.86))
        out[floor:] = out[floor:] * 0.8 + 0.2 * np.asarray(bg.get("floor", [110, 100, 90]), float) / 255.0
        for _ in range(int(bg.get("objects", 9))):
            bw, bh = int(rng.uniform(0.08, 0.35) * w), int(rng.uniform(0.05, 0.3) * h)
            x0, y0 = int(rng.uniform(-0.1, 1.0) * w), int(rng.uniform(0.05, 0.9) * h)
            # Furniture: muted greys and browns around the wall's own tone.
            colour = np.clip(c1 * rng.uniform(0.55, 1.25) + rng.normal(0, 0.05, 3), 0, 1)
            out[max(0, y0) : max(0, y0 + bh), max(0, x0) : max(0, x0 + bw)] = colour
        out = cv2.GaussianBlur(out, (0, 0), 0.8)
    return out


@dataclass
class RenderedDataset:
    cameras: list
    images: list
    backgrounds: list
    masks: list
    body: body_mod.Body
    colors: np.ndarray
    clothed: garments_mod.Clothed | None = None  # the outer surface the cameras see, when clothed


def dress_body(spec: Spec, b: body_mod.Body, colors: np.ndarray):
    """The clothed outer surface of a spec's body, and the body and surface lifted so that the
    lowest point (the soles of shoes) stands on the floor. The garments' texture has its own
    seeded stream, so that garments leave every other draw of the spec as it was."""
    clothed = garments_mod.dress(b, spec.garments, colors, np.random.default_rng([spec.seed, 3]))
    lift = max(0.0, -float(clothed.vertices[:, 1].min()))
    if lift > 0:
        up = np.array([0.0, lift, 0.0])
        T = b.bone_transforms.copy()
        T[:, :3, 3] += up
        b = replace(b, vertices=b.vertices + up, joints={k: v + up for k, v in b.joints.items()}, bone_transforms=T)
        clothed = replace(clothed, vertices=clothed.vertices + up)
    return b, clothed


def render_spec(spec: Spec, progress: bool = False) -> RenderedDataset:
    """Render every view of a spec: images, plates and true silhouettes (pure; no files).

    ``progress``: a progress bar on stderr (the command line's, which lands in the rule's log).
    """
    rng = np.random.default_rng(spec.seed)
    b = body_mod.make_body(spec.shape, spec.pose, spec.yaw_deg)
    colors = vertex_colors(b.parts, spec.clothing, spec.texture, rng)
    clothed = None
    if spec.garments:
        b, clothed = dress_body(spec, b, colors)
    if spec.heldout:  # the same subject, its own noise
        rng = np.random.default_rng([spec.seed, 1])
    # What the cameras see: the body, or the clothed surface over it.
    seen = b if clothed is None else clothed
    r = MeshRenderer(seen.vertices, seen.faces, colors if clothed is None else clothed.colors, seen.parts)
    cap = spec.capture or {}
    shadow = None
    if cap.get("shadow", 0) > 0:
        # The body flattened onto the floor along the light: its soft shadow.
        L = np.asarray(spec.light_dir, float)
        L = L / np.linalg.norm(L)
        flat = seen.vertices - np.outer(seen.vertices[:, 1] / max(L[1], 0.2), L)
        flat[:, 1] = 0.001
        shadow = MeshRenderer(flat, seen.faces)
    images, plates, masks = [], [], []
    where = patterns_mod.anchors(seen.vertices, seen.parts) if spec.patterns else None
    views = spec.cameras
    if progress:
        import sys

        from tqdm import tqdm

        views = tqdm(spec.cameras, desc=f"render {spec.name}", unit="view", file=sys.stderr, mininterval=0.5)
    for cam in views:
        out = r.render(cam, light_dir=spec.light_dir, ambient=spec.ambient)
        bg = background_image(cam, spec.background, rng)
        fg = out.rgb.astype(np.float64) / 255.0
        if spec.patterns:
            fg = patterns_mod.apply(fg, out.depth, out.label, cam, spec.patterns, where)
        shot_bg = bg
        if shadow is not None:
            import cv2

            sm = shadow.render(cam, shade=False).mask.astype(np.float32)
            sm = cv2.GaussianBlur(sm, (0, 0), float(cap.get("shadow_blur_px", 5.0)))
            shot_bg = bg * (1 - float(cap["shadow"]) * sm[..., None])
        img = np.where(out.mask[..., None], fg, shot_bg)
        img = img * 255.0 + spec.noise_sigma * rng.standard_normal(img.shape)
        plate = bg * 255.0 * float(cap.get("exposure", 1.0)) + spec.noise_sigma * rng.standard_normal(bg.shape)
        images.append(np.clip(np.rint(img), 0, 255).astype(np.uint8))
        plates.append(np.clip(np.rint(plate), 0, 255).astype(np.uint8))
        masks.append(out.mask)
    r.release()
    if shadow is not None:
        shadow.release()
    return RenderedDataset(spec.cameras, images, plates, masks, b, colors, clothed)


def write_dataset(ds: RenderedDataset, spec: Spec, out: Path, spec_path=None) -> None:
    """Write a rendered dataset folder (docs/conventions.md), atomically as a whole."""
    out = Path(out)
    with io.atomic_path(out) as tmp:
        tmp.mkdir(parents=True)
        ids = [c.id for c in ds.cameras]
        import yaml

        captured = spec.capture is not None
        meta = {
            "name": spec.name,
            "kind": "captured" if captured else "synthetic",
            "views": ids,
            "notes": f"rendered by avatar_steps from {spec_path or 'a spec'} (seed {spec.seed})"
            + ("; captured-style: rough turntable numbers only, true cameras in gt/" if captured else ""),
        }
        if captured:
            meta["turntable"] = turntable_block(spec, ds)
        else:
            io.write_cameras(tmp / "cameras.json", ds.cameras)
        (tmp / "dataset.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
        quality = int(spec.capture.get("jpeg_quality", 0)) if captured else 0
        for c, img, plate, m in zip(ds.cameras, ds.images, ds.backgrounds, ds.masks):
            if quality:
                io.write_jpeg(tmp / "images" / f"{c.id}.jpg", img, quality)
                io.write_jpeg(tmp / "backgrounds" / f"{c.id}.jpg", plate, quality)
            else:
                io.write_png(tmp / "images" / f"{c.id}.png", img)
                io.write_png(tmp / "backgrounds" / f"{c.id}.png", plate)
            io.write_mask(tmp / "gt" / "masks" / f"{c.id}.png", m)
        body_rgb = np.rint(ds.colors * 255).astype(np.uint8)
        if ds.clothed is None:
            io.write_ply(tmp / "gt" / "mesh.ply", ds.body.vertices, ds.body.faces, colors=body_rgb)
            io.write_json(tmp / "gt" / "parts.json", {"parts": list(body_mod.PARTS), "labels": ds.body.parts})
        else:  # mesh.ply the clothed surface the cameras see, body.ply the body under it
            c = ds.clothed
            io.write_ply(tmp / "gt" / "mesh.ply", c.vertices, c.faces, colors=np.rint(c.colors * 255).astype(np.uint8))
            io.write_ply(tmp / "gt" / "body.ply", ds.body.vertices, ds.body.faces, colors=body_rgb)
            parts = {"parts": list(body_mod.PARTS), "labels": c.parts, "garments": c.names, "vertex_garment": c.garment}
            io.write_json(tmp / "gt" / "parts.json", parts)
        io.write_json(tmp / "gt" / "joints.json", {"joints": ds.body.joints})
        io.write_cameras(tmp / "gt" / "cameras.json", ds.cameras)


def turntable_block(spec: Spec, ds: RenderedDataset) -> dict:
    """What a turntable capture records (docs/conventions.md): nominal distance, camera height,
    the subject's measured height (to the centimetre) and the angles; the focal length only
    when the spec says it is known."""
    n = spec.nominal
    c0 = n[0]
    centre = c0.center
    head = ds.body.vertices[ds.body.parts == body_mod.PARTS.index("head")]
    block = {
        "distance_m": round(float(np.hypot(centre[0], centre[2])), 3),
        "camera_height_m": round(float(centre[1]), 3),
        "subject_height_m": round(float(head[:, 1].max()), 2),
        "angles_deg": [round(float(np.degrees(np.arctan2(c.center[0], c.center[2]))) % 360, 3) for c in n],
        "image_size": [int(c0.width), int(c0.height)],
    }
    if spec.capture.get("report_focal", False):
        block["focal_px"] = float(c0.K[0, 0])
    return block
