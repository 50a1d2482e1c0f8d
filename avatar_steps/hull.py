"""The visual hull by the paper's plane sweep (section 3.1, figures 4 and 5).

A carving plane sweeps the box along Y, one XZ plane of voxel centres after
another. Each silhouette is projected onto the plane through the plane's
homography (projective texturing) and a per-voxel count of the views that see
foreground is kept, as the paper's stencil buffer does; a voxel is in the hull
when the count equals the number of views. Two backends give the same voxels:
``cpu`` (OpenCV ``warpPerspective``) and ``gl`` (moderngl: the plane drawn once
per view with additive blending as the stencil count). A ``conservative`` mode
tests each voxel's whole projected footprint (through summed-area tables), so
that the hull provably contains the subject. The paper's 3D hole filling closes
cavities afterwards.

Frames: world metres, +Y up. ``occupancy[i, j, k]`` is the voxel spanning
``origin + [i, j, k] * voxel_size`` to ``+ voxel_size``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avatar_steps.cameras import Camera


@dataclass
class Grid:
    """A box of cubic voxels: ``origin`` (3,) metres, ``voxel_size`` metres, ``shape`` (nx, ny, nz)."""

    origin: np.ndarray
    voxel_size: float
    shape: tuple

    def centers(self, axis: int) -> np.ndarray:
        """Voxel-centre coordinates along one axis (metres)."""
        return self.origin[axis] + (np.arange(self.shape[axis]) + 0.5) * self.voxel_size


@dataclass
class Hull:
    occupancy: np.ndarray  # bool [nx, ny, nz]
    grid: Grid
    count: np.ndarray | None = None  # uint8 [nx, ny, nz]: views that see foreground (the stencil)


# ---------------------------------------------------------------- the box
def silhouette_box(cameras: list[Camera], masks: list[np.ndarray], margin_px: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Bounding box (lo, hi) of the intersection of the silhouettes' frustums.

    Each view contributes the four half-spaces through its centre and the edges
    of the bounding rectangle of its silhouette (grown by ``margin_px``), and
    z_cam > 0; the box of that convex polytope comes from six linear programs.
    It contains every point that projects into all silhouettes.
    """
    from scipy.optimize import linprog

    A, b = [], []
    for cam, m in zip(cameras, masks):
        ys, xs = np.nonzero(m)
        if len(xs) == 0:
            raise ValueError(f"view {cam.id}: empty silhouette")
        u0, u1 = xs.min() - 0.5 - margin_px, xs.max() + 0.5 + margin_px
        v0, v1 = ys.min() - 0.5 - margin_px, ys.max() + 0.5 + margin_px
        P = cam.P
        # u >= u0  <=>  (P0 - u0 P2) . X >= 0 (for points in front); linprog wants A x <= b.
        for row in (P[0] - u0 * P[2], u1 * P[2] - P[0], P[1] - v0 * P[2], v1 * P[2] - P[1], P[2] - 0.05 * np.array([0, 0, 0, 1.0])):
            A.append(-row[:3])
            b.append(row[3])
    A, b = np.array(A), np.array(b)
    lo, hi = np.zeros(3), np.zeros(3)
    for ax in range(3):
        for sign, out in ((1.0, lo), (-1.0, hi)):
            c = np.zeros(3)
            c[ax] = sign
            res = linprog(c, A_ub=A, b_ub=b, bounds=[(-100, 100)] * 3, method="highs")
            if res.status != 0:
                raise ValueError("the silhouettes' frustums do not intersect: cameras and masks disagree")
            out[ax] = res.x[ax]
    return lo, hi


def make_grid(lo, hi, resolution: int, pad_voxels: int = 1) -> Grid:
    """Cubic voxels, ``resolution`` of them along the box's longest side, plus a pad."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    vs = float((hi - lo).max()) / resolution
    shape = np.ceil((hi - lo) / vs - 1e-9).astype(int) + 2 * pad_voxels
    centre = 0.5 * (lo + hi)
    origin = centre - 0.5 * shape * vs
    return Grid(origin, vs, tuple(int(s) for s in shape))


# ---------------------------------------------------------------- the plane sweep
def plane_matrix(grid: Grid, j: int) -> np.ndarray:
    """(4, 3) map from plane pixel ``[a, b, 1]`` (a = z index, b = x index) to the voxel centre, homogeneous."""
    vs = grid.voxel_size
    o = grid.origin
    y = o[1] + (j + 0.5) * vs
    return np.array([
        [0.0, vs, o[0] + 0.5 * vs],
        [0.0, 0.0, y],
        [vs, 0.0, o[2] + 0.5 * vs],
        [0.0, 0.0, 1.0],
    ])


def _undistorted(cameras, masks):
    """Masks resampled to distortion-free pinhole images (the sweep needs homographies)."""
    import cv2

    out_c, out_m = [], []
    for c, m in zip(cameras, masks):
        if c.dist is not None and np.any(c.dist):
            m = cv2.undistort(m.astype(np.uint8), c.K, np.asarray(c.dist, float)) > 0
            c = Camera(c.id, c.width, c.height, c.K, c.R, c.t, None)
        out_c.append(c)
        out_m.append(m)
    return out_c, out_m


def carve_cpu(cameras: list[Camera], masks: list[np.ndarray], grid: Grid) -> np.ndarray:
    """Plane sweep on the CPU: count[i, j, k] of views whose silhouette covers the voxel centre.

    Each plane warps every silhouette through its homography (nearest pixel,
    pixel centres at integers). Views after the first are warped only over the
    bounding rectangle of the voxels still alive on that plane, which gives the
    same count wherever it can still reach ``len(cameras)``.
    """
    import cv2

    cameras, masks = _undistorted(cameras, masks)
    nx, ny, nz = grid.shape
    count = np.zeros((nx, ny, nz), np.uint8)
    order = _sweep_order(cameras)
    cameras = [cameras[v] for v in order]
    m8 = [np.ascontiguousarray(masks[v], dtype=np.uint8) for v in order]
    # All plane homographies at once: H[j, v] maps plane pixel (a, b, 1) of plane j to view v.
    P = np.stack([c.P for c in cameras])
    A = np.stack([plane_matrix(grid, j) for j in range(ny)])
    H = np.einsum("vik,jkl->jvil", P, A)
    # The warps are small: OpenCV's own worker threads cost more than they give here.
    saved = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        _sweep_planes(range(ny), H, m8, count)
    finally:
        cv2.setNumThreads(saved)
    return count


def _sweep_order(cameras) -> list[int]:
    """Views in sweep order: the first, then the one seeing it most side-on, then the rest.

    Two near-orthogonal views shrink a plane's live region the most, so the
    remaining views are warped over a small rectangle. The count is the same
    in any order.
    """
    axes = np.stack([c.R[2] for c in cameras])
    if len(cameras) < 3:
        return list(range(len(cameras)))
    side = int(np.argmin(np.abs(axes @ axes[0])))
    return [0, side] + [v for v in range(1, len(cameras)) if v != side]


def _sweep_planes(planes, H, m8, count) -> None:
    import cv2

    nx, _, nz = count.shape
    n = len(m8)
    flags = cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP
    for j in planes:
        r0, c0, h, w = 0, 0, nx, nz  # region of interest on the plane: rows = x index, cols = z index
        acc = np.zeros((h, w), np.uint8)
        for v in range(n):
            Hv = H[j, v]
            if r0 or c0:
                Hv = Hv.copy()
                Hv[:, 2] += Hv[:, 0] * c0 + Hv[:, 1] * r0
            cv2.add(acc, cv2.warpPerspective(m8[v], Hv, (w, h), flags=flags, borderValue=0), dst=acc)
            if v == n - 1:
                break
            if v in (0, 1, 3):  # the live region shrinks most over the first views
                bx, by, bw, bh = cv2.boundingRect((acc == v + 1).view(np.uint8))
                if bw == 0:
                    break
                if (bx, by, bw, bh) != (0, 0, w, h):
                    count[r0:r0 + h, j, c0:c0 + w] = acc
                    acc = acc[by:by + bh, bx:bx + bw].copy()
                    r0, c0, h, w = r0 + by, c0 + bx, bh, bw
        count[r0:r0 + h, j, c0:c0 + w] = acc


def _sat(mask: np.ndarray) -> np.ndarray:
    """Summed-area table with a zero row and column in front: S[r, c] = sum(mask[:r, :c])."""
    import cv2

    return cv2.integral(mask.astype(np.uint8), sdepth=cv2.CV_32S)


def carve_conservative(cameras: list[Camera], masks: list[np.ndarray], grid: Grid) -> np.ndarray:
    """Count of views in which some foreground pixel lies in the voxel's projected footprint.

    The footprint is the bounding rectangle of the voxel's eight projected
    corners, so a voxel is carved only when a whole rectangle around its image
    is background in some view: the hull contains every point that projects
    into all silhouettes. Summed-area tables make each test O(1).
    """
    cameras, masks = _undistorted(cameras, masks)
    nx, ny, nz = grid.shape
    vs = grid.voxel_size
    xs = grid.origin[0] + np.arange(nx + 1) * vs
    zs = grid.origin[2] + np.arange(nz + 1) * vs
    X, Z = np.meshgrid(xs, zs, indexing="ij")
    count = np.zeros((nx, ny, nz), np.uint8)
    for cam, m in zip(cameras, masks):
        S = _sat(m).astype(np.int64)
        W, Hh = cam.width, cam.height
        P = cam.P
        # Project corner layer by layer; a voxel's footprint spans layers j and j + 1.
        base = P[:, 0, None, None] * X + P[:, 2, None, None] * Z + P[:, 3, None, None]
        prev = None
        for j in range(ny + 1):
            y = grid.origin[1] + j * vs
            h = base + P[:, 1, None, None] * y
            with np.errstate(divide="ignore", invalid="ignore"):
                u = h[0] / h[2]
                v = h[1] / h[2]
            cur = _cell_range(u, v)
            if prev is not None:
                umin = np.minimum(prev[0], cur[0])
                umax = np.maximum(prev[1], cur[1])
                vmin = np.minimum(prev[2], cur[2])
                vmax = np.maximum(prev[3], cur[3])
                # Pixel p covers [p - 0.5, p + 0.5): touched pixels floor(x + 0.5).
                c0 = np.clip(np.floor(umin + 0.5), 0, W).astype(np.int64)
                c1 = np.clip(np.floor(umax + 0.5) + 1, 0, W).astype(np.int64)
                r0 = np.clip(np.floor(vmin + 0.5), 0, Hh).astype(np.int64)
                r1 = np.clip(np.floor(vmax + 0.5) + 1, 0, Hh).astype(np.int64)
                hits = S[r1, c1] - S[r0, c1] - S[r1, c0] + S[r0, c0]
                count[:, j - 1, :] += (hits > 0).astype(np.uint8)
            prev = cur
    return count


def _cell_range(u, v):
    """Per-cell min/max over the four corners of each (nx, nz) cell of a corner layer."""
    def mn(a):
        return np.minimum(np.minimum(a[:-1, :-1], a[1:, :-1]), np.minimum(a[:-1, 1:], a[1:, 1:]))

    def mx(a):
        return np.maximum(np.maximum(a[:-1, :-1], a[1:, :-1]), np.maximum(a[:-1, 1:], a[1:, 1:]))

    return mn(u), mx(u), mn(v), mx(v)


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
    from avatar_steps.render import context

    cameras, masks = _undistorted(cameras, masks)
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
        mt = ctx.texture((cam.width, cam.height), 1, (np.ascontiguousarray(m, np.uint8) * 255).tobytes(), dtype="f1", alignment=1)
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


# ---------------------------------------------------------------- the stage
def fill_holes(occupancy: np.ndarray) -> np.ndarray:
    """The paper's 3D hole filling: cavities not connected to the outside become inside."""
    from scipy.ndimage import label

    # One labelling of the empty space (6-connected, as binary_fill_holes) instead of its
    # iterated dilation: empty components that touch the box's border are outside.
    lab, _ = label(~occupancy)
    border = np.concatenate([lab[[0, -1]].ravel(), lab[:, [0, -1]].ravel(), lab[:, :, [0, -1]].ravel()])
    outside = np.zeros(lab.max() + 1, bool)
    outside[border] = True
    outside[0] = False
    return ~outside[lab]


def visual_hull(
    cameras: list[Camera],
    masks: list[np.ndarray],
    resolution: int = 128,
    backend: str = "cpu",
    conservative: bool = False,
    grid: Grid | None = None,
    fill: bool = True,
    margin_px: int = 0,
) -> Hull:
    """Carve the visual hull of ``masks`` seen by ``cameras``.

    Parameters
    ----------
    cameras, masks : the views; each mask (H, W) bool of its camera's size.
    resolution : voxels along the longest side of the silhouettes' box (32..512).
    backend : ``cpu`` (OpenCV plane sweep) or ``gl`` (moderngl plane sweep).
    conservative : test each voxel's whole footprint instead of its centre.
    grid : a given box instead of the silhouettes' box.
    fill : apply 3D hole filling.
    margin_px : grow every silhouette by this many pixels before carving, to tolerate a rough
        calibration (a few pixels of reprojection error would otherwise carve thin limbs away).
    """
    if len(cameras) != len(masks) or not cameras:
        raise ValueError("need one mask per camera and at least one view")
    for c, m in zip(cameras, masks):
        if m.shape != (c.height, c.width):
            raise ValueError(f"view {c.id}: mask {m.shape[::-1]} differs from camera {c.width}x{c.height}")
        if not m.any():
            raise ValueError(f"view {c.id}: empty silhouette")
    if margin_px > 0:
        import cv2

        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin_px + 1,) * 2)
        masks = [cv2.dilate(m.astype(np.uint8), k) > 0 for m in masks]
    if grid is None:
        lo, hi = silhouette_box(cameras, masks)
        # The subject must be in front of every camera and in its frame: a camera pointing
        # elsewhere (a wrong rotation) would otherwise carve a hull of somewhere else.
        centre = 0.5 * (lo + hi)
        for c, m in zip(cameras, masks):
            uv, z = c.project(centre[None])
            ys, xs = np.nonzero(m)
            du = max(xs.max() - xs.min(), 1) if len(xs) else 1
            dv = max(ys.max() - ys.min(), 1) if len(ys) else 1
            if z[0] <= 0 or not (xs.min() - du <= uv[0, 0] <= xs.max() + du and ys.min() - dv <= uv[0, 1] <= ys.max() + dv):
                raise ValueError(f"view {c.id}: the subject seen by the other views is not in front of this camera, "
                                 "where its silhouette is (a wrong rotation or translation?)")
        grid = make_grid(lo, hi, resolution)
    if conservative:
        count = carve_conservative(cameras, masks, grid)
    elif backend == "cpu":
        count = carve_cpu(cameras, masks, grid)
    elif backend == "gl":
        count = carve_gl(cameras, masks, grid)
    else:
        raise ValueError(f"unknown hull backend {backend!r} (cpu or gl)")
    occ = count >= len(cameras)
    if fill:
        occ = fill_holes(occ)
    return Hull(occ, grid, count)


def hull_mesh(occupancy: np.ndarray, origin, voxel_size: float):
    """Marching-cubes surface of the occupancy (vertices in world metres, faces)."""
    from skimage.measure import marching_cubes

    padded = np.pad(occupancy.astype(np.float32), 1)
    if padded.max() == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    verts, faces, _, _ = marching_cubes(padded, 0.5)
    # Padded index p is voxel p - 1, whose centre is origin + (p - 1 + 0.5) * voxel_size.
    verts = np.asarray(origin) + (verts - 0.5) * voxel_size
    return verts, faces.astype(np.int64)
