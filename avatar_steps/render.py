"""The one renderer: moderngl on a standalone EGL context (Mesa llvmpipe here).

One GL context per process (:func:`context`); meshes are drawn through the
project's camera model (:meth:`Camera.gl_projection`), so a vertex lands on the
pixel that :meth:`Camera.project` predicts. Images come back in OpenCV's row
order: row 0 at the top.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avatar_steps.cameras import Camera

_CTX = None


def context():
    """The process's GL context (created once, headless through EGL)."""
    global _CTX
    if _CTX is None:
        import moderngl

        try:
            _CTX = moderngl.create_standalone_context(backend="egl")
        except Exception as e:  # pragma: no cover - depends on the machine
            raise RuntimeError(
                "could not create a headless OpenGL context through EGL "
                f"({e}); install libegl1, libegl-mesa0 and libgl1-mesa-dri"
            ) from None
    return _CTX


_MESH_VS = """
#version 330
uniform mat4 mvp;
uniform mat4 view;
in vec3 in_pos;
in vec3 in_normal;
in vec3 in_color;
in int in_label;
out vec3 v_normal;
out vec3 v_color;
out float v_depth;
flat out int v_label;
void main() {
    vec4 pc = view * vec4(in_pos, 1.0);
    v_depth = pc.z;
    v_normal = in_normal;
    v_color = in_color;
    v_label = in_label;
    gl_Position = mvp * vec4(in_pos, 1.0);
}
"""

_MESH_FS = """
#version 330
uniform vec3 light_dir;
uniform float ambient;
uniform bool shade;
in vec3 v_normal;
in vec3 v_color;
in float v_depth;
flat in int v_label;
layout(location = 0) out vec4 out_color;
layout(location = 1) out int out_label;
layout(location = 2) out int out_face;
layout(location = 3) out float out_depth;
void main() {
    vec3 c = v_color;
    if (shade) {
        vec3 n = normalize(v_normal);
        // Two-sided: thin parts seen from behind are lit like their front.
        float d = abs(dot(n, light_dir));
        c = c * (ambient + (1.0 - ambient) * d);
    }
    out_color = vec4(c, 1.0);
    out_label = v_label;
    out_face = gl_PrimitiveID + 1;
    out_depth = v_depth;
}
"""


# Mask and depth only: the camera-frame z of the front surface (the full program's out_depth).
_DEPTH_VS = """
#version 330
uniform mat4 mvp;
uniform mat4 view;
in vec3 in_pos;
out float v_depth;
void main() {
    v_depth = (view * vec4(in_pos, 1.0)).z;
    gl_Position = mvp * vec4(in_pos, 1.0);
}
"""

_DEPTH_FS = """
#version 330
in float v_depth;
layout(location = 0) out float out_depth;
void main() {
    out_depth = v_depth;
}
"""


@dataclass
class Rendering:
    """What one view of a mesh gives.

    Attributes
    ----------
    rgb : (H, W, 3) uint8
        Shaded colour, black where nothing is drawn.
    mask : (H, W) bool
        Silhouette: pixels whose centre a triangle covers.
    depth : (H, W) float32
        Camera-frame z in metres, ``inf`` on the background.
    label : (H, W) int32
        The per-vertex label of the front surface (provoking vertex), -1 on the background.
    face : (H, W) int32
        Index of the front triangle, -1 on the background.
    """

    rgb: np.ndarray
    mask: np.ndarray
    depth: np.ndarray
    label: np.ndarray
    face: np.ndarray


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (N, 3) of a triangle mesh."""
    v = vertices[faces]
    fn = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    # Each face's normal onto its three vertices: one bincount per axis over the corners in
    # np.add.at's order (all first corners, then the second, the third): the same sums, twice as fast.
    idx = faces.T.ravel()
    n = np.stack([np.bincount(idx, np.tile(fn[:, j], 3), minlength=len(vertices)) for j in range(3)], axis=1)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.maximum(norm, 1e-12)


class MeshRenderer:
    """Render one triangle mesh from many cameras, reusing GL buffers.

    Parameters
    ----------
    vertices : (N, 3) float, world frame, metres.
    faces : (F, 3) int.
    colors : (N, 3) float in 0..1 or uint8, optional (white when absent).
    labels : (N,) int, optional per-vertex label (body part), -1 when absent.
    """

    def __init__(self, vertices, faces, colors=None, labels=None):
        ctx = context()
        self.ctx = ctx
        self._vertices = np.asarray(vertices, np.float64)
        self._faces = np.asarray(faces, np.int64)
        self._colors, self._labels = colors, labels
        self._pos = ctx.buffer(self._vertices.astype("f4").tobytes())
        self._ibo = ctx.buffer(self._faces.astype("i4").tobytes())
        self._vbo = []
        self.vao = None  # the full program's, made on the first render that needs more than depth
        self.lean_prog = _program(ctx, "depth", _DEPTH_VS, _DEPTH_FS)
        self.lean_vao = ctx.vertex_array(
            self.lean_prog, [(self._pos, "3f", "in_pos")], index_buffer=self._ibo, index_element_size=4
        )

    def _full(self):
        ctx, n = self.ctx, len(self._vertices)
        colors = np.ones((n, 3)) if self._colors is None else np.asarray(self._colors)
        if colors.dtype == np.uint8:
            colors = colors / 255.0
        labels = np.full(n, -1) if self._labels is None else self._labels
        normals = vertex_normals(self._vertices, self._faces)
        self._vbo = [
            ctx.buffer(normals.astype("f4").tobytes()),
            ctx.buffer(np.asarray(colors, "f4").tobytes()),
            ctx.buffer(np.asarray(labels, "i4").tobytes()),
        ]
        self.prog = _program(ctx, "mesh", _MESH_VS, _MESH_FS)
        self.vao = ctx.vertex_array(
            self.prog,
            [
                (self._pos, "3f", "in_pos"),
                (self._vbo[0], "3f", "in_normal"),
                (self._vbo[1], "3f", "in_color"),
                (self._vbo[2], "i", "in_label"),
            ],
            index_buffer=self._ibo,
            index_element_size=4,
        )

    def render(self, cam: Camera, light_dir=(0.3, 0.8, 0.5), ambient=0.35, shade=True, need=None) -> Rendering:
        """Render from ``cam``; see :class:`Rendering`.

        ``need``: the fields to read back (e.g. ``("mask",)``), the others are None; reading a
        GL texture back costs more than drawing the mesh, so callers ask only for what they use.
        """
        need = set(need) if need is not None else {"rgb", "mask", "depth", "label", "face"}
        if need <= {"mask", "depth"}:
            return self._render_depth(cam, "depth" in need)
        if self.vao is None:
            self._full()
        w, h = cam.width, cam.height
        fbo = self._begin(_framebuffer(self.ctx, w, h), self.prog, cam)
        # glClear with float values is undefined on integer attachments: zero them explicitly.
        zeros = np.zeros((h, w), np.int32).tobytes()
        if "label" in need:
            fbo.color_attachments[1].write(zeros)
        fbo.color_attachments[2].write(zeros)
        ld = np.asarray(light_dir, float)
        self.prog["light_dir"].value = tuple(ld / np.linalg.norm(ld))
        self.prog["ambient"].value = float(ambient)
        self.prog["shade"].value = bool(shade)
        # The label and face attachments clear to 0; shift by one so that -1 means background.
        self.vao.render()
        face = np.frombuffer(fbo.color_attachments[2].read(), np.int32).reshape(h, w)[::-1]
        mask = face > 0
        out = Rendering(None, np.ascontiguousarray(mask), None, None, None)
        if "rgb" in need:
            rgba = np.frombuffer(fbo.color_attachments[0].read(), np.uint8).reshape(h, w, 4)[::-1]
            out.rgb = np.ascontiguousarray(rgba[..., :3])
        if "label" in need:
            label = np.frombuffer(fbo.color_attachments[1].read(), np.int32).reshape(h, w)[::-1]
            out.label = np.where(mask, label, -1).astype(np.int32)
        if "depth" in need:
            depth = np.frombuffer(fbo.color_attachments[3].read(), np.float32).reshape(h, w)[::-1]
            out.depth = np.where(mask, depth, np.inf).astype(np.float32)
        if "face" in need:
            out.face = (face - 1).astype(np.int32)
        return out

    def _begin(self, fbo, prog, cam: Camera):
        """Bind and clear ``fbo``, set the draw state and ``prog``'s camera matrices; returns fbo."""
        ctx = self.ctx
        fbo.use()
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        ctx.enable(ctx.DEPTH_TEST)
        ctx.disable(ctx.CULL_FACE)
        ctx.disable(ctx.BLEND)
        view = cam.gl_view()
        prog["mvp"].write((cam.gl_projection() @ view).T.astype("f4").tobytes())
        prog["view"].write(view.T.astype("f4").tobytes())
        return fbo

    def _render_depth(self, cam: Camera, depth: bool) -> Rendering:
        """The mask and depth alone, by a program with one float output (half the time of the
        full program's four on llvmpipe). The background clears to 0: every covered pixel lies
        beyond the near plane, so its camera-frame z is above 0."""
        fbo = self._begin(_framebuffer(self.ctx, cam.width, cam.height, lean=True), self.lean_prog, cam)
        self.lean_vao.render()
        z = np.frombuffer(fbo.color_attachments[0].read(), np.float32).reshape(cam.height, cam.width)[::-1]
        mask = np.ascontiguousarray(z > 0)
        if depth:
            z = np.ascontiguousarray(z)  # a copy: the buffer read back is read-only
            z[~mask] = np.inf
        return Rendering(None, mask, z if depth else None, None, None)

    def release(self):
        self.lean_vao.release()
        if self.vao is not None:
            self.vao.release()
        for b in self._vbo:
            b.release()
        self._pos.release()
        self._ibo.release()


_PROGRAMS: dict = {}
_FBOS: dict = {}


def _program(ctx, key, vs, fs):
    if key not in _PROGRAMS:
        _PROGRAMS[key] = ctx.program(vertex_shader=vs, fragment_shader=fs)
    return _PROGRAMS[key]


def _framebuffer(ctx, w, h, lean=False):
    key = (w, h, lean)
    if lean and key not in _FBOS:
        _FBOS[key] = ctx.framebuffer(
            color_attachments=[ctx.texture((w, h), 1, dtype="f4")], depth_attachment=ctx.depth_renderbuffer((w, h))
        )
    if key not in _FBOS:
        _FBOS[key] = ctx.framebuffer(
            color_attachments=[
                ctx.texture((w, h), 4, dtype="f1"),
                ctx.texture((w, h), 1, dtype="i4"),
                ctx.texture((w, h), 1, dtype="i4"),
                ctx.texture((w, h), 1, dtype="f4"),
            ],
            depth_attachment=ctx.depth_renderbuffer((w, h)),
        )
    return _FBOS[key]
