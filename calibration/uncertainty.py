"""Gauss-Newton covariance with unresolved parameters set aside (shared by the T&D and the
dynamic fits).

Σ = s² (JᵀWJ)⁻¹ on the parameters the data resolve. JᵀWJ is scaled to unit diagonal; while the
scaled matrix is worse conditioned than ``cond_limit``, the parameter with the smallest
``information`` (what the data say about it: sensitivity, optionally times its range) is set
aside and reported with an infinite standard deviation ("not resolved").
"""

from __future__ import annotations

import numpy as np

__all__ = ["gauss_newton_covariance"]


def gauss_newton_covariance(A, s2, cond_limit=1e12, information=None):
    """(cov, std, corr, cond) from the normal matrix ``A`` = JᵀWJ (p x p) and the residual
    variance ``s2``. ``information`` (p,) ranks the parameters to set aside first (default: the
    square root of diag A)."""
    A = np.asarray(A, dtype=float)
    p = A.shape[0]
    d = np.sqrt(np.maximum(np.diag(A), 1e-300))
    As = A / np.outer(d, d)
    cond = float(np.linalg.cond(As)) if p else 1.0
    rank = d if information is None else np.asarray(information, dtype=float)
    cov = np.full((p, p), np.inf)
    keep = list(range(p))
    while keep:
        sub = np.array(keep)
        a_sub = As[np.ix_(sub, sub)]
        if np.linalg.cond(a_sub) < cond_limit:
            cov[np.ix_(sub, sub)] = s2 * np.linalg.inv(a_sub) / np.outer(d[sub], d[sub])
            break
        keep.remove(keep[int(np.argmin(rank[sub]))])
    std = np.sqrt(np.where(np.isfinite(np.diag(cov)), np.diag(cov), np.inf))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(std, std)
    return cov, std, corr, cond
