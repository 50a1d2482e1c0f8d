"""The avatar's texture map: a UV atlas (xatlas) and a texture baked from the input views.

Vertex colours (:mod:`avatar_steps.color`) are about 1 cm apart, as fine as a 256x512
image; a texture map carries the detail of 1-4k pixel cameras (prints, faces, logos).

The atlas is xatlas's (charts cut along the mesh's creases, packed with a gutter between
them): each atlas vertex is a vertex of the mesh, split where a chart seam passes, and the
atlas keeps the mesh's triangles in their order. The bake rasterises the charts once into a
map from texel to (triangle, barycentric) with the one GL context (:func:`render.context`),
so every covered texel knows its surface point and its normal. Then, per view, with arrays
over all texels at once: the point projects into the image (:meth:`Camera.project`), is seen
when its depth agrees with the avatar's depth map rendered from that camera
(:class:`render.MeshRenderer`) and it falls in the silhouette, and takes the image's colour
there (bilinear), weighted by how squarely the view sees it (cosine to the power ``power``)
and its distance from the silhouette's edge (full weight ``edge_px`` inside), as the vertex
colours are. Because both sides of a seam are the same surface points seen by the same
views, seams get the same colour and do not show. Texels no view sees take the vertex
colours (themselves filled from their neighbours over the mesh); texels between the charts
take their nearest chart texel's colour (a distance transform), so that bilinear filtering
and mipmaps never mix in the background at chart borders.

Texture coordinates follow glTF: (0, 0) the top-left corner of the image, v down; texel
(row r, column c) has its centre at ((c + 0.5) / S, (r + 0.5) / S).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avatar_steps.render import MeshRenderer, context, vertex_normals

DEFAULT_SIZE = 2048
_PROGRAMS: dict = {}


@dataclass
class Atlas:
    """A UV parametrisation of a triangle mesh.

    Attributes
    ----------
    vertex : (M,) int64, the mesh vertex of each atlas vertex (M >= the mesh's N: seams split)
    faces : (F, 3) int64, triangles over the atlas vertices, in the mesh's order
    uv : (M, 2) float32, texture coordinates in 0..1 (glTF: origin top-left, v down)
    """

    vertex: np.ndarray
    faces: np.ndarray
    uv: np.ndarray


def uv_atlas(vertices: np.ndarray, faces: np.ndarray, padding: int = 4) -> Atlas:
    """xatlas's charts and packing of a mesh (deterministic: the same mesh, the same atlas).

    ``padding``: texels of gutter between charts at xatlas's own resolution.
    """
    import xatlas

    a = xatlas.Atlas()
    a.add_mesh(np.ascontiguousarray(vertices, np.float32), np.ascontiguousarray(faces, np.uint32))
    po = xatlas.PackOptions()
    po.padding = int(padding)
    po.bilinear = True
    a.generate(xatlas.ChartOptions(), po)
    vmap, idx, uv = a[0]
    return _mesh_vertices_first(len(vertices), vmap.astype(np.int64), idx.astype(np.int64), np.asarray(uv, np.float32))


def _mesh_vertices_first(n: int, vmap, idx, uv) -> Atlas:
    """The atlas reordered so that its first ``n`` vertices are the mesh's, in order (a vertex no
    triangle uses gets texture coordinate (0, 0)), the seam copies after them in xatlas's order."""
    vals, first = np.unique(vmap, return_index=True)
    prim = np.full(n, -1, np.int64)
    prim[vals] = first
    lost = np.flatnonzero(prim < 0)
    prim[lost] = len(vmap) + np.arange(len(lost))
    vmap = np.r_[vmap, lost]
    uv = np.r_[uv, np.zeros((len(lost), 2), np.float32)]
    is_prim = np.zeros(len(vmap), bool)
    is_prim[prim] = True
    perm = np.r_[prim, np.flatnonzero(~is_prim)]
    where = np.empty(len(perm), np.int64)
    where[perm] = np.arange(len(perm))
    return Atlas(vmap[perm], where[idx], uv[perm])


_UV_VS = """
#version 330
in vec2 in_uv;
in vec3 in_bary;
out vec3 v_bary;
void main() {
    v_bary = in_bary;
    gl_Position = vec4(2.0 * in_uv.x - 1.0, 1.0 - 2.0 * in_uv.y, 0.0, 1.0);
}
"""
_UV_FS = """
#version 330
in vec3 v_bary;
layout(location = 0) out int out_face;
layout(location = 1) out vec2 out_bary;
void main() {
    out_face = gl_PrimitiveID + 1;
    out_bary = v_bary.yz;
}
"""


def texel_map(atlas: Atlas, size: int = DEFAULT_SIZE) -> tuple[np.ndarray, np.ndarray]:
    """The charts rasterised: (face (S, S) int32, -1 between charts; bary (S, S, 2) float32, the
    second and third corners' barycentrics (half floats: 1e-3 of a 1 cm triangle, 10 um)).

    A texel belongs to the triangle that covers its centre (OpenGL's rules: no gap, no
    overlap along shared edges); row 0 is the image's top (v = 0).
    """
    ctx = context()
    tri_uv = atlas.uv[atlas.faces].reshape(-1, 2).astype("f4")
    bary = np.tile(np.eye(3, dtype="f4"), (len(atlas.faces), 1))
    if "uv" not in _PROGRAMS:
        _PROGRAMS["uv"] = ctx.program(vertex_shader=_UV_VS, fragment_shader=_UV_FS)
    prog = _PROGRAMS["uv"]
    b_uv, b_bary = ctx.buffer(tri_uv.tobytes()), ctx.buffer(bary.tobytes())
    vao = ctx.vertex_array(prog, [(b_uv, "2f", "in_uv"), (b_bary, "3f", "in_bary")])
    tex = [ctx.texture((size, size), 1, dtype="i4"), ctx.texture((size, size), 2, dtype="f2")]
    fbo = ctx.framebuffer(color_attachments=tex)
    try:
        fbo.use()
        ctx.viewport = (0, 0, size, size)
        ctx.disable(ctx.DEPTH_TEST)
        ctx.disable(ctx.CULL_FACE)
        ctx.disable(ctx.BLEND)
        tex[0].write(np.zeros((size, size), np.int32).tobytes())  # integer attachments: cleared by hand
        vao.render()
        face = np.frombuffer(tex[0].read(), np.int32).reshape(size, size)[::-1] - 1
        bc = np.frombuffer(tex[1].read(), np.float16).reshape(size, size, 2)[::-1].astype(np.float32)
    finally:
        for obj in (vao, b_uv, b_bary, fbo, *tex):
            obj.release()
    return np.ascontiguousarray(face), np.ascontiguousarray(bc)


def sample(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``img`` (H, W, C) at pixel coordinates (x, y) (N,), bilinear, borders replicated: (N, C) float32.

    OpenCV's remap takes maps under 32 768 a side, so the points go in rows of 8192.
    """
    import cv2

    n = len(x)
    k = 8192
    rows = max(1, -(-n // k))
    mx = np.zeros(rows * k, np.float32)
    my = np.zeros(rows * k, np.float32)
    mx[:n], my[:n] = x, y
    out = cv2.remap(img, mx.reshape(rows, k), my.reshape(rows, k), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(rows * k, -1)[:n].astype(np.float32)


@dataclass
class Bake:
    """A baked texture: ``texture`` (S, S, 3) uint8; ``seen`` the share of chart texels some view
    coloured; ``chart`` the share of the image the charts cover."""

    texture: np.ndarray
    seen: float
    chart: float


def bake(
    vertices,
    faces,
    atlas: Atlas,
    cameras,
    images,
    masks,
    vertex_colors=None,
    size: int = DEFAULT_SIZE,
    edge_px: float = 6.0,
    power: float = 4.0,
    depth_tol: float = 0.01,
) -> Bake:
    """Bake a texture of ``size`` x ``size`` texels from the views (see the module's text).

    Parameters
    ----------
    vertices : (N, 3) float, world metres; faces : (F, 3) int, the avatar's mesh.
    atlas : its :class:`Atlas` (the same triangles, in the same order).
    cameras, images, masks : the views (:class:`Camera`, (H, W, 3) uint8, (H, W) bool).
    vertex_colors : (N, 3) uint8, the colour of texels no view sees (mid grey when absent).
    edge_px : pixels inside the silhouette from which a view counts fully.
    power : exponent of the viewing cosine; higher favours the squarest view more.
    depth_tol : metres between a texel's depth and the depth map's for it to count as seen.
    """
    import cv2

    V = np.asarray(vertices, np.float64)
    F = np.asarray(faces, np.int64)
    face, bary = texel_map(atlas, size)
    on = face >= 0
    tf = face[on]
    b1, b2 = bary[on, 0], bary[on, 1]
    b0 = 1.0 - b1 - b2
    vn = vertex_normals(V, F).astype(np.float32)
    V32 = V.astype(np.float32)
    # Each chart texel's surface point and its (interpolated) normal, float32 (~2 million texels),
    # one array per axis: the per-view arithmetic below is then plain elementwise operations.
    c0, c1, c2 = F[tf, 0], F[tf, 1], F[tf, 2]
    P = [b0 * V32[c0, k] + b1 * V32[c1, k] + b2 * V32[c2, k] for k in range(3)]
    N = [b0 * vn[c0, k] + b1 * vn[c1, k] + b2 * vn[c2, k] for k in range(3)]
    norm = np.sqrt(N[0] * N[0] + N[1] * N[1] + N[2] * N[2])
    N = [n / np.maximum(norm, 1e-12) for n in N]
    del c0, c1, c2, norm
    # The cosine to a camera centre C is (N.C - N.P) / sqrt(|C|^2 - 2 P.C + |P|^2).
    NP = N[0] * P[0] + N[1] * P[1] + N[2] * P[2]
    PP = P[0] * P[0] + P[1] * P[1] + P[2] * P[2]
    acc = [np.zeros(len(NP), np.float32) for _ in range(3)]
    wsum = np.zeros(len(NP), np.float32)
    r = MeshRenderer(V, F)
    try:
        for cam, img, m in zip(cameras, images, masks):
            # Triangles turned away from the camera (all three corners' normals) are culled
            # first: their texels cannot be seen, and they are half of them.
            sv = cam.center[None] - V
            vfacing = np.einsum("ij,ij->i", vn, sv) > 0
            idx = np.flatnonzero(vfacing[F].any(axis=1)[tf])
            p = [a[idx] for a in P]
            n = [a[idx] for a in N]
            C = [np.float32(c) for c in cam.center]
            d2 = PP[idx] - 2 * (C[0] * p[0] + C[1] * p[1] + C[2] * p[2]) + (C[0] ** 2 + C[1] ** 2 + C[2] ** 2)
            nc = C[0] * n[0] + C[1] * n[1] + C[2] * n[2] - NP[idx]
            # The same projection as Camera.project, through its matrix P (float32).
            M = cam.P.astype(np.float32)
            h = [M[i, 0] * p[0] + M[i, 1] * p[1] + M[i, 2] * p[2] + M[i, 3] for i in range(3)]
            hz = h[2]
            # Facing the camera (cosine above 0.05) and inside the image, without a division.
            ok = (nc > 0) & (nc * nc > 0.0025 * np.maximum(d2, 1e-12)) & (hz > 0)
            ok &= (h[0] > -0.5 * hz) & (h[0] < (cam.width - 0.5) * hz)
            ok &= (h[1] > -0.5 * hz) & (h[1] < (cam.height - 0.5) * hz)
            sel = np.flatnonzero(ok)
            idx, nc, d2 = idx[sel], nc[sel], np.maximum(d2[sel], 1e-12)
            if cam.dist is not None and np.any(cam.dist):  # a distorted camera: its own projection
                pts = np.stack([P[0][idx], P[1][idx], P[2][idx]], 1).astype(np.float64)
                uv, z = cam.project(pts)
                x, y, z = uv[:, 0].astype(np.float32), uv[:, 1].astype(np.float32), z.astype(np.float32)
                inb = (x > -0.5) & (y > -0.5) & (x < cam.width - 0.5) & (y < cam.height - 0.5)
                idx, x, y, z, nc, d2 = idx[inb], x[inb], y[inb], z[inb], nc[inb], d2[inb]
            else:
                z = hz[sel]
                x, y = h[0][sel] / z, h[1][sel] / z
            lin = (y + 0.5).astype(np.int64) * cam.width + (x + 0.5).astype(np.int64)
            depth = r.render(cam, shade=False, need=("depth",)).depth
            vis = (np.abs(depth.ravel()[lin] - z) < depth_tol) & m.ravel()[lin]
            idx, x, y, lin, nc, d2 = idx[vis], x[vis], y[vis], lin[vis], nc[vis], d2[vis]
            inside = cv2.distanceTransform(m.astype(np.uint8), cv2.DIST_L2, 5).ravel()
            cos2 = nc * nc / d2
            w = cos2 ** (power / 2) * np.minimum(inside[lin] / np.float32(edge_px), 1)
            col = sample(img, x, y)
            for k in range(3):
                acc[k][idx] += w * col[:, k]
            wsum[idx] += w
    finally:
        r.release()
    acc = np.stack(acc, 1)
    have = wsum > 1e-6
    col = np.empty((len(NP), 3), np.float32)
    col[have] = acc[have] / wsum[have, None]
    miss = np.flatnonzero(~have)
    if vertex_colors is None:
        col[miss] = 128.0
    else:  # the vertex colours across the triangle
        vc = np.asarray(vertex_colors, np.float32)
        fm = F[tf[miss]]
        col[miss] = b0[miss, None] * vc[fm[:, 0]] + b1[miss, None] * vc[fm[:, 1]] + b2[miss, None] * vc[fm[:, 2]]
    tex = np.zeros((size, size, 3), np.uint8)
    tex[on] = np.clip(np.rint(col), 0, 255).astype(np.uint8)
    return Bake(pad_charts(tex, on), float(have.mean()) if len(have) else 0.0, float(on.mean()))


def pad_charts(tex: np.ndarray, on: np.ndarray) -> np.ndarray:
    """Texels off the charts (``~on``) take the colour of the nearest chart texel."""
    import cv2

    if on.all() or not on.any():
        return tex
    # Labels of the nearest zero pixel; with DIST_LABEL_PIXEL each zero pixel (a chart texel)
    # has its own label, numbered in raster order from 1.
    _, lab = cv2.distanceTransformWithLabels((~on).astype(np.uint8), cv2.DIST_L2, 3, labelType=cv2.DIST_LABEL_PIXEL)
    src = np.flatnonzero(on.ravel())
    flat = tex.reshape(-1, 3)
    out = flat[src[lab.ravel() - 1]]
    return out.reshape(tex.shape)


def uv_per_pixel(vertices, faces, atlas: Atlas, cam, face: np.ndarray):
    """Texture coordinates (n, 2) of the pixels a rendering covers (``face`` >= 0), row-major order:
    the ray through each pixel's centre meets its triangle's plane (barycentrics of that point)."""
    rows, cols = np.nonzero(face >= 0)
    f = face[rows, cols]
    ray = np.linalg.solve(cam.K, np.stack([cols, rows, np.ones_like(cols)]).astype(np.float64))
    d = (cam.R.T @ ray).T
    o = cam.center
    T = np.asarray(vertices, np.float64)[np.asarray(faces)[f]]
    e1, e2 = T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]
    q = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, q)
    det = np.where(np.abs(det) < 1e-18, 1e-18, det)
    s = o[None] - T[:, 0]
    b1 = np.einsum("ij,ij->i", s, q) / det
    b2 = np.einsum("ij,ij->i", d, np.cross(s, e1)) / det
    b = np.clip(np.stack([1 - b1 - b2, b1, b2], 1), 0, 1)
    b /= b.sum(1, keepdims=True)
    return np.einsum("nk,nkd->nd", b, atlas.uv[atlas.faces[f]].astype(np.float64)), rows, cols


def render_textured(vertices, faces, atlas: Atlas, texture: np.ndarray, cameras) -> list:
    """The textured avatar seen from each camera, unlit: [(rgb (H, W, 3) uint8, mask (H, W) bool)]."""
    S = texture.shape[0]
    r = MeshRenderer(vertices, faces)
    out = []
    try:
        for cam in cameras:
            g = r.render(cam, shade=False, need=("face",))
            uv, rows, cols = uv_per_pixel(vertices, faces, atlas, cam, g.face)
            rgb = np.zeros((cam.height, cam.width, 3), np.uint8)
            c = sample(texture, uv[:, 0] * S - 0.5, uv[:, 1] * S - 0.5)
            rgb[rows, cols] = np.clip(np.rint(c), 0, 255).astype(np.uint8)
            out.append((rgb, g.mask))
    finally:
        r.release()
    return out


def ssim(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    """Mean structural similarity (scikit-image, 7x7 windows, per channel) of two RGB images over ``mask``."""
    from skimage.metrics import structural_similarity

    rows, cols = np.nonzero(mask)
    if not len(rows):
        return 1.0
    r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1  # the subject's box only
    _, smap = structural_similarity(a[r0:r1, c0:c1], b[r0:r1, c0:c1], channel_axis=2, data_range=255, full=True)
    return float(smap.mean(axis=2)[mask[r0:r1, c0:c1]].mean())


def compare_textured(vertices, faces, atlas: Atlas, texture, cameras, images, plates, masks) -> list:
    """For each view: (PSNR, SSIM) over the subject's pixels ``masks`` of the textured avatar
    rendered over the plate against the image (as :func:`color.compare_views`)."""
    from avatar_steps.color import psnr

    out = []
    for (rgb, m_av), img, plate, m in zip(
        render_textured(vertices, faces, atlas, texture, cameras), images, plates, masks
    ):
        comp = np.where(m_av[..., None], rgb, plate)
        out.append((psnr(comp, img, m), ssim(comp, img, m)))
    return out


def texture_avatar(vertices, faces, cameras, images, masks, vertex_colors, size: int = DEFAULT_SIZE):
    """The atlas and the baked texture of an avatar: (Atlas, Bake, seconds of the atlas, of the bake)."""
    import time

    t = time.perf_counter()
    atlas = uv_atlas(vertices, faces)
    t_atlas = time.perf_counter() - t
    t = time.perf_counter()
    baked = bake(vertices, faces, atlas, cameras, images, masks, vertex_colors, size)
    return atlas, baked, t_atlas, time.perf_counter() - t
