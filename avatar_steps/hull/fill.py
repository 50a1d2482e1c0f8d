"""The paper's 3D hole filling: cavities not connected to the outside become inside."""

from __future__ import annotations

import numpy as np


# ---------------------------------------------------------------- hole filling
def fill_holes(occupancy: np.ndarray) -> np.ndarray:
    """The paper's 3D hole filling: cavities not connected to the outside become inside.

    Empty components (6-connected, as ``binary_fill_holes``) that touch the box's border
    are outside; the others are filled. Two steps keep this cheap at 512^3 without
    changing the result:

    - only the bounding box of the occupancy plus a one-voxel border is examined: every
      empty voxel beyond it sees the grid's border along a straight empty line, and the
      (empty, connected) ring joins them all, so a component of the crop touches the
      crop's border exactly when its component in the whole grid touches the grid's;
    - large crops are labelled by blocks of 4^3 voxels (``_cavities_by_blocks``), which
      gives the same components as labelling every voxel.
    """
    out = np.array(occupancy, dtype=bool, copy=True)
    fill_holes_inplace(out)
    return out


def fill_holes_inplace(occ: np.ndarray) -> None:
    from scipy.ndimage import label

    if occ.ndim != 3 or not occ.any():
        return
    # Bounding box of the occupancy, grown by one voxel.
    xs = np.flatnonzero(occ.reshape(occ.shape[0], -1).any(axis=1))
    yz = occ.any(axis=0)
    ys, zs = np.flatnonzero(yz.any(axis=1)), np.flatnonzero(yz.any(axis=0))
    crop = tuple(slice(max(int(a[0]) - 1, 0), int(a[-1]) + 2) for a in (xs, ys, zs))
    size = np.array([s.stop - s.start for s in crop])
    if np.prod(size) <= _FILL_DIRECT:
        lab, n = label(~occ[crop])
        if n == 0:
            return
        border = np.concatenate([lab[[0, -1]].ravel(), lab[:, [0, -1]].ravel(), lab[:, :, [0, -1]].ravel()])
        outside = np.zeros(n + 1, bool)
        outside[border] = True
        outside[0] = True  # occupied
        if not outside.all():
            occ[crop] |= ~outside[lab]
        return
    # Padded with empty voxels to whole blocks: that only adds voxels next to the border.
    padded = np.zeros(tuple(-(-size // 4) * 4), bool)
    padded[: size[0], : size[1], : size[2]] = occ[crop]
    cavity = _cavities_by_blocks(padded)
    if cavity is not None:
        occ[crop] |= cavity[: size[0], : size[1], : size[2]]


_FILL_DIRECT = 1 << 21  # crops up to this many voxels are labelled directly


def _cavities_by_blocks(occ: np.ndarray, b: int = 4):
    """Empty voxels of ``occ`` not connected to its border (6-connected), or None if none.

    ``occ``'s shape is a multiple of ``b`` = 4. Empty blocks of ``b``^3 voxels are
    labelled on the block grid; the empty voxels of mixed blocks (some voxels
    occupied) are labelled within their block. Each of those components is a node of
    a graph, joined to another where the two meet across a shared block face (a full
    block holds no empty voxel), and node 0, the outside, is joined to every component
    on the border. The graph's components are those of the empty voxels.
    """
    from scipy.ndimage import generate_binary_structure, label
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    nb = np.array(occ.shape) // b
    assert b == 4 and np.all(nb * b == occ.shape)
    p = np.ascontiguousarray(occ)
    words = p.view(np.uint32).reshape(nb[0], b, nb[1], b, nb[2])  # b = 4 voxels along z per word
    any_b = np.bitwise_or.reduce(np.bitwise_or.reduce(words, axis=3), axis=1) != 0
    all_b = np.bitwise_and.reduce(np.bitwise_and.reduce(words, axis=3), axis=1) == 0x01010101
    lab_e, n_e = label(~any_b)  # empty blocks, on the block grid
    mi = np.flatnonzero(any_b & ~all_b)  # mixed blocks
    m = len(mi)
    bi, bj, bk = np.unravel_index(mi, tuple(nb))
    st = np.zeros((3, 3, 3, 3), bool)
    st[1] = generate_binary_structure(3, 1)  # connected within a block only
    loc, n_l = label(~p.reshape(nb[0], b, nb[1], b, nb[2], b)[bi, :, bj, :, bk, :], structure=st)  # (m, b, b, b)
    # Nodes: 0 outside, 1..n_l the pieces of mixed blocks, n_l + 1.. the empty-block components.
    lab_e_flat = lab_e.ravel()
    bid = np.full(int(np.prod(nb)), -1, np.int64)
    bid[mi] = np.arange(m)
    strides = np.array([nb[1] * nb[2], nb[2], 1])
    coords = (bi, bj, bk)
    src, dst = [], []

    def join(a, c):
        keep = (a > 0) & (c >= 0)
        # Faces mostly repeat one pair: keep only where a pair changes along the face.
        a, c = np.where(keep, a, 0), np.where(keep, c, -1)
        change = np.ones(a.shape, bool)
        change[:, 1:] = (a[:, 1:] != a[:, :-1]) | (c[:, 1:] != c[:, :-1])
        sel = keep & change
        src.append(a[sel])
        dst.append(c[sel])

    for d in range(3):
        first = loc.take(0, axis=1 + d).reshape(m, b * b)
        last = loc.take(b - 1, axis=1 + d).reshape(m, b * b)
        c = coords[d]
        for face, step, ok in ((last, 1, c + 1 < nb[d]), (first, -1, c > 0)):
            k = np.flatnonzero(ok)
            nbr = mi[k] + step * strides[d]
            if step == 1:  # mixed next to mixed: each pair once, from the lower block
                other = bid[nbr]
                mm = other >= 0
                partner = first[other[mm]]
                join(face[k[mm]], np.where(partner > 0, partner, -1))
            e = lab_e_flat[nbr]
            me = e > 0
            join(face[k[me]], np.broadcast_to((n_l + e[me])[:, None], (int(me.sum()), b * b)))
            edge = np.flatnonzero(~ok)  # a face on the border: the outside
            join(face[edge], np.zeros((len(edge), b * b), np.int64))
    # Empty blocks on the border are outside.
    faces = np.concatenate([lab_e[[0, -1]].ravel(), lab_e[:, [0, -1]].ravel(), lab_e[:, :, [0, -1]].ravel()])
    faces = np.unique(faces[faces > 0])
    src.append(n_l + faces)
    dst.append(np.zeros(len(faces), np.int64))
    a = np.concatenate(src).astype(np.int64)
    c = np.concatenate(dst).astype(np.int64)
    n = n_l + n_e + 1
    _, comp = connected_components(coo_matrix((np.ones(len(a), np.int8), (a, c)), shape=(n, n)), directed=False)
    cavity = comp != comp[0]
    if not cavity.any():
        return None
    out = np.zeros(p.shape, bool)
    o6 = out.reshape(nb[0], b, nb[1], b, nb[2], b)
    o6[bi, :, bj, :, bk, :] = cavity[loc]
    ce = np.flatnonzero((lab_e_flat > 0) & cavity[n_l + lab_e_flat])
    if len(ce):
        ei, ej, ek = np.unravel_index(ce, tuple(nb))
        o6[ei, :, ej, :, ek, :] = True
    return out
