"""Evaluation against the ground truth of a synthetic set, measured with Open3D.

The truth is voxelised at the hull's own grid (a voxel is inside when its
centre is inside the true surface, Open3D's ray-casting occupancy), then the
hull is scored by IoU and by the share of true voxels it covers.
"""

from __future__ import annotations

import numpy as np

from avatar_steps.hull import Grid

# The hull's surface is measured on at most this many triangles (wolf's hull as carved up to
# about 350^3): a finer marching-cubes mesh is first clustered (:func:`cluster_vertices`). Wolf,
# 8 views, on 2 shared cores: 0.15 to 0.4 s from 64^3 to 512^3 (433 000 triangles, the mean moved
# by 0.03 mm); 0.5 s for 1.7 million triangles, a 1024^3 hull's count (unclustered: 1.2 s).
HULL_MAX_FACES = 200_000


def voxelize_mesh(vertices: np.ndarray, faces: np.ndarray, grid: Grid, truth: bool = False) -> np.ndarray:
    """Occupancy (bool [nx, ny, nz]) of a closed mesh sampled at the grid's voxel centres
    (``truth``: a ground truth, whose ray-casting scene is kept for its surface metrics)."""
    import open3d as o3d

    scene = truth_scene(vertices, faces) if truth else _scene(vertices, faces)
    xs, ys, zs = (grid.centers(a) for a in range(3))
    out = np.zeros(grid.shape, bool)
    # Slabs of X planes, a few million points each, to bound the memory at fine grids.
    step = max(1, int(4e6 // (len(ys) * len(zs))))
    for i in range(0, len(xs), step):
        P = np.stack(np.meshgrid(xs[i : i + step], ys, zs, indexing="ij"), axis=-1).reshape(-1, 3).astype(np.float32)
        occ = scene.compute_occupancy(o3d.core.Tensor(P), nsamples=3).numpy()
        out[i : i + step] = occ.reshape(-1, len(ys), len(zs)) > 0.5
    return out


def hull_scores(hull: np.ndarray, truth: np.ndarray) -> dict:
    """``hull_iou`` and ``hull_gt_covered`` (share of true voxels inside the hull)."""
    inter = np.logical_and(hull, truth).sum()
    union = np.logical_or(hull, truth).sum()
    return {
        "hull_iou": float(inter / union) if union else 0.0,
        "hull_gt_covered": float(inter / truth.sum()) if truth.sum() else 0.0,
        "hull_voxels": int(hull.sum()),
        "gt_voxels": int(truth.sum()),
    }


def sample_surface(vertices: np.ndarray, faces: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    """``n`` points uniformly distributed by area on a triangle mesh (seeded)."""
    rng = np.random.default_rng(seed)
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    f = rng.choice(len(faces), n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    w = np.stack([1 - s, s * (1 - r2), s * r2], axis=1)
    return np.einsum("nk,nkd->nd", w, tri[f])


# The last truths measured against (an evaluation measures up to seven surfaces of a run against
# the same ground truth, and the body under the clothes against another; the error map and the
# hull's voxels of a fused job measure against them too): their samples, their ray-casting
# scenes (Open3D builds the BVH at the first query, 0.15 s for the population's 400 000
# triangles) and the metrics of every mesh measured.
_TRUTHS: dict = {}
_KEPT_TRUTHS = 2


def _digest(vertices, faces) -> str:
    import hashlib

    V, F = np.ascontiguousarray(vertices, np.float64), np.ascontiguousarray(faces, np.int64)
    return hashlib.sha1(V.tobytes() + F.tobytes()).hexdigest()


def _truth(vertices, faces) -> dict:
    key = _digest(vertices, faces)
    if key not in _TRUTHS:
        while len(_TRUTHS) >= _KEPT_TRUTHS:
            _TRUTHS.pop(next(iter(_TRUTHS)))
        _TRUTHS[key] = dict(V=np.asarray(vertices, np.float64), samples={}, scene=None, metrics={})
    return _TRUTHS[key]


def truth_scene(vertices, faces):
    """The ray-casting scene of a ground-truth mesh, built once for the last truths measured."""
    t = _truth(vertices, faces)
    if t["scene"] is None:
        t["scene"] = _scene(vertices, faces)
    return t["scene"]


def _truth_samples(vertices, faces, n: int, seed: int) -> np.ndarray:
    """:func:`sample_surface` of the truth, kept for the last truth (read-only)."""
    t = _truth(vertices, faces)
    if (n, seed) not in t["samples"]:
        t["samples"][n, seed] = sample_surface(t["V"], np.asarray(faces, np.int64), n, seed)
        t["samples"][n, seed].setflags(write=False)
    return t["samples"][n, seed]


def _scene(vertices, faces):
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(vertices, np.float32)), o3d.core.Tensor(np.asarray(faces, np.uint32))
    )
    return scene


def distance_to(vertices, faces, points, scene=None) -> np.ndarray:
    """(n,) float64: each point's exact distance (metres) to the mesh's nearest triangle, with Open3D
    (``scene``: the mesh's ray-casting scene, made once for many calls)."""
    import open3d as o3d

    scene = _scene(vertices, faces) if scene is None else scene
    return scene.compute_distance(o3d.core.Tensor(np.asarray(points, np.float32))).numpy().astype(np.float64)


def surface_metrics(
    vertices, faces, truth_vertices, truth_faces, n: int = 100_000, seed: int = 0, threshold: float = 0.01
) -> dict:
    """Symmetric surface distances (metres) between a mesh and the truth, with Open3D.

    Points are sampled uniformly by area on both surfaces; each is measured to
    the other surface exactly (point to triangle). ``surface_mean_m``,
    ``surface_p95_m``, ``surface_max_m`` pool both directions; ``fscore_1cm`` is
    the harmonic mean of the shares within ``threshold`` each way. The same mesh measured
    again against the same truth gets the same numbers without measuring (a run's avatar is
    one of its candidates).
    """
    t = _truth(truth_vertices, truth_faces)
    key = (_digest(vertices, faces), n, seed, threshold)
    if key in t["metrics"]:
        return dict(t["metrics"][key])
    a = sample_surface(vertices, faces, n, seed)
    b = _truth_samples(truth_vertices, truth_faces, n, seed + 1)
    d_ab = distance_to(None, None, a, scene=truth_scene(truth_vertices, truth_faces))  # mesh -> truth (precision)
    d_ba = distance_to(vertices, faces, b)  # truth -> mesh (recall)
    d = np.concatenate([d_ab, d_ba])
    p, r = float((d_ab < threshold).mean()), float((d_ba < threshold).mean())
    t["metrics"][key] = {
        "surface_mean_m": float(d.mean()),
        "surface_p95_m": float(np.percentile(d, 95)),
        "surface_max_m": float(d.max()),
        "fscore_1cm": 2 * p * r / (p + r) if p + r > 0 else 0.0,
    }
    return dict(t["metrics"][key])


def cluster_vertices(vertices: np.ndarray, faces: np.ndarray, cell: float):
    """A mesh simplified by vertex clustering: the vertices of each ``cell`` cube merged into
    their mean, triangles that collapse dropped (deterministic; the cells in sorted order)."""
    k = np.floor((vertices - vertices.min(0)) / cell).astype(np.int64)
    n = k.max(0) + 1
    _, inverse = np.unique((k[:, 0] * n[1] + k[:, 1]) * n[2] + k[:, 2], return_inverse=True)
    counts = np.bincount(inverse)
    V = np.stack([np.bincount(inverse, vertices[:, a]) for a in range(3)], axis=1) / counts[:, None]
    f = inverse[faces]
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])
    return V, f[keep]


def hull_surface_metrics(vertices, faces, truth_vertices, truth_faces, max_faces: int = HULL_MAX_FACES) -> dict:
    """``hull_surface_mean_m`` and ``hull_surface_p95_m``: the visual hull's marching-cubes surface
    against the truth by :func:`surface_metrics`; a mesh of more than ``max_faces`` triangles is
    clustered first, at a cell of its mean edge times sqrt(faces / max_faces), to about that many."""
    V, F = np.asarray(vertices, float), np.asarray(faces, np.int64)
    if len(F) > max_faces:
        edge = float(np.linalg.norm(V[F[:, 1]] - V[F[:, 0]], axis=1).mean())
        V, F = cluster_vertices(V, F, edge * np.sqrt(len(F) / max_faces))
    m = surface_metrics(V, F, truth_vertices, truth_faces)
    return {"hull_surface_mean_m": m["surface_mean_m"], "hull_surface_p95_m": m["surface_p95_m"]}


LIMB_PAIRS = (
    ("arm", ("l_shoulder", "l_elbow", "l_wrist"), ("r_shoulder", "r_elbow", "r_wrist")),
    ("leg", ("l_hip", "l_knee", "l_ankle"), ("r_hip", "r_knee", "r_ankle")),
)


def swapped_limbs(joints: dict, truth: dict) -> list:
    """The limbs (``arm``, ``leg``) whose left and right are swapped against the truth: the
    joints lie nearer the other side's true joints, by at least 5 cm over the limb."""
    out = []
    for name, left, right in LIMB_PAIRS:
        if not all(k in joints and k in truth for k in left + right):
            continue

        def dist(a, b):
            return sum(float(np.linalg.norm(np.asarray(joints[x]) - np.asarray(truth[y]))) for x, y in zip(a, b))

        same = dist(left, left) + dist(right, right)
        swap = dist(left, right) + dist(right, left)
        if swap + 0.05 < same:
            out.append(name)
    return out
