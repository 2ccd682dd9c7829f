"""Figures of a birth episode: EGAs over the left image, the accumulation frames with
confirmed/unconfirmed predictions, the model growing and the final model.

Each ``*_figure`` function returns a :class:`matplotlib.figure.Figure` (made without pyplot, so
it never switches a notebook's backend: show it in Jupyter by evaluating it, or save it with
``fig.savefig``); the ``save_*_png`` helpers write one to a file."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from oac_drake.perception.types import CameraCalibration

TYPE_COLORS = {1: "#e41a1c", 2: "#377eb8", 3: "#4daf4a", 4: "#ff7f00"}


def _figure(**kw):
    from matplotlib.figure import Figure
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the "3d" projection)

    return Figure(**kw)


def _save(fig, path) -> Path:
    fig.savefig(path)
    return Path(path)


def draw_egas(ax, left_rgb, egas, cam: CameraCalibration, order=None, max_draw: int = 60,
              tried=None):
    """EGAs drawn over the left image: gripper centre + closing axis (±δ/2, at least 1 cm)."""
    ax.imshow(left_rgb)
    idx = np.arange(len(egas)) if order is None else np.asarray(order)
    idx = idx[:max_draw]
    for i in idx:
        X = egas.X_WG[i]
        half = max(egas.opening[i], 0.02) / 2
        ends = np.stack([X[:3, 3] - half * X[:3, 1], X[:3, 3] + half * X[:3, 1]])
        uv, _ = cam.project(ends)
        c = TYPE_COLORS[int(egas.ega_type[i])]
        ax.plot(uv[:, 0], uv[:, 1], "-", color=c, lw=1.2)
        ax.plot(*cam.project(X[:3, 3][None])[0][0], "o", color=c, ms=2.5)
    if tried is not None:
        for i, ok in tried:
            uv = cam.project(egas.X_WG[i][:3, 3][None])[0][0]
            ax.plot(*uv, "*", color="lime" if ok else "red", ms=12, mec="k")
    for t, c in TYPE_COLORS.items():
        ax.plot([], [], "-", color=c, label=f"EGA{t}")
    ax.legend(loc="lower right", fontsize=7)
    ax.set_axis_off()


def egas_figure(left_rgb, egas, cam, order=None, tried=None, title=""):
    fig = _figure(figsize=(6.4, 4.8), dpi=100)
    ax = fig.subplots()
    draw_egas(ax, left_rgb, egas, cam, order, tried=tried)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig


def save_egas_png(path, left_rgb, egas, cam, order=None, tried=None, title="") -> Path:
    return _save(egas_figure(left_rgb, egas, cam, order, tried, title), path)


def accumulation_figure(images, reports=None, crop=None):
    """Left images at a few frames with the predicted primitives: green confirmed (μ = 1), red
    not; and (if ``reports``) the number of accumulated / model primitives per frame."""
    n = len(images) + (1 if reports else 0)
    fig = _figure(figsize=(3.2 * n, 3.0), dpi=90)
    axes = fig.subplots(1, n)
    axes = np.atleast_1d(axes)
    for ax, (k, img, uv, mu) in zip(axes, images):
        ax.imshow(img)
        if len(uv):
            ax.scatter(uv[~mu, 0], uv[~mu, 1], s=3, c="red")
            ax.scatter(uv[mu, 0], uv[mu, 1], s=3, c="lime")
        if crop is not None:
            (u0, u1), (v0, v1) = crop
            ax.set_xlim(u0, u1)
            ax.set_ylim(v1, v0)
        ax.set_title(f"frame {k}", fontsize=8)
        ax.set_axis_off()
    if reports:
        ax = axes[-1]
        f = [r.frame for r in reports]
        ax.plot(f, [r.num_accumulated for r in reports], label="accumulated")
        ax.plot(f, [r.num_model for r in reports], label="model (fixed, conf ≥ 0.5)")
        ax.set_xlabel("frame")
        ax.legend(fontsize=7)
        ax.set_title("model growing", fontsize=8)
    fig.tight_layout()
    return fig


def save_accumulation_png(path, images, reports=None, crop=None) -> Path:
    return _save(accumulation_figure(images, reports, crop), path)


def model_figure(model, title="object model (frame O = G at the grasp)"):
    """Two views of the model primitives (short segments coloured by their middle colour)."""
    fig = _figure(figsize=(7, 3.4), dpi=90)
    for k, (el, az) in enumerate(((20, -60), (60, 30))):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        if len(model):
            X, d = model.X, model.direction
            L = np.maximum(model.length, 0.004)[:, None] / 2
            seg = np.stack([X - L * d, X + L * d], axis=1)
            col = np.clip(model.color[:, 1], 0, 1)
            for s_, c in zip(seg, col):
                ax.plot(s_[:, 0], s_[:, 1], s_[:, 2], color=c, lw=2)
            lim = np.abs(X).max() * 1.1 + 1e-3
            ax.set_xlim(-lim, lim)
            ax.set_ylim(-lim, lim)
            ax.set_zlim(-lim, lim)
        ax.view_init(el, az)
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_zlabel("z (approach)")
        ax.tick_params(labelsize=6)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return fig


def save_model_png(path, model, title="object model (frame O = G at the grasp)") -> Path:
    return _save(model_figure(model, title), path)


def summary_figure(res, cam: CameraCalibration, crop=((170, 470), (350, 110))):
    """One figure of an episode: the EGAs of the first observation, a late accumulation frame
    with its confirmed (green) / unconfirmed (red) predictions, the model growing, the model."""
    fig = _figure(figsize=(13, 3.4), dpi=80)
    (u0, u1), (v1, v0) = crop
    if res.observations:
        obs = res.observations[0]
        ax = fig.add_subplot(1, 4, 1)
        tried = [(int(i), a.success) for a, i in zip(
            [a for a in res.attempts if a.observation == 0], obs.order)]
        draw_egas(ax, obs.left_rgb, obs.reduced, cam, obs.order, tried=tried)
        ax.set_xlim(u0, u1)
        ax.set_ylim(v1, v0)
        ax.set_title(f"{len(obs.egas)} EGAs → {len(obs.reduced)} reduced (★ tried)", fontsize=9)
    if res.accumulation_images:
        k, img, uv, mu = res.accumulation_images[-1]
        ax = fig.add_subplot(1, 4, 2)
        ax.imshow(img)
        if len(uv):
            ax.scatter(uv[~mu, 0], uv[~mu, 1], s=4, c="red")
            ax.scatter(uv[mu, 0], uv[mu, 1], s=4, c="lime")
        if len(uv):
            c = np.median(uv, axis=0)
            ax.set_xlim(c[0] - 110, c[0] + 110)
            ax.set_ylim(c[1] + 85, c[1] - 85)
        ax.set_title(f"frame {k}: predictions confirmed (green) or not", fontsize=9)
        ax.set_axis_off()
    if res.reports:
        ax = fig.add_subplot(1, 4, 3)
        f = [r.frame for r in res.reports]
        ax.plot(f, [r.num_accumulated for r in res.reports], label="accumulated")
        ax.plot(f, [r.num_model for r in res.reports], label="confidence fixed ≥ 0.5")
        ax.set_xlabel("frame (5° each)")
        ax.legend(fontsize=8)
        ax.set_title("model growing", fontsize=9)
    if res.object_born is not None and len(res.object_born.model):
        m = res.object_born.model
        ax = fig.add_subplot(1, 4, 4, projection="3d")
        L = np.maximum(m.length, 0.004)[:, None] / 2
        for a, b, c in zip(m.X - L * m.direction, m.X + L * m.direction,
                           np.clip(m.color[:, 1], 0, 1)):
            ax.plot(*np.stack([a, b]).T, color=c, lw=2)
        ax.set_title(f"object model: {len(m)} primitives (frame O)", fontsize=9)
        ax.tick_params(labelsize=6)
    fig.tight_layout()
    return fig


def save_summary_png(path, res, cam: CameraCalibration, crop=((170, 470), (350, 110))) -> Path:
    return _save(summary_figure(res, cam, crop), path)
