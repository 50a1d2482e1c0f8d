"""The animatable avatar: a skinned glTF 2.0 binary (Y up, metres), written with pygltflib.

The skeleton is the HAnim one of docs/conventions.md, its joints at the avatar's own
(aligned) joint positions, which are the bind pose: each joint node carries its
offset from its parent and no rotation, and each inverse bind matrix is the
translation by minus the joint's position. The hierarchy follows the reference
rig (:func:`hanim_parents`): the shoulders hang from ``vl1`` as Anny's
clavicles hang from its upper spine, the hips from ``sacroiliac``. Skin
weights come from the reference body: each MakeHuman bone's weight goes to the
HAnim joint that moves it (its nearest ancestor, itself included, among
:data:`avatar_steps.body.HANIM_TO_BONE`), then the four strongest joints of
each vertex are kept and renormalised.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from avatar_steps import body as body_mod
from avatar_steps.io import atomic_path
from avatar_steps.render import vertex_normals

JOINT_ORDER = [
    "HumanoidRoot",
    "sacroiliac",
    "l_hip",
    "l_knee",
    "l_ankle",
    "r_hip",
    "r_knee",
    "r_ankle",
    "vl1",
    "vc7",
    "skullbase",
    "l_shoulder",
    "l_elbow",
    "l_wrist",
    "r_shoulder",
    "r_elbow",
    "r_wrist",
]


def hanim_of_bones() -> np.ndarray:
    """For every MakeHuman bone, the index in :data:`JOINT_ORDER` of the HAnim joint that moves it."""
    rig = body_mod.rig()
    names, parents = rig.names, rig.parents
    bone_to_joint = {b: JOINT_ORDER.index(h) for h, b in body_mod.HANIM_TO_BONE.items()}
    out = np.zeros(len(names), int)
    for i in range(len(names)):
        j = i
        while j >= 0 and names[j] not in bone_to_joint:
            j = parents[j]
        out[i] = bone_to_joint[names[j]] if j >= 0 else JOINT_ORDER.index("sacroiliac")
    return out


def hanim_parents() -> dict:
    """Parent joint of each HAnim joint, from the rig; HumanoidRoot is the root above sacroiliac."""
    rig = body_mod.rig()
    names, parents = rig.names, rig.parents
    idx = {n: i for i, n in enumerate(names)}
    of_bone = hanim_of_bones()
    out = {"HumanoidRoot": None, "sacroiliac": "HumanoidRoot"}
    for h, b in body_mod.HANIM_TO_BONE.items():
        if h == "sacroiliac":
            continue
        p = parents[idx[b]]
        out[h] = JOINT_ORDER[of_bone[p]]
    return out


def skin_weights(map_faces=None, map_bary=None, k: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """(joints (N, k) uint16, weights (N, k) float32 summing to 1) for the reference's vertices."""
    m = body_mod.model()
    W = np.asarray(m.skin_weights)  # (13718, bones)
    of_bone = hanim_of_bones()
    J = np.zeros((W.shape[0], len(JOINT_ORDER)))
    for j in range(len(JOINT_ORDER)):
        J[:, j] = W[:, of_bone == j].sum(axis=1)
    if map_faces is not None:
        tri = body_mod.rig().faces[map_faces]
        J = np.einsum("nk,nkj->nj", map_bary, J[tri])
    top = np.argsort(-J, axis=1)[:, :k]
    w = np.take_along_axis(J, top, axis=1)
    w = (w / np.maximum(w.sum(axis=1, keepdims=True), 1e-12)).astype(np.float32)
    # glTF: a joint index whose weight is zero should be 0 (validators warn otherwise).
    top[w == 0] = 0
    return top.astype(np.uint16), w


@dataclass
class SkinnedAvatar:
    vertices: np.ndarray  # (N, 3) bind pose
    faces: np.ndarray
    colors: np.ndarray  # (N, 3) uint8
    joint_names: list
    joint_positions: np.ndarray  # (J, 3) bind pose, world
    parents: list  # index of each joint's parent, -1 for the root
    joints: np.ndarray  # (N, 4)
    weights: np.ndarray  # (N, 4)
    atlas: object = None  # texture.Atlas, its first N vertices the mesh's (None: vertex colours only)
    texture: np.ndarray | None = None  # (S, S, 3) uint8, the base colour over the atlas


def _png(image: np.ndarray) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".png", np.ascontiguousarray(image[..., ::-1]))
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
        raise RuntimeError("could not encode the texture as PNG")
    return buf.tobytes()


def write_glb(path, av: SkinnedAvatar) -> None:
    """Write ``av`` as a skinned glTF 2.0 binary (.glb) through pygltflib, atomically.

    With a texture: the atlas's vertices (the mesh's first, then the copies a chart seam
    makes, listed in the primitive's ``extras.seam_vertices``), TEXCOORD_0 and the texture as a
    PNG inside the binary (the material's baseColorTexture); COLOR_0 is left out, since glTF
    multiplies it into the base colour. Without one: COLOR_0, the vertex colours.
    """
    import pygltflib as g

    textured = av.texture is not None and av.atlas is not None
    keep = av.atlas.vertex if textured else np.arange(len(av.vertices))
    faces = av.atlas.faces if textured else av.faces
    V = av.vertices[keep].astype(np.float32)
    N = vertex_normals(av.vertices, av.faces)[keep].astype(np.float32)
    N[np.linalg.norm(N, axis=1) < 0.5] = (
        0,
        1,
        0,
    )  # a vertex no triangle uses (a skirt layer's hidden body): glTF wants unit normals
    IDX = faces.astype(np.uint32).ravel()
    JN = av.joints[keep].astype(np.uint16)
    WT = av.weights[keep].astype(np.float32)
    ibm = np.tile(np.eye(4, dtype=np.float32), (len(av.joint_names), 1, 1))
    ibm[:, :3, 3] = -av.joint_positions
    # glTF matrices are column-major: the transpose's bytes.
    IBM = np.ascontiguousarray(ibm.transpose(0, 2, 1)).astype(np.float32)
    if textured:
        extra = (av.atlas.uv.astype(np.float32), g.ARRAY_BUFFER)
    else:
        extra = (np.hstack([av.colors, np.full((len(V), 1), 255, np.uint8)]).astype(np.uint8), g.ARRAY_BUFFER)
    chunks = [(V, g.ARRAY_BUFFER), (N, g.ARRAY_BUFFER), extra, (JN, g.ARRAY_BUFFER), (WT, g.ARRAY_BUFFER)]
    chunks += [(IDX, g.ELEMENT_ARRAY_BUFFER), (IBM, None)]
    blob = b""
    views = []
    for arr, target in chunks + ([(_png(av.texture), None)] if textured else []):
        pad = (-len(blob)) % 4
        blob += b"\x00" * pad
        data = arr if isinstance(arr, bytes) else arr.tobytes()
        views.append(g.BufferView(buffer=0, byteOffset=len(blob), byteLength=len(data), target=target))
        blob += data
    blob += b"\x00" * ((-len(blob)) % 4)
    acc = [
        g.Accessor(
            bufferView=0, componentType=g.FLOAT, count=len(V), type=g.VEC3, min=V.min(0).tolist(), max=V.max(0).tolist()
        ),
        g.Accessor(bufferView=1, componentType=g.FLOAT, count=len(V), type=g.VEC3),
        g.Accessor(bufferView=2, componentType=g.FLOAT, count=len(V), type=g.VEC2)
        if textured
        else g.Accessor(bufferView=2, componentType=g.UNSIGNED_BYTE, count=len(V), type=g.VEC4, normalized=True),
        g.Accessor(bufferView=3, componentType=g.UNSIGNED_SHORT, count=len(V), type=g.VEC4),
        g.Accessor(bufferView=4, componentType=g.FLOAT, count=len(V), type=g.VEC4),
        g.Accessor(bufferView=5, componentType=g.UNSIGNED_INT, count=len(IDX), type=g.SCALAR),
        g.Accessor(bufferView=6, componentType=g.FLOAT, count=len(av.joint_names), type=g.MAT4),
    ]
    attrs = g.Attributes(POSITION=0, NORMAL=1, JOINTS_0=3, WEIGHTS_0=4)
    pbr = g.PbrMetallicRoughness(metallicFactor=0.0, roughnessFactor=1.0)
    more = {}
    if textured:
        attrs.TEXCOORD_0 = 2
        pbr.baseColorTexture = g.TextureInfo(index=0)
        more = {
            "images": [g.Image(bufferView=7, mimeType="image/png")],
            "samplers": [
                g.Sampler(
                    magFilter=g.LINEAR, minFilter=g.LINEAR_MIPMAP_LINEAR, wrapS=g.CLAMP_TO_EDGE, wrapT=g.CLAMP_TO_EDGE
                )
            ],
            "textures": [g.Texture(sampler=0, source=0)],
        }
    else:
        attrs.COLOR_0 = 2
    prim = g.Primitive(attributes=attrs, indices=5, material=0)
    if textured:
        prim.extras = {"seam_vertices": [int(x) for x in av.atlas.vertex[len(av.vertices) :]]}
    nj = len(av.joint_names)
    nodes = [g.Node(name="avatar", mesh=0, skin=0)]
    for j, name in enumerate(av.joint_names):
        p = av.parents[j]
        t = av.joint_positions[j] - (av.joint_positions[p] if p >= 0 else 0.0)
        children = [1 + c for c in range(nj) if av.parents[c] == j]
        nodes.append(g.Node(name=name, translation=[float(x) for x in t], children=children or None))
    root = 1 + av.parents.index(-1)
    gltf = g.GLTF2(
        asset=g.Asset(version="2.0", generator="avatar_steps"),
        scene=0,
        scenes=[g.Scene(nodes=[0, root])],
        nodes=nodes,
        meshes=[g.Mesh(name="avatar", primitives=[prim])],
        materials=[
            g.Material(name="texture" if textured else "vertex colours", doubleSided=True, pbrMetallicRoughness=pbr)
        ],
        skins=[g.Skin(name="HAnim", joints=[1 + j for j in range(nj)], inverseBindMatrices=6, skeleton=root)],
        accessors=acc,
        bufferViews=views,
        buffers=[g.Buffer(byteLength=len(blob))],
        **more,
    )
    gltf.set_binary_blob(blob)
    with atomic_path(path) as tmp:
        gltf.save_binary(str(tmp))


def write_obj(path, vertices, faces, atlas, texture_name: str) -> None:
    """``path`` (.obj) and its .mtl beside it through trimesh: the atlas's vertices and texture
    coordinates (OBJ's v up), one material whose map_Kd is ``texture_name`` (a PNG the caller
    writes beside them). Written atomically, the .mtl first."""
    import trimesh
    from PIL import Image
    from trimesh.exchange.obj import export_obj

    path = Path(path)
    uv = atlas.uv.astype(np.float64)
    mesh = trimesh.Trimesh(vertices=np.asarray(vertices)[atlas.vertex], faces=atlas.faces, process=False)
    mat = trimesh.visual.material.SimpleMaterial(
        image=Image.new("RGB", (1, 1)),
        name=Path(texture_name).stem,
        diffuse=[255, 255, 255, 255],
        ambient=[255, 255, 255, 255],
        specular=[0, 0, 0, 255],
    )
    mesh.visual = trimesh.visual.TextureVisuals(uv=np.c_[uv[:, 0], 1.0 - uv[:, 1]], material=mat)
    mtl = path.with_suffix(".mtl")
    text, files = export_obj(mesh, include_normals=True, include_color=False, return_texture=True, mtl_name=mtl.name)
    with atomic_path(mtl) as tmp:
        tmp.write_bytes(files[mtl.name])
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def read_glb(path) -> tuple:
    """Load a .glb written by :func:`write_glb`: (SkinnedAvatar, ibm (J, 4, 4), pygltflib.GLTF2)."""
    import pygltflib as g

    gl = g.GLTF2().load(str(path))
    blob = gl.binary_blob()

    def arr(i, dtype, width):
        a = gl.accessors[i]
        v = gl.bufferViews[a.bufferView]
        return np.frombuffer(blob, dtype, count=a.count * width, offset=v.byteOffset + (a.byteOffset or 0)).reshape(
            a.count, width
        )

    prim = gl.meshes[0].primitives[0]
    V = arr(prim.attributes.POSITION, np.float32, 3).astype(np.float64)
    JN = arr(prim.attributes.JOINTS_0, np.uint16, 4).astype(int)
    WT = arr(prim.attributes.WEIGHTS_0, np.float32, 4).astype(np.float64)
    F = arr(prim.indices, np.uint32, 1).reshape(-1, 3).astype(np.int64)
    atlas = tex = None
    if prim.attributes.TEXCOORD_0 is not None:
        # The mesh's own vertices come first; the seam copies after them name their vertex.
        from avatar_steps.texture import Atlas

        seam = np.asarray((prim.extras or {}).get("seam_vertices", []), np.int64)
        n = len(V) - len(seam)
        atlas = Atlas(np.r_[np.arange(n), seam], F, arr(prim.attributes.TEXCOORD_0, np.float32, 2).copy())
        F = atlas.vertex[F]
        V, JN, WT = V[:n], JN[:n], WT[:n]
        tex = _texture_of(gl, blob)
    if prim.attributes.COLOR_0 is not None:
        C = arr(prim.attributes.COLOR_0, np.uint8, 4)[:, :3].copy()
    elif tex is not None:  # the texture at each vertex's first texture coordinate
        from avatar_steps.texture import sample

        S = tex.shape[0]
        c = sample(tex, atlas.uv[: len(V), 0] * S - 0.5, atlas.uv[: len(V), 1] * S - 0.5)
        C = np.clip(np.rint(c), 0, 255).astype(np.uint8)
    else:
        C = np.full((len(V), 3), 200, np.uint8)
    skin = gl.skins[0]
    ibm = arr(skin.inverseBindMatrices, np.float32, 16).reshape(-1, 4, 4).transpose(0, 2, 1).astype(np.float64)
    node_ids = skin.joints
    names = [gl.nodes[i].name for i in node_ids]
    parents = []
    for i in node_ids:
        par = [k for k, nd in enumerate(gl.nodes) if nd.children and i in nd.children]
        parents.append(node_ids.index(par[0]) if par and par[0] in node_ids else -1)
    pos = np.zeros((len(names), 3))
    for j, i in enumerate(node_ids):
        t = np.asarray(gl.nodes[i].translation or [0, 0, 0], float)
        pos[j] = t + (pos[parents[j]] if parents[j] >= 0 else 0.0)
    return SkinnedAvatar(V, F, C, names, pos, parents, JN, WT, atlas, tex), ibm, gl


def _texture_of(gl, blob: bytes):
    """The base colour texture of a glTF's first material, (S, S, 3) uint8 RGB, or None."""
    import cv2

    info = gl.materials[0].pbrMetallicRoughness.baseColorTexture if gl.materials else None
    if info is None:
        return None
    v = gl.bufferViews[gl.images[gl.textures[info.index].source].bufferView]
    img = cv2.imdecode(np.frombuffer(blob, np.uint8, count=v.byteLength, offset=v.byteOffset or 0), cv2.IMREAD_COLOR)
    return None if img is None else np.ascontiguousarray(img[..., ::-1])


def pose_vertices(av: SkinnedAvatar, ibm: np.ndarray, rotations: dict) -> tuple[np.ndarray, np.ndarray]:
    """Linear blend skinning: vertices and joint positions after turning joints.

    ``rotations``: joint name -> (3, 3) rotation in world axes about the joint (applied
    after its parents', as the joint node's local rotation in the bind frame).
    """
    n = len(av.joint_names)
    G = np.zeros((n, 4, 4))
    for j in range(n):  # parents come before children in JOINT_ORDER
        L = np.eye(4)
        p = av.parents[j]
        L[:3, 3] = av.joint_positions[j] - (av.joint_positions[p] if p >= 0 else 0.0)
        if av.joint_names[j] in rotations:
            L[:3, :3] = rotations[av.joint_names[j]]
        G[j] = (G[p] @ L) if p >= 0 else L
    M = G @ ibm  # (J, 4, 4)
    Vh = np.c_[av.vertices, np.ones(len(av.vertices))]
    per = np.einsum("nkij,nj->nki", M[av.joints], Vh)[..., :3]
    return (per * av.weights[..., None]).sum(axis=1), G[:, :3, 3]
