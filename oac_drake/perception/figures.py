"""Summary figure of the early cognitive vision front end.

Figures are :class:`matplotlib.figure.Figure` objects made without pyplot and without switching
the backend, so they show inline in a notebook (the last expression of a cell, or
``display(fig)``) and a command saves them with ``fig.savefig(path)``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from oac_drake.perception.io import draw_primitives_2d
from oac_drake.perception.relations import collinear_groups, coplanar_pairs, project_primitives
from oac_drake.perception.types import Primitives2D, Primitives3D, StereoCalibration

__all__ = ["overview_figure"]


def overview_figure(left_rgb, L: Primitives2D, P: Primitives3D, stereo: StereoCalibration,
                    position_error_m: np.ndarray | None = None, crop=None, path=None,
                    dpi: int = 80):
    """Four panels: 2D primitives on the left image (crop), 3D primitives (top view, coloured by
    their middle colour), collinear groups projected into the left image, and the histogram of
    3D position errors. Returns the :class:`matplotlib.figure.Figure` (also saved to ``path`` if
    given)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 8.2))
    ax = fig.subplots(2, 2)
    ov = draw_primitives_2d(left_rgb, L, scale=2)
    if crop is not None:
        (u0, v0, u1, v1) = crop
        ov = ov[2 * v0:2 * v1, 2 * u0:2 * u1]
    ax[0, 0].imshow(ov)
    ax[0, 0].set_title(f"2D primitives π (left image): {len(L)}\n"
                       "strokes = colours left/right of the edge")
    ax[0, 0].axis("off")
    a = ax[0, 1]
    if len(P):
        h = np.maximum(0.5 * P.length, 0.003)[:, None]
        s, e = P.X - h * P.direction, P.X + h * P.direction
        for k in range(len(P)):
            a.plot([s[k, 0], e[k, 0]], [s[k, 1], e[k, 1]], color=np.clip(P.color[k, 1], 0, 1),
                   lw=2)
    a.set_aspect("equal")
    a.set_xlabel("x_W (m)")
    a.set_ylabel("y_W (m)")
    pairs, _, _ = coplanar_pairs(P)
    a.set_title(f"3D primitives Π (top view): {len(P)}; co-planar pairs: {len(pairs)}")
    a = ax[1, 0]
    a.imshow((0.5 * np.asarray(left_rgb)).astype(np.uint8))
    labels = collinear_groups(P, stereo)
    uv, theta, _ = project_primitives(P, stereo.left)
    rng = np.random.default_rng(0)
    cols = rng.uniform(0.3, 1.0, (max(labels.max() + 1, 1), 3))
    for k in range(len(P)):
        c = cols[labels[k]] if labels[k] >= 0 else (0.5, 0.5, 0.5)
        t = 4 * np.array([np.cos(theta[k]), np.sin(theta[k])])
        a.plot([uv[k, 0] - t[0], uv[k, 0] + t[0]], [uv[k, 1] - t[1], uv[k, 1] + t[1]], color=c,
               lw=2)
    if crop is not None:
        a.set_xlim(crop[0], crop[2])
        a.set_ylim(crop[3], crop[1])
    a.set_title(f"collinear groups (good continuation): {labels.max() + 1}")
    a.axis("off")
    a = ax[1, 1]
    if position_error_m is not None and len(position_error_m):
        e = np.asarray(position_error_m) * 1e3
        a.hist(np.clip(e, 0, 10), bins=40, color="tab:blue")
        a.axvline(np.median(e), color="k", ls="--", label=f"median {np.median(e):.2f} mm")
        a.axvline(5.0, color="r", ls=":", label=f"{100 * np.mean(e <= 5):.1f}% within 5 mm")
        a.legend()
    a.set_xlabel("distance to nearest true surface (mm, clipped at 10)")
    a.set_title("3D position error vs simulator ground truth")
    fig.tight_layout()
    if path is not None:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(p, dpi=dpi)
    return fig
