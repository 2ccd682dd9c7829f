"""Compiled (numba) inner loop of :func:`oac_drake.grasping.mvbb.grid_coreset` (paper C §IV,
after Barequet & Har-Peled's grid reduction).

Given the points' coordinates ``loc`` (3, N) in the diameter frame (computed by the caller with
numpy, so they are the same floats as before), each point's grid cell per axis is
``min(int(cells · (x − lo) / span), cells − 1)`` — the numpy formula, evaluated in the same
order — and, per occupied cell of each of the three coordinate planes, the points attaining the
minimum or the maximum of the third coordinate are kept (all of them on ties). One pass per
plane for the extremes, one for the marks, instead of three sorts of N keys.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True)
def coreset_mask(loc, lo, span, cells):  # pragma: no cover - compiled
    n = loc.shape[1]
    cell = np.empty((3, n), np.int64)
    fc = float(cells)
    for d in range(3):
        for i in range(n):
            c = np.int64(fc * (loc[d, i] - lo[d]) / span[d])
            cell[d, i] = c if c < cells - 1 else cells - 1
    mask = np.zeros(n, np.bool_)
    vmax = np.empty(cells * cells)
    vmin = np.empty(cells * cells)
    planes = ((0, 1, 2), (1, 2, 0), (0, 2, 1))
    for p in range(3):
        a, b, c = planes[p]
        vmax[:] = -np.inf
        vmin[:] = np.inf
        for i in range(n):
            k = cell[a, i] * cells + cell[b, i]
            v = loc[c, i]
            if v > vmax[k]:
                vmax[k] = v
            if v < vmin[k]:
                vmin[k] = v
        for i in range(n):
            k = cell[a, i] * cells + cell[b, i]
            v = loc[c, i]
            if v == vmax[k] or v == vmin[k]:
                mask[i] = True
    return mask
