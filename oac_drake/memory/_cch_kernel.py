"""Compiled (numba) kernel of :func:`oac_drake.memory.cch.pair_code_counts` (paper D §II-B).

One pass builds the four CCH channels of an RGB view — I_r, I_g and their gradient magnitudes
|∇I_r|, |∇I_g| (3×3 Sobel with reflected borders, divided by 4, rounded half to even, clipped to
255, exactly as :func:`oac_drake.memory.cch.channel_images`) — and counts every unordered pair of
8-neighbours (offsets (0,1), (1,0), (1,1), (1,-1)) with at least one foreground pixel as
(min, max) in a 4 × 256 × 256 grid. Only the bounding box of the foreground (grown by one pixel)
is visited: pairs of two background pixels are not counted, so nothing outside it contributes.
The grid (kept all-zero between calls) is then read out in code order and cleared.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True, inline="always")
def _add(ch, grid, y, x, yy, xx):  # pragma: no cover - compiled
    for c in range(4):
        a = np.int64(ch[y, x, c])
        b = np.int64(ch[yy, xx, c])
        grid[(c << 16) + (a << 8) + b if a <= b else (c << 16) + (b << 8) + a] += 1


@nb.njit(cache=True, nogil=True)
def count_pairs(rgb, thr, bufs):  # pragma: no cover - compiled
    grid, codes, counts = bufs
    H, W = rgb.shape[0], rgb.shape[1]
    fg = np.empty((H, W), np.bool_)
    y0, y1, x0, x1 = H, -1, W, -1
    for y in range(H):
        for x in range(W):
            r = rgb[y, x, 0]
            g = rgb[y, x, 1]
            b = rgb[y, x, 2]
            m = r if r > g else g
            m = m if m > b else b
            f = m > thr
            fg[y, x] = f
            if f:
                if y < y0:
                    y0 = y
                if y > y1:
                    y1 = y
                if x < x0:
                    x0 = x
                if x > x1:
                    x1 = x
    if y1 < 0:
        return 0
    y0 = max(y0 - 1, 0)
    x0 = max(x0 - 1, 0)
    y1 = min(y1 + 2, H)
    x1 = min(x1 + 2, W)
    h, w = y1 - y0, x1 - x0
    ch = np.empty((h, w, 4), np.uint8)
    for y in range(h):
        for x in range(w):
            ch[y, x, 0] = rgb[y0 + y, x0 + x, 0]
            ch[y, x, 1] = rgb[y0 + y, x0 + x, 1]
    for k in range(2):
        for y in range(h):
            Y = y0 + y
            ym = Y - 1 if Y > 0 else 1
            yp = Y + 1 if Y < H - 1 else H - 2
            for x in range(w):
                X = x0 + x
                xm = X - 1 if X > 0 else 1
                xp = X + 1 if X < W - 1 else W - 2
                a = np.int32(rgb[ym, xm, k])
                bb = np.int32(rgb[ym, X, k])
                c = np.int32(rgb[ym, xp, k])
                d = np.int32(rgb[Y, xm, k])
                f_ = np.int32(rgb[Y, xp, k])
                g_ = np.int32(rgb[yp, xm, k])
                hh = np.int32(rgb[yp, X, k])
                i = np.int32(rgb[yp, xp, k])
                gx = (c + 2 * f_ + i) - (a + 2 * d + g_)
                gy = (g_ + 2 * hh + i) - (a + 2 * bb + c)
                mag = np.rint(np.sqrt(np.float64(gx * gx + gy * gy)) * 0.25)
                ch[y, x, 2 + k] = 255 if mag > 255.0 else np.uint8(mag)
    for y in range(h):
        Y = y0 + y
        for x in range(w):
            fp = fg[Y, x0 + x]
            if x + 1 < w and (fp or fg[Y, x0 + x + 1]):          # (0, 1)
                _add(ch, grid, y, x, y, x + 1)
            if y + 1 < h:
                if fp or fg[Y + 1, x0 + x]:                       # (1, 0)
                    _add(ch, grid, y, x, y + 1, x)
                if x + 1 < w and (fp or fg[Y + 1, x0 + x + 1]):  # (1, 1)
                    _add(ch, grid, y, x, y + 1, x + 1)
                if x > 0 and (fp or fg[Y + 1, x0 + x - 1]):      # (1, -1)
                    _add(ch, grid, y, x, y + 1, x - 1)
    n = 0
    for code in range(grid.size):  # in code order: sorted by (channel, lo, hi)
        v = grid[code]
        if v:
            codes[n] = code
            counts[n] = v
            grid[code] = 0
            n += 1
    return n
