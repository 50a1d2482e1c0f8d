"""The paper's GPU plane sweep through moderngl: ``carve_gl`` and its shader program.

moderngl is imported inside ``carve_gl`` only (start-up time matters).
"""

from __future__ import annotations

import numpy as np

from avatar_steps.cameras import Camera
from avatar_steps.hull.grid import Grid, undistorted
from avatar_steps.render import context

# ---------------------------------------------------------------- GPU backend
_GL_VS = """
#version 330
uniform ivec2 tile;      // plane size in pixels: (nz, nx)
uniform int tiles_per_row;
in vec2 in_corner;       // 0..1 quad corner
flat out int v_plane;
void main() {
    int p = gl_InstanceID;
    v_plane = p;
    vec2 off = vec2(p % tiles_per_row, p / tiles_per_row) * vec2(tile);
    vec2 px = off + in_corner * vec2(tile);
    gl_Position = vec4(px / vec2(textureSize_atlas()) * 2.0 - 1.0, 0.0, 1.0);
}
"""


def _gl_program(ctx, atlas_size):
    vs = _GL_VS.replace("textureSize_atlas()", f"ivec2({atlas_size[0]}, {atlas_size[1]})")
    fs = """
#version 330
uniform sampler2D mask;      // the silhouette, R8, row 0 = image row 0
uniform mat4 P;              // rows 0..2: K [R|t]
uniform ivec2 tile;
uniform int tiles_per_row;
uniform vec3 origin;
uniform float vs;
uniform ivec2 image_size;
flat in int v_plane;
out vec4 out_count;
void main() {
    ivec2 off = ivec2(v_plane % tiles_per_row, v_plane / tiles_per_row) * tile;
    vec2 ab = gl_FragCoord.xy - vec2(off);          // (a + 0.5, b + 0.5): a = z index, b = x index
    vec4 X = vec4(origin.x + ab.y * vs, origin.y + (float(v_plane) + 0.5) * vs, origin.z + ab.x * vs, 1.0);
    vec4 h = P * X;
    if (h.z <= 0.0) discard;
    ivec2 uv = ivec2(floor(h.xy / h.z + 0.5));
    if (uv.x < 0 || uv.y < 0 || uv.x >= image_size.x || uv.y >= image_size.y) discard;
    if (texelFetch(mask, uv, 0).r < 0.5) discard;
    out_count = vec4(1.0 / 255.0);                 // additive blending: the stencil count
}
"""
    return ctx.program(vertex_shader=vs, fragment_shader=fs)


def carve_gl(cameras: list[Camera], masks: list[np.ndarray], grid: Grid) -> np.ndarray:
    """The paper's GPU plane sweep through moderngl: per-view count by additive blending.

    Every carving plane is a tile of one atlas framebuffer; each view is drawn
    once over all planes (instancing), each fragment a voxel centre that
    samples the view's silhouette by projective texturing and adds one to the
    count where it is foreground. One read-back gives the whole volume.
    """
    cameras, masks = undistorted(cameras, masks)
    ctx = context()
    nx, ny, nz = grid.shape
    if len(cameras) > 255:
        raise ValueError("the GL backend counts at most 255 views")
    per_row = int(np.ceil(np.sqrt(ny * nx / nz)))
    per_row = max(1, min(per_row, ny))
    rows = int(np.ceil(ny / per_row))
    atlas = (per_row * nz, rows * nx)
    limit = ctx.info["GL_MAX_TEXTURE_SIZE"]
    if max(atlas) > limit:
        raise ValueError(f"grid {grid.shape} too large for one GL atlas ({atlas} > {limit})")
    prog = _gl_program(ctx, atlas)
    tex = ctx.texture(atlas, 1, dtype="f1")
    fbo = ctx.framebuffer(color_attachments=[tex])
    quad = ctx.buffer(np.array([0, 0, 1, 0, 0, 1, 1, 1], "f4").tobytes())
    vao = ctx.vertex_array(prog, [(quad, "2f", "in_corner")])
    fbo.use()
    fbo.viewport = (0, 0, *atlas)
    fbo.clear(0.0, 0.0, 0.0, 0.0)
    ctx.disable(ctx.DEPTH_TEST)
    ctx.enable(ctx.BLEND)
    ctx.blend_func = (ctx.ONE, ctx.ONE)
    ctx.blend_equation = ctx.FUNC_ADD
    prog["tile"].value = (nz, nx)
    prog["tiles_per_row"].value = per_row
    prog["origin"].value = tuple(float(x) for x in grid.origin)
    prog["vs"].value = float(grid.voxel_size)
    import moderngl

    for cam, m in zip(cameras, masks):
        mt = ctx.texture(
            (cam.width, cam.height), 1, (np.ascontiguousarray(m, np.uint8) * 255).tobytes(), dtype="f1", alignment=1
        )
        mt.filter = (moderngl.NEAREST, moderngl.NEAREST)
        mt.use(0)
        prog["mask"].value = 0
        P4 = np.vstack([cam.P, [0, 0, 0, 1]])
        prog["P"].write(P4.T.astype("f4").tobytes())
        prog["image_size"].value = (cam.width, cam.height)
        vao.render(moderngl.TRIANGLE_STRIP, instances=ny)
        mt.release()
    ctx.disable(ctx.BLEND)
    data = np.frombuffer(tex.read(alignment=1), np.uint8).reshape(atlas[1], atlas[0])
    vao.release()
    quad.release()
    fbo.release()
    tex.release()
    prog.release()
    # Atlas tile (column p % per_row, row p // per_row) holds plane p as [b = x, a = z].
    t = data[: rows * nx].reshape(rows, nx, per_row, nz).transpose(0, 2, 1, 3).reshape(rows * per_row, nx, nz)[:ny]
    return np.ascontiguousarray(t.transpose(1, 0, 2))
