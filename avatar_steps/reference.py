"""The synthetic reference body, aligned to the estimated pose (paper section 3.1, end).

The paper aligns an HAnim humanoid ("Hiro", 8554 faces) to the skeleton found in
the hull and renders it from the subject's cameras. Here the reference is the
Anny body at a configurable phenotype (neutral by default), optionally decimated
to a target face count, with its MakeHuman rig reduced to the 18 limbs of the
HAnim skeleton (:data:`LIMB_BONES`) and a body part per vertex.

Alignment (:func:`align`): the body is scaled to the subject's height, its
pelvis turned to the skeleton's hips and spine, each limb turned bone by bone,
parents first, by the smallest rotation onto the estimated direction (so the
twist stays that of the rest pose; the chest also turns about the spine to the
shoulders' line), all through the body model's own skinning; then the root is
placed on the skeleton's.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from avatar_steps import body as body_mod
from avatar_steps.render import MeshRenderer

# MakeHuman bone driven to each HAnim limb: bone -> (child bone whose head ends the segment,
# HAnim joint at the bone's head, HAnim joint at the segment's end).
LIMB_BONES = {
    "spine03": ("neck01", "vl1", "vc7"),
    "neck01": ("head", "vc7", "skullbase"),
    "upperleg01.L": ("lowerleg01.L", "l_hip", "l_knee"),
    "lowerleg01.L": ("foot.L", "l_knee", "l_ankle"),
    "foot.L": ("toe3-1.L", "l_ankle", "l_toe_tip"),
    "upperleg01.R": ("lowerleg01.R", "r_hip", "r_knee"),
    "lowerleg01.R": ("foot.R", "r_knee", "r_ankle"),
    "foot.R": ("toe3-1.R", "r_ankle", "r_toe_tip"),
    "upperarm01.L": ("lowerarm01.L", "l_shoulder", "l_elbow"),
    "lowerarm01.L": ("wrist.L", "l_elbow", "l_wrist"),
    "wrist.L": ("finger3-1.L", "l_wrist", "l_hand_tip"),
    "upperarm01.R": ("lowerarm01.R", "r_shoulder", "r_elbow"),
    "lowerarm01.R": ("wrist.R", "r_elbow", "r_wrist"),
    "wrist.R": ("finger3-1.R", "r_wrist", "r_hand_tip"),
}
# The segment wrist -> middle finger base is about 0.44 of wrist -> fingertip on Anny; the
# skeleton's hand tip is a fingertip, and only its direction is used.


@dataclass
class Reference:
    """The reference mesh in its rest pose, and how its vertices follow the full model.

    ``map_faces``/``map_bary``: each vertex is a barycentric point of a triangle of the
    full Anny mesh (identity when not decimated), so posing the full model poses it.
    """

    shape: list
    vertices: np.ndarray
    faces: np.ndarray
    parts: np.ndarray
    map_faces: np.ndarray | None = None
    map_bary: np.ndarray | None = None

    def follow(self, full_vertices: np.ndarray) -> np.ndarray:
        """This mesh's vertices on a posed full-resolution Anny mesh."""
        if self.map_faces is None:
            return full_vertices
        tri = body_mod.rig().faces[self.map_faces]
        return np.einsum("nk,nkd->nd", self.map_bary, full_vertices[tri])


@dataclass
class Aligned:
    vertices: np.ndarray
    faces: np.ndarray
    parts: np.ndarray
    joints: dict
    params: dict  # body-model pose (shape, body_pose, ...)
    scale: float
    rotation: np.ndarray  # (3, 3) body frame -> world
    translation: np.ndarray


def make_reference(shape=None, faces: int | None = None) -> Reference:
    """The reference body at a phenotype (6 values 0..1, neutral by default), rest pose.

    ``faces``: decimate (quadric, Open3D) to about that many triangles; part labels
    are carried over, and cleaned so that every part is one connected piece. Made once
    per process for each (phenotype, faces); each call returns its own copy.
    """
    shape = tuple([0.5] * 6 if shape is None else [float(x) for x in shape])
    r = _make_reference(shape, faces)
    return Reference(
        list(r.shape),
        r.vertices.copy(),
        r.faces.copy(),
        r.parts.copy(),
        None if r.map_faces is None else r.map_faces.copy(),
        None if r.map_bary is None else r.map_bary.copy(),
    )


@lru_cache(maxsize=4)
def _make_reference(shape: tuple, faces: int | None) -> Reference:
    """The reference, from the on-disk cache (:mod:`avatar_steps.cache`) when an earlier process
    made it: keyed by the phenotype, the face count and the body model data's digest."""
    from avatar_steps import cache

    digest = cache.key("reference", shape, faces, cache.anny_digest(body_mod.anny_model_path()))
    a = cache.load("reference", digest, mmap=False)
    if a is not None and {"vertices", "faces", "parts"} <= set(a):
        mf, mb = a.get("map_faces"), a.get("map_bary")
        return Reference(list(shape), a["vertices"], a["faces"], a["parts"], mf, mb)
    ref = _build_reference(shape, faces)
    arrays = {"vertices": ref.vertices, "faces": ref.faces, "parts": ref.parts}
    if ref.map_faces is not None:
        arrays.update(map_faces=ref.map_faces, map_bary=ref.map_bary)
    cache.store("reference", digest, arrays)
    return ref


def _build_reference(shape: tuple, faces: int | None) -> Reference:
    shape = list(shape)
    posed = body_mod.pose_body(shape)
    rig = body_mod.rig()
    tris, parts = rig.faces, rig.parts
    V = posed.vertices
    if faces is None or faces >= len(tris):
        return Reference(shape, V, tris.copy(), clean_parts(tris, parts.copy()))
    import open3d as o3d

    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V), o3d.utility.Vector3iVector(tris))
    dec = mesh.simplify_quadric_decimation(int(faces))
    dec.remove_unreferenced_vertices()
    Vd = np.asarray(dec.vertices)
    Fd = np.asarray(dec.triangles).astype(np.int64)
    # Each decimated vertex as a barycentric point of the closest full-mesh triangle.
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(V.astype(np.float32)), o3d.core.Tensor(tris.astype(np.uint32)))
    ans = scene.compute_closest_points(o3d.core.Tensor(Vd.astype(np.float32)))
    fid = ans["primitive_ids"].numpy().astype(np.int64)
    uv = ans["primitive_uvs"].numpy().astype(np.float64)
    bary = np.stack([1 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], axis=1)
    corner = tris[fid][np.arange(len(fid)), np.argmax(bary, axis=1)]
    ref = Reference(shape, Vd, Fd, parts[corner], fid, bary)
    ref.vertices = ref.follow(V)
    ref.parts = clean_parts(Fd, ref.parts)
    return ref


def clean_parts(faces: np.ndarray, parts: np.ndarray) -> np.ndarray:
    """Make every body part one connected piece: islands join the part around them.

    Skinning-weight labels leave a few stray vertices (a torso vertex inside the
    upper arm); each island smaller than its part's main piece takes the label
    most common among its neighbours, until none is left.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(parts)
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    parts = parts.copy()
    for _ in range(10):
        same = parts[e[:, 0]] == parts[e[:, 1]]
        g = coo_matrix((np.ones(same.sum()), (e[same, 0], e[same, 1])), shape=(n, n))
        ncomp, comp = connected_components(g, directed=False)
        size = np.bincount(comp, minlength=ncomp)
        # The main piece of each part: its largest component.
        main = {}
        for c in np.argsort(-size):
            main.setdefault(int(parts[np.argmax(comp == c)]), int(c))
        island = ~np.isin(comp, list(main.values()))
        if not island.any():
            return parts
        # Vote: each island vertex takes the commonest label of its non-island neighbours.
        a, b = e[:, 0], e[:, 1]
        votes = np.zeros((n, len(body_mod.PARTS)))
        for x, y in ((a, b), (b, a)):
            ok = island[x] & ~island[y]
            np.add.at(votes, (x[ok], parts[y[ok]]), 1)
        # Spread over the island: a whole component takes its summed vote.
        cv = np.zeros((ncomp, len(body_mod.PARTS)))
        np.add.at(cv, comp[island], votes[island])
        has = cv.sum(1) > 0
        newlab = np.argmax(cv, axis=1)
        fix = island & has[comp]
        parts[fix] = newlab[comp[fix]]
    return parts


def _frame(left: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Orthonormal body frame [left, up, forward] as columns (Gram-Schmidt, up kept)."""
    up = up / np.linalg.norm(up)
    left = left - up * np.dot(left, up)
    left = left / np.linalg.norm(left)
    return np.stack([left, up, np.cross(left, up)], axis=1)


@lru_cache(maxsize=8)
def _rest_joints(shape: tuple):
    """The reference's HAnim joints in its rest pose (read-only) and its height: the same for
    every alignment of it (the pose check and the search align it several times)."""
    rest = body_mod.pose_body(list(shape))
    rj = body_mod.hanim_joints(rest.transforms, rest.vertices)
    for v in rj.values():
        v.setflags(write=False)
    return rj, float(rj["head_top"][1] - rest.vertices[:, 1].min())


def align(ref: Reference, joints: dict, height: float | None = None) -> Aligned:
    """Pose, scale and place the reference onto a skeleton (HAnim joints, world metres).

    ``height``: the subject's height (floor to head top); without it the scale is
    the ratio of the legs' and spine's summed segment lengths.
    """
    J = {k: np.asarray(v, float) for k, v in joints.items()}
    rj, ref_height = _rest_joints(tuple(map(float, ref.shape)))
    if height is not None:
        scale = height / ref_height
    else:
        # Without a height: the ratio of the summed lengths of the legs' and the spine's
        # segments, which does not change with the pose.
        chain = [
            ("l_hip", "l_knee"),
            ("l_knee", "l_ankle"),
            ("r_hip", "r_knee"),
            ("r_knee", "r_ankle"),
            ("HumanoidRoot", "vc7"),
            ("vc7", "skullbase"),
            ("skullbase", "head_top"),
        ]
        scale = sum(np.linalg.norm(J[b] - J[a]) for a, b in chain) / sum(
            np.linalg.norm(rj[b] - rj[a]) for a, b in chain
        )
    # The pelvis: hips' line and lower spine of the subject against the reference's own.
    Rs = _frame(J["l_hip"] - J["r_hip"], J["vl1"] - J["HumanoidRoot"])
    Rr = _frame(rj["l_hip"] - rj["r_hip"], rj["vl1"] - rj["HumanoidRoot"])
    Rg = Rs @ Rr.T
    # Target directions in the reference's own (unplaced) frame.
    directions = {}
    for bone, (child, a, b) in LIMB_BONES.items():
        if a in J and b in J:
            d = Rg.T @ (J[b] - J[a])
            if np.linalg.norm(d) > 1e-6:
                directions[bone] = (child, d)
    if "spine03" in directions and "l_shoulder" in J and "r_shoulder" in J:
        directions["spine03"] = (
            *directions["spine03"],
            ("upperarm01.L", "upperarm01.R", Rg.T @ (J["l_shoulder"] - J["r_shoulder"])),
        )
    posed = body_mod.pose_body(ref.shape, directions=directions)
    pj = body_mod.hanim_joints(posed.transforms, posed.vertices)
    root = pj["HumanoidRoot"]
    t = J["HumanoidRoot"] - scale * Rg @ root

    def place(X):
        return scale * X @ Rg.T + t

    V = place(ref.follow(posed.vertices))
    aj = {k: place(v) for k, v in pj.items()}
    return Aligned(V, ref.faces, ref.parts, aj, posed.params, float(scale), Rg, t)


def silhouette_iou(a: np.ndarray, b: np.ndarray) -> float:
    u = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / u) if u else 0.0


PART_COLORS = np.array(
    [
        [230, 190, 150],
        [200, 150, 120],
        [70, 110, 180],
        [220, 80, 60],
        [60, 170, 90],
        [240, 150, 60],
        [80, 190, 190],
        [200, 200, 80],
        [150, 90, 200],
        [120, 60, 40],
        [40, 90, 60],
        [180, 120, 80],
        [90, 140, 60],
        [60, 60, 60],
        [110, 110, 110],
    ],
    np.uint8,
)


@dataclass
class ReferenceView:
    """One rendering of the aligned reference: silhouette, part id (-1 off the body),
    camera depth in metres (inf off the body), triangle and nearest-vertex id (-1 off)."""

    mask: np.ndarray
    part: np.ndarray
    depth: np.ndarray
    face: np.ndarray
    vertex: np.ndarray


def render_views(vertices, faces, parts, cameras, nearest: bool = True) -> list:
    """Render the aligned reference from every camera (one GL context, one set of buffers).

    ``nearest``: also the nearest vertex per pixel (the stage's files keep it; the mapping
    itself needs only the parts and the depth)."""
    r = MeshRenderer(vertices, faces, PART_COLORS[parts], parts)
    out = []
    for cam in cameras:
        g = r.render(cam, shade=False, need=("label", "depth", "face"))
        out.append(
            ReferenceView(
                g.mask, g.label, g.depth, g.face, nearest_vertex(g, cam, vertices, faces) if nearest else None
            )
        )
    r.release()
    return out


def silhouettes(vertices, faces, cameras) -> list:
    """The mesh's silhouette (H, W) bool in every camera (one renderer, no per-pixel extras)."""
    r = MeshRenderer(vertices, faces)
    out = [r.render(cam, shade=False, need=("mask",)).mask for cam in cameras]
    r.release()
    return out


def nearest_vertex(g, cam, vertices, faces) -> np.ndarray:
    """Per pixel, the vertex of the front triangle nearest to the surface point seen there."""
    vid = np.full(g.face.shape, -1, np.int32)
    rows, cols = np.nonzero(g.mask)
    if len(rows) == 0:
        return vid
    z = g.depth[rows, cols].astype(np.float64)
    Kinv = np.linalg.inv(cam.K)
    xc = (np.stack([cols, rows, np.ones_like(rows)], 1).astype(np.float64) @ Kinv.T) * z[:, None]
    X = (xc - cam.t) @ cam.R  # camera to world: R^T (x - t)
    tri = faces[g.face[rows, cols]]
    d = np.linalg.norm(vertices[tri] - X[:, None, :], axis=2)
    vid[rows, cols] = tri[np.arange(len(tri)), np.argmin(d, axis=1)]
    return vid
