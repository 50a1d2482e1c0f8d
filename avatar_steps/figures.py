"""Figures of the pose stage for reports: the paper's figures 14 and 6.

Plain matplotlib (Agg), PNG at 150 dpi; world frame, metres.
"""

from __future__ import annotations

import numpy as np

from avatar_steps.hull import Grid
from avatar_steps.render import MeshRenderer


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def hull_centroids(
    occupancy: np.ndarray, grid: Grid, centroids: np.ndarray, skeleton: dict | None, path, title: str = ""
) -> None:
    """Figure 14: hull voxels as light grey dots, slice centroids in black, the skeleton in red.

    Two orthographic panels, front (X, Y) and side (Z, Y).
    """
    plt = _plt()
    idx = np.argwhere(occupancy)
    rng = np.random.default_rng(0)
    if len(idx) > 40000:
        idx = idx[rng.choice(len(idx), 40000, replace=False)]
    P = grid.origin + (idx + 0.5) * grid.voxel_size
    fig, axes = plt.subplots(1, 2, figsize=(7, 6), sharey=True)
    for ax, (a, name) in zip(axes, ((0, "X (m), front view"), (2, "Z (m), side view"))):
        ax.scatter(P[:, a], P[:, 1], s=0.5, c="0.8", linewidths=0)
        ax.scatter(centroids[:, a], centroids[:, 1], s=2, c="k", linewidths=0)
        if skeleton:
            J = skeleton["joints"]
            for p, c in skeleton["limbs"]:
                if p in J and c in J:
                    ax.plot([J[p][a], J[c][a]], [J[p][1], J[c][1]], "r-", lw=1.5)
            Q = np.array(list(J.values()))
            ax.scatter(Q[:, a], Q[:, 1], s=8, c="r", zorder=3)
        ax.set_xlabel(name)
        ax.set_aspect("equal")
    axes[0].set_ylabel("Y (m)")
    fig.suptitle(title or "visual hull, slice centroids and skeleton")
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


def slice_ellipses(
    centroids: np.ndarray,
    orientation: np.ndarray,
    alpha: np.ndarray,
    beta: np.ndarray,
    path,
    every: int = 3,
    title: str = "",
) -> None:
    """Figure 6: stacks of Y slices with each blob's fitting ellipse and centroid (3D view)."""
    plt = _plt()
    fig = plt.figure(figsize=(6, 7))
    ax = fig.add_subplot(projection="3d")
    t = np.linspace(0, 2 * np.pi, 40)
    ys = np.unique(np.round(centroids[:, 1], 6))
    keep = set(ys[:: max(1, every)].tolist())
    for c, phi, a, b in zip(centroids, orientation, alpha, beta):
        if round(c[1], 6) not in keep:
            continue
        u = a * np.cos(t)
        v = b * np.sin(t)
        x = c[0] + u * np.cos(phi) - v * np.sin(phi)
        z = c[2] + u * np.sin(phi) + v * np.cos(phi)
        ax.plot(x, z, np.full_like(x, c[1]), lw=0.6, color="tab:blue")
    ax.scatter(centroids[:, 0], centroids[:, 2], centroids[:, 1], s=2, c="k")
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Z (m)")
    ax.set_zlabel("Y (m)")
    lo, hi = centroids.min(0), centroids.max(0)
    r = (hi - lo).max() / 2
    m = (hi + lo) / 2
    ax.set_xlim(m[0] - r, m[0] + r)
    ax.set_ylim(m[2] - r, m[2] + r)
    ax.set_zlim(m[1] - r, m[1] + r)
    ax.view_init(elev=15, azim=-60)
    ax.set_title(title or "slices and their fitting ellipses")
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


def side_by_side(top: list, bottom: list, labels: list, path, title: str = "", rows=("subject", "reference")) -> None:
    """Figure 15: one column per view, the subject's image above, the reference's parts below."""
    plt = _plt()
    n = len(top)
    fig, axes = plt.subplots(2, n, figsize=(max(1.4 * n, 4.0), 5.6), squeeze=False)
    for k in range(n):
        for r, img in enumerate((top[k], bottom[k])):
            ax = axes[r, k]
            ax.imshow(img)
            ax.set_xticks([])
            ax.set_yticks([])
        axes[0, k].set_title(labels[k], fontsize=8)
    axes[0, 0].set_ylabel(rows[0])
    axes[1, 0].set_ylabel(rows[1])
    fig.suptitle(title, fontsize=9 if n < 4 else 12)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


def error_map(vertices, faces, distance_m, cameras, path, title: str = "", vmax_m: float = 0.03) -> None:
    """The avatar coloured by each vertex's distance to the truth (mm), rendered from each camera."""
    plt = _plt()

    cmap = plt.get_cmap("viridis")
    colors = cmap(np.clip(distance_m / vmax_m, 0, 1))[:, :3]
    r = MeshRenderer(vertices, faces, colors)
    imgs = [r.render(c, ambient=0.6).rgb for c in cameras]
    n = len(imgs)
    fig, axes = plt.subplots(1, n, figsize=(1.4 * n + 1.0, 3.4), squeeze=False)
    for ax, img, c in zip(axes[0], imgs, cameras):
        ax.imshow(img)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(c.id, fontsize=8)
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0, vmax_m * 1000))
    fig.colorbar(sm, ax=axes[0].tolist(), label="distance to truth (mm)", shrink=0.8)
    fig.suptitle(title)
    fig.savefig(path, dpi=150)
    plt.close(fig)
