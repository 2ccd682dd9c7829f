"""Matplotlib drawings of MVBB decompositions and box grasps (Fig. 6 / Fig. 10 analogues)."""

from __future__ import annotations

import numpy as np

from oac_drake.grasping.fit_split import BoxTree
from oac_drake.grasping.mvbb import OrientedBox

_COLORS = ["tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:cyan",
           "tab:pink", "tab:olive", "tab:brown", "tab:gray"]
_EDGES = [(0, 1), (0, 2), (0, 4), (1, 3), (1, 5), (2, 3), (2, 6), (3, 7), (4, 5), (4, 6),
          (5, 7), (6, 7)]


def draw_box(ax, box: OrientedBox, color="tab:red", lw=1.0, alpha=0.12):
    """Wireframe plus translucent faces of one box on a 3D axis."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    c = box.corners()
    for a, b in _EDGES:
        ax.plot(*c[[a, b]].T, color=color, lw=lw)
    faces = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
    ax.add_collection3d(Poly3DCollection([c[f] for f in faces], facecolor=color, alpha=alpha,
                                         edgecolor="none"))


def draw_tree(ax, points: np.ndarray, tree: BoxTree, max_points: int = 3000, title: str = ""):
    """Points coloured by their leaf box and the leaf boxes."""
    rng = np.random.default_rng(0)
    idx = rng.choice(len(points), min(max_points, len(points)), replace=False)
    leaves = list(tree.leaves)
    col = np.array([_COLORS[leaves.index(k) % len(_COLORS)] for k in tree.point_leaf[idx]])
    ax.scatter(*points[idx].T, s=0.6, c=col, depthshade=False)
    for k, i in enumerate(leaves):
        draw_box(ax, tree.box(int(i)), _COLORS[k % len(_COLORS)])
    lo, hi = points.min(0), points.max(0)
    mid, r = (lo + hi) / 2, (hi - lo).max() / 2
    ax.set_xlim(mid[0] - r, mid[0] + r)
    ax.set_ylim(mid[1] - r, mid[1] + r)
    ax.set_zlim(mid[2] - r, mid[2] + r)
    ax.set_box_aspect((1, 1, 1))
    ax.set_axis_off()
    if title:
        ax.set_title(title, fontsize=8)


def draw_grasp(ax, X_WG: np.ndarray, opening: float, color="k"):
    """The PG 70's boxes (housing and fingers) at a grasp pose."""
    from oac_drake.gripper import gripper_boxes_G

    for b in gripper_boxes_G(opening):
        box = OrientedBox(X_WG[:3, :3] @ b.center_G + X_WG[:3, 3], X_WG[:3, :3],
                          2 * b.half_extents)
        draw_box(ax, box, color, lw=0.8, alpha=0.05)


def decomposition_figure(shapes: dict, gains=(0.90, 0.94, 0.98), path=None, dpi=80):
    """Grid figure: one row per shape (``{name: points}``), one column per gain threshold.

    Returns a :class:`matplotlib.figure.Figure` made without pyplot and without switching the
    backend (it shows inline in a notebook); saved to ``path`` too if given."""
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the "3d" projection)
    from matplotlib.figure import Figure

    from oac_drake.grasping.fit_split import fit_and_split

    fig = Figure(figsize=(2.4 * len(gains), 2.4 * len(shapes)))
    for r, (name, pts) in enumerate(shapes.items()):
        for c, t in enumerate(gains):
            tree = fit_and_split(pts, gain=t)
            ax = fig.add_subplot(len(shapes), len(gains), r * len(gains) + c + 1, projection="3d")
            ax.view_init(elev=20, azim=-60)
            draw_tree(ax, pts, tree, title=f"{name}, t={t:.2f}: {tree.num_leaves} boxes")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=dpi)
    return fig
