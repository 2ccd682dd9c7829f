"""The rotation rows of ``oac-drake bench speed``: the quaternion helpers of
:mod:`oac_drake.geometry.quaternion` against :class:`scipy.spatial.transform.Rotation` on
particle-sized arrays (the pose densities of paper A compose and rotate 10⁴–10⁵ particles).

The conversions (matrix, rotation vector, rotating vectors, the mean) are scipy's; the
Hamilton product on plain ``(N, 4)`` arrays is kept as numpy because scipy's composition
(``Rotation * Rotation``, then ``as_quat``) is the slower peer there: this row measures it, with
the largest difference of the two results beside it (they must agree to rounding)."""

from __future__ import annotations

import numpy as np

from oac_drake.benchmarks.speed import SpeedContext, make_row, register_row


@register_row("quaternion_product")
def row_quaternion_product(ctx: SpeedContext) -> dict:
    from scipy.spatial.transform import Rotation

    from oac_drake.benchmarks.speed import timed_pair
    from oac_drake.geometry import quaternion as qt

    n = 10_000 if ctx.quick else 100_000
    rng = np.random.default_rng(ctx.seed)
    a, b = qt.random_uniform(n, rng), qt.random_uniform(n, rng)

    def peer():
        return (Rotation.from_quat(a, scalar_first=True)
                * Rotation.from_quat(b, scalar_first=True)).as_quat(scalar_first=True)

    t_o, t_p, c_o, out_o, out_p = timed_pair(lambda: qt.multiply(a, b), peer, ctx.repeats)
    diff = float(np.abs(out_o - out_p).max())
    return make_row(f"quaternion product, {n} pairs", t_o, "ratio <= 1.0 (keep numpy)",
                    t_o <= t_p, peer="scipy Rotation composition", peer_seconds=t_p,
                    accuracy="max |ours - scipy|", accuracy_value=diff, cpu_seconds=c_o)
