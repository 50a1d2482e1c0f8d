"""Commands of the coloured, animatable avatar: colour, the skinned glTF, a re-posed rendering."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from avatar_steps import color, export, figures, io
from avatar_steps import runfolder as rf
from avatar_steps.cameras import turntable_cameras
from avatar_steps.dataset import Dataset
from avatar_steps.errors import InputError, require
from avatar_steps.pipeline import reference_of, skinned_avatar
from avatar_steps.render import MeshRenderer
from avatar_steps.steps import DEGREES, check_output, info


def cmd_color(args) -> None:
    """avatar.ply: the avatar's shape with a colour per vertex from the input images."""
    run = Path(args.run)
    check_output(run, [args.dataset])
    ds = Dataset(args.dataset)
    cams = rf.read_cameras(run)
    V, F, _, attrs = io.read_mesh(run / rf.AVATAR_SHAPE, field="avatar shape")
    masks = rf.read_masks(run, cams)
    images = [io.read_image(ds.image_path(c.id), (c.width, c.height)) for c in cams]
    t = time.perf_counter()
    rgb, seen = color.vertex_colors(V, F, cams, images, masks)
    elapsed = time.perf_counter() - t
    io.write_ply(run / rf.AVATAR, V, F, colors=rgb, vertex_attributes={**attrs, "colour_views": seen.astype(np.int32)})
    io.write_json(run / rf.COLOR_INFO, {"elapsed_s": elapsed, "coloured_share": float((seen > 0).mean())})
    info(f"coloured {len(V)} vertices from {len(cams)} views ({(seen > 0).mean():.1%} seen) in {elapsed * 1000:.0f} ms")


def cmd_export(args) -> None:
    """avatar.glb: the coloured avatar skinned to the HAnim skeleton (glTF 2.0, Y up, metres)."""
    run = Path(args.run)
    V, F, C, _ = io.read_mesh(run / rf.AVATAR, field="avatar")
    require(C is not None, run / rf.AVATAR, "colors", "per-vertex RGB (from the color stage)")
    start = io.read_json(run / rf.ALIGNED_INFO)
    joints = start["joints"]
    if (run / rf.SHAPE_INFO).is_file():  # the joints of the shape the avatar has (fit or paper)
        joints = io.read_json(run / rf.SHAPE_INFO).get("joints", joints)
    missing = [j for j in export.JOINT_ORDER if j not in joints]
    require(not missing, run / rf.ALIGNED_INFO, f"joints.{missing[0] if missing else ''}", "present")
    ref = reference_of(start)
    require(
        ref is None or len(ref.vertices) == len(V), run / rf.AVATAR, "vertices", "the aligned reference's vertex count"
    )
    av = skinned_avatar(V, F, C, joints, ref)
    require(av is not None, run / rf.AVATAR, "vertices", "as many vertices as the reference body")
    export.write_glb(run / rf.GLB, av)
    info(f"avatar.glb: {len(V)} vertices, {len(av.joint_names)} joints")


def cmd_animate(args) -> None:
    """Pose avatar.glb (both arms raised, the left knee bent) and render it beside its rest pose."""
    path = Path(args.glb)
    check_output(args.out, [path], kind="file")
    require(path.is_file(), path, "(file)", "an avatar.glb from the export stage")
    try:
        av, ibm, _ = export.read_glb(path)
    except Exception as e:
        raise InputError(path, "(file)", f"a skinned glTF binary written by the export stage ({e})") from None
    rot = {
        "l_shoulder": Rotation.from_euler("z", args.arms, degrees=True).as_matrix(),
        "r_shoulder": Rotation.from_euler("z", -args.arms, degrees=True).as_matrix(),
        "l_knee": Rotation.from_euler("x", args.knee, degrees=True).as_matrix(),
        "l_hip": Rotation.from_euler("x", -args.knee / 2, degrees=True).as_matrix(),
    }
    posed, _ = export.pose_vertices(av, ibm, rot)
    c = av.vertices.mean(0)
    cams = turntable_cameras([20, 80], 3.2, 1.0, float(c[1]), 256, 512, 560.0)
    cams = [type(k)(k.id, k.width, k.height, k.K, k.R, k.R @ np.array([-c[0], 0, -c[2]]) + k.t) for k in cams]
    imgs = []
    for V in (av.vertices, posed):
        r = MeshRenderer(V, av.faces, av.colors)
        imgs.append([r.render(k, ambient=0.7).rgb for k in cams])
        r.release()
    with io.atomic_path(args.out) as tmp:
        figures.side_by_side(
            [imgs[0][0], imgs[0][1]],
            [imgs[1][0], imgs[1][1]],
            ["front", "side"],
            tmp,
            title="avatar.glb at rest and re-posed",
            rows=("rest", "re-posed"),
        )
    moved = np.linalg.norm(posed - av.vertices, axis=1)
    info(f"animated {path}: vertices moved up to {moved.max():.2f} m; {args.out}")


def add_parser(sub) -> None:
    p = sub.add_parser("color", help="avatar.ply: per-vertex colour from the input images")
    p.add_argument("dataset")
    p.add_argument("run")
    p.set_defaults(func=cmd_color)

    p = sub.add_parser("export", help="avatar.glb: the skinned, coloured avatar (glTF 2.0)")
    p.add_argument("run")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("animate", help="re-pose avatar.glb (arms raised, a knee bent) and render it")
    p.add_argument("glb")
    p.add_argument("out")
    p.add_argument("--arms", type=DEGREES, default=80.0, help="degrees both arms are raised")
    p.add_argument("--knee", type=DEGREES, default=60.0, help="degrees the left knee is bent")
    p.set_defaults(func=cmd_animate)
