"""The HTML report of a life-cycle run: one self-contained page (images inline) with the figures
of every phase — the reduction table of the first observation, the born models, their boxes,
the recognition of the new scene, the pose overlay and the plan — and the ``lifecycle.json``
figures. Figures are made as :class:`matplotlib.figure.Figure` objects (no pyplot, no backend
switch)."""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path

import numpy as np


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _fig(**kw):
    from matplotlib.figure import Figure
    import mpl_toolkits.mplot3d  # noqa: F401

    return Figure(**kw)


def models_figure(kb):
    """Each born model (primitives in O, coloured) with its MVBB leaf boxes (paper C)."""
    n = max(len(kb.objects), 1)
    fig = _fig(figsize=(3.6 * n, 3.4))
    for k, rec in enumerate(kb.objects):
        ax = fig.add_subplot(1, n, k + 1, projection="3d")
        m = rec.model_O
        if len(m):
            L = np.maximum(m.length, 0.004)[:, None] / 2
            for a, b, c in zip(m.X - L * m.direction, m.X + L * m.direction,
                               np.clip(m.color[:, 1], 0, 1)):
                ax.plot(*np.stack([a, b]).T, color=c, lw=2)
        for c, R, e in zip(rec.boxes.get("centers", []), rec.boxes.get("rotations", []),
                           rec.boxes.get("extents", [])):
            corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1)
                                for sz in (-1, 1)]) * np.asarray(e) / 2
            P = corners @ np.asarray(R).T + np.asarray(c)
            for i in range(8):
                for j in range(i + 1, 8):
                    if bin(i ^ j).count("1") == 1:
                        ax.plot(*P[[i, j]].T, color="0.4", lw=0.8)
        ax.set_title(f"{rec.id}: {len(m)} primitives, {len(rec.boxes.get('extents', []))} "
                     f"boxes", fontsize=8)
        ax.tick_params(labelsize=5)
    fig.tight_layout()
    return fig


def recognition_figure(episode, cam, kb=None):
    """The new scene's left image with each hypothesis's primitives, what the robot said, and
    each localised object's model drawn at its estimated pose."""
    fig = _fig(figsize=(7.5, 5.6))
    ax = fig.subplots()
    if not episode.observations:
        return fig
    obs = episode.observations[0]
    ax.imshow(obs.left_rgb)
    said = {r.hypothesis: r.object_id for r in episode.recognitions}
    colors = ["tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:cyan",
              "tab:pink", "tab:olive"]
    P = obs.primitives           # the scene's 3D primitives the hypotheses index
    for h in episode.hypotheses:
        uv, z = cam.project(P.X[h.primitives])
        c = colors[h.index % len(colors)]
        ax.scatter(uv[:, 0], uv[:, 1], s=4, c=c)
        ax.text(uv[:, 0].mean(), uv[:, 1].min() - 8, said.get(h.index) or "unknown", color=c,
                fontsize=8, ha="center", bbox=dict(facecolor="white", alpha=0.7, lw=0))
    if kb is not None:
        for oid, X, _ in episode.poses:
            m = kb.get(oid).model_O.transformed(np.asarray(X), "W")
            uv, z = cam.project(m.X)
            ax.scatter(uv[:, 0], uv[:, 1], s=6, facecolors="none", edgecolors="lime", lw=0.6)
    ax.set_title("recognition (labels) and pose: models at the estimated X_WO (green)",
                 fontsize=9)
    ax.set_axis_off()
    fig.tight_layout()
    return fig


def write_report(path, metrics: dict, *, kb=None, explore=None, recognise=None, plan=(),
                 cam=None, reduction_table: str = "") -> Path:
    """Write the report page; returns its path."""
    from oac_drake.jsonio import dumps

    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>oac-drake life cycle"
             "</title><style>body{font-family:sans-serif;max-width:1100px;margin:auto}"
             "pre{background:#f4f4f4;padding:8px;overflow:auto}img{max-width:100%}"
             "td,th{padding:2px 8px;border-bottom:1px solid #ddd}</style></head><body>",
             "<h1>The OAC life cycle</h1>"]
    rows = [(k, v) for k, v in metrics.items() if not isinstance(v, (list, dict))]
    parts.append("<h2 id='figures'>Figures</h2><table>" + "".join(
        f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(str(v))}</td></tr>"
        for k, v in rows) + "</table>")
    if reduction_table:
        parts.append("<h2 id='reduction'>Explore: EGA reduction (paper E Table 1)</h2><pre>"
                     + html.escape(reduction_table) + "</pre>")
    if explore is not None and explore.result.observations:
        from oac_drake.oac import figures

        parts.append("<h2 id='birth'>Explore: the first birth</h2><img src='data:image/png;"
                     "base64," + _png(figures.summary_figure(explore.result, cam)) + "'>")
    if kb is not None and len(kb):
        parts.append("<h2 id='models'>Learned models and boxes</h2><img src='data:image/png;"
                     "base64," + _png(models_figure(kb)) + "'>")
    if recognise is not None:
        ep = recognise.oac.episode(recognise.context)
        parts.append("<h2 id='recognition'>Recognise and localise in a new scene</h2>"
                     "<img src='data:image/png;base64," + _png(recognition_figure(ep, cam, kb))
                     + "'>")
    parts.append("<h2 id='plan'>Plans (every planner call, why it was made, its steps)</h2><pre>"
                 + html.escape("\n\n".join(plan) or "(none)") + "</pre>")
    if recognise is not None:
        checks = recognise.oac.episode(recognise.context).checks
        rows = "".join(f"<tr><td>{html.escape(c['step'])}</td><td>{'yes' if c['ok'] else 'NO'}"
                       f"</td><td>{c['seen']}</td></tr>" for c in checks)
        parts.append("<h2 id='checks'>Effects checked by looking</h2><table><tr><th>action</th>"
                     "<th>seen where it was put</th><th>seen at</th></tr>" + rows + "</table>")
    parts.append("<h2 id='json'>lifecycle.json</h2><pre>" + html.escape(dumps(metrics))
                 + "</pre></body></html>")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text("\n".join(parts))
    return p
