"""Commands of the coloured, animatable avatar: colour, the skinned glTF, a re-posed rendering."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from avatar_steps import color, export, figures, io, texture
from avatar_steps import runfolder as rf
from avatar_steps.cameras import turntable_cameras
from avatar_steps.dataset import Dataset
from avatar_steps.errors import InputError, require
from avatar_steps.pipeline import reference_of, skinned_avatar
from avatar_steps.render import MeshRenderer
from avatar_steps.steps import DEGREES, check_output, info


def TEXTURE_SIZE(text: str) -> int:
    """A texture side: 0 (none) or a power of two from 256 to 8192 (mipmaps all the way down)."""
    import argparse

    try:
        n = int(text)
    except ValueError:
        n = -1
    if n != 0 and not (256 <= n <= 8192 and n & (n - 1) == 0):
        raise argparse.ArgumentTypeError(f"0 or a power of two from 256 to 8192 (got {text})")
    return n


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
    col_info = {"elapsed_s": elapsed, "coloured_share": float((seen > 0).mean())}
    if args.texture_size:
        atlas, baked, t_atlas, t_bake = texture.texture_avatar(V, F, cams, images, masks, rgb, args.texture_size)
        rf.write_texture(run, atlas, baked.texture)
        col_info["texture"] = {
            "size": args.texture_size,
            "atlas_s": t_atlas,
            "bake_s": t_bake,
            "seen_share": baked.seen,
            "chart_share": baked.chart,
            "seam_vertices": len(atlas.vertex) - len(V),
        }
        info(
            f"texture {args.texture_size}^2: {baked.seen:.1%} of its texels seen; atlas {t_atlas:.1f} s, bake {t_bake:.1f} s"
        )
    else:
        for name in (rf.TEXTURE, rf.ATLAS):  # an earlier run's texture would not match this avatar
            (run / name).unlink(missing_ok=True)
    io.write_ply(run / rf.AVATAR, V, F, colors=rgb, vertex_attributes={**attrs, "colour_views": seen.astype(np.int32)})
    io.write_json(run / rf.COLOR_INFO, col_info)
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
        ref is None or len(ref.vertices) <= len(V),
        run / rf.AVATAR,
        "vertices",
        "the aligned reference's vertices (then a skirt layer's)",
    )
    av = skinned_avatar(V, F, C, joints, ref)
    require(av is not None, run / rf.AVATAR, "vertices", "as many vertices as the reference body")
    av.atlas, av.texture = rf.read_texture(run, len(V), len(F))
    export.write_glb(run / rf.GLB, av)
    if av.texture is not None:
        export.write_obj(run / rf.OBJ, V, F, av.atlas, rf.TEXTURE)
    else:
        for name in (rf.OBJ, rf.MTL):
            (run / name).unlink(missing_ok=True)
    what = f"a {av.texture.shape[0]}^2 texture, avatar.obj" if av.texture is not None else "vertex colours"
    info(f"avatar.glb: {len(V)} vertices, {len(av.joint_names)} joints, {what}")


def cmd_animate(args) -> None:
    """Pose avatar.glb (both arms raised, the left knee bent) and render it beside its rest pose."""
    path = Path(args.glb)
    check_output(args.out, [path], kind="file")
    require(path.is_file(), path, "(file)", "an avatar.glb from the export stage")
    try:
        av, ibm, _ = export.read_glb(path)
    except Exception as e:
        raise InputError(path, "(file)", f"a skinned glTF binary written by the export stage ({e})") from None
    from scipy.spatial.transform import Rotation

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
    p.add_argument(
        "--texture-size",
        type=TEXTURE_SIZE,
        default=texture.DEFAULT_SIZE,
        help=f"texels a side of the baked texture (0: none, vertex colours only; default {texture.DEFAULT_SIZE})",
    )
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
