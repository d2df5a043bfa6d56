"""Piecewise-quadratic structure of the stored power along a line of regen forces.

A motor's DC power is P(r) = r eta_t v eta(-kappa r, n): at a fixed speed the
bilinear efficiency map is linear in torque between two torque nodes, so P is
a quadratic in the regen force r between the forces where the torque crosses
a node (:attr:`~blendopt.design.reduce.UnitInfo.breaks_n`), and so is any sum
of such terms along a straight line of forces. A quadratic on an interval is
known exactly from three values; its maximum is at an end or at its vertex.
"""

from __future__ import annotations

import numpy as np


def quadratic(h0, hm, h1):
    """Coefficients (B, A) of q(t) = h0 + B t + A t^2 through q(0)=h0, q(1/2)=hm, q(1)=h1."""
    return -3.0 * h0 + 4.0 * hm - h1, 2.0 * h0 - 4.0 * hm + 2.0 * h1


def piece_max(h0, hm, h1):
    """(max, t_argmax) of the quadratic through three values over t in [0, 1] (elementwise)."""
    b, a = quadratic(h0, hm, h1)
    best = np.maximum(h0, h1)
    t_best = np.where(h1 > h0, 1.0, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_v = np.where(a < 0, -b / (2.0 * np.where(a < 0, a, -1.0)), -1.0)
    inside = (t_v > 0.0) & (t_v < 1.0)
    q_v = h0 + b * t_v + a * t_v * t_v
    better = inside & (q_v > best)
    return np.where(better, q_v, best), np.where(better, t_v, t_best)


def nondecreasing(h0, hm, h1, tol):
    """Whether the quadratic through three values is nondecreasing on [0, 1] (derivative >= -tol at both ends)."""
    b, a = quadratic(h0, hm, h1)
    return (b >= -tol) & (b + 2.0 * a >= -tol)


def sorted_breaks(lo, hi, *candidates):
    """Breakpoints per row: ``lo``, ``hi`` and every candidate clipped into [lo, hi], sorted.

    ``lo``/``hi`` have shape (N,); candidates broadcast to (N, k). Returns (N, K).
    """
    lo = np.asarray(lo, dtype=float)
    hi = np.maximum(np.asarray(hi, dtype=float), lo)
    cols = [lo[:, None], hi[:, None]]
    for c in candidates:
        c = np.broadcast_to(np.asarray(c, dtype=float), (lo.size, np.shape(c)[-1]) if np.ndim(c) else (lo.size, 1))
        c = np.where(np.isfinite(c), c, lo[:, None])
        cols.append(np.clip(c, lo[:, None], hi[:, None]))
    return np.sort(np.concatenate(cols, axis=1), axis=1)


def first_crossing(h0, hm, h1, level):
    """Smallest t in [0, 1] where the quadratic through three values reaches ``level`` (elementwise).

    Assumes h0 <= level (t = 0 where h0 already reaches it) and h1 >= level; the
    numerically stable root t = 2 (level - h0) / (B + sqrt(B^2 + 4 A (level - h0))),
    which is the first crossing whether the quadratic is convex or concave.
    """
    b, a = quadratic(h0, hm, h1)
    c = np.minimum(np.asarray(h0, float) - level, 0.0)
    d = np.maximum(b * b - 4.0 * a * c, 0.0)
    den = b + np.sqrt(d)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(den > 0, -2.0 * c / np.where(den > 0, den, 1.0), 0.0)
    return np.clip(np.where(c < 0, t, 0.0), 0.0, 1.0)
