"""Exponent-tuple bookkeeping shared by polynomials, bases and the SOS engine.

A set of monomials in ``n`` variables is an ``(m, n)`` integer array of
exponents.  These helpers are numpy-only so that the runtime and the rigorous
checker can use them without sympy or cvxpy.
"""

from __future__ import annotations

import numpy as np

EXP_DTYPE = np.int64


def as_exps(exps, n: int | None = None) -> np.ndarray:
    """Return ``exps`` as a 2-D ``int64`` array of shape ``(m, n)``."""
    arr = np.asarray(exps, dtype=EXP_DTYPE)
    if arr.ndim == 1:
        if arr.size == 0:
            arr = arr.reshape(0, n or 0)
        elif n == 0:
            raise ValueError("a polynomial without variables has empty exponent rows")
        else:
            arr = arr.reshape(-1, n if n is not None else arr.shape[0])
    if arr.ndim != 2:
        raise ValueError(f"exponents must be a 2-D array, got shape {arr.shape}")
    if n is not None and arr.shape[1] != n:
        raise ValueError(f"exponents have {arr.shape[1]} columns, expected {n}")
    if arr.size and arr.min() < 0:
        raise ValueError("exponents must be non-negative")
    return arr


def unique_inverse(key: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``np.unique(key, return_index=True, return_inverse=True)`` for 1-D integer keys.

    The same answer (sorted unique keys, the first occurrence of each, the
    inverse) without ``np.unique``'s general machinery, which dominates on the
    small arrays of polynomial arithmetic.
    """
    order = np.argsort(key, kind="stable")
    sk = key[order]
    new = np.empty(sk.shape[0], dtype=bool)
    if sk.shape[0]:
        new[0] = True
        np.not_equal(sk[1:], sk[:-1], out=new[1:])
    group = np.cumsum(new) - 1
    inverse = np.empty(sk.shape[0], dtype=np.intp)
    inverse[order] = group
    return sk[new], order[new], inverse


def unique_rows(exps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique exponent rows in graded-lexicographic order.

    Returns
    -------
    uniq : (u, n) array
        The distinct rows, sorted by total degree then lexicographically.
    inverse : (m,) array
        ``uniq[inverse] == exps``.
    """
    exps = np.asarray(exps, dtype=EXP_DTYPE)
    m, n = exps.shape
    if m == 0:
        return exps.reshape(0, n), np.zeros(0, dtype=np.intp)
    if m <= 48:
        # Small inputs (most polynomial arithmetic): a dict is faster than sorting arrays.
        rows = exps.tolist()
        index: dict[tuple, int] = {}
        for r in rows:
            index.setdefault(tuple(r), 0)
        order = sorted(index, key=lambda t: (sum(t), t))
        for k, t in enumerate(order):
            index[t] = k
        inverse = np.fromiter((index[tuple(r)] for r in rows), dtype=np.intp, count=m)
        return np.array(order, dtype=EXP_DTYPE).reshape(len(order), n), inverse
    deg = exps.sum(axis=1)
    base = int(deg.max()) + 1
    if base ** (n + 1) < 2**62:
        # One integer key per row, ordered as (degree, e_0, e_1, ...): 1-D unique is fast.
        key = deg.copy()
        for j in range(n):
            key = key * base + exps[:, j]
        _, first, inverse = unique_inverse(key)
        return exps[first], inverse
    # np.lexsort sorts by the last key first: total degree is the primary key.
    keys = [exps[:, j] for j in range(n - 1, -1, -1)] + [deg]
    order = np.lexsort(keys)
    sorted_exps = exps[order]
    if m > 1:
        new = np.empty(m, dtype=bool)
        new[0] = True
        np.any(sorted_exps[1:] != sorted_exps[:-1], axis=1, out=new[1:])
    else:
        new = np.ones(1, dtype=bool)
    group = np.cumsum(new) - 1
    inverse = np.empty(m, dtype=np.intp)
    inverse[order] = group
    return sorted_exps[new], inverse


def grlex_order(exps: np.ndarray) -> np.ndarray:
    """Indices that sort rows in graded-lexicographic order (ties kept stable)."""
    exps = np.asarray(exps)
    n = exps.shape[1]
    keys = [exps[:, j] for j in range(n - 1, -1, -1)] + [exps.sum(axis=1)]
    return np.lexsort(keys)


def monomial_power_table(X: np.ndarray, exps: np.ndarray) -> np.ndarray:
    """Evaluate every monomial of ``exps`` at the points ``X`` (shape ``(..., n)``).

    Returns an array of shape ``(..., m)``.  Powers are built by repeated
    multiplication per variable, which is exact for integers and cheaper
    than ``**`` on arrays.
    """
    X = np.asarray(X, dtype=float)
    exps = np.asarray(exps)
    n = exps.shape[1]
    if X.shape[-1] != n:
        raise ValueError(f"points have {X.shape[-1]} coordinates, polynomial has {n} variables")
    out = np.ones(X.shape[:-1] + (exps.shape[0],))
    for j in range(n):
        col = exps[:, j]
        dmax = int(col.max()) if col.size else 0
        if dmax == 0:
            continue
        powers = np.empty(X.shape[:-1] + (dmax + 1,))
        powers[..., 0] = 1.0
        xj = X[..., j]
        for d in range(1, dmax + 1):
            powers[..., d] = powers[..., d - 1] * xj
        out *= powers[..., col]
    return out


def format_monomial(exp, names) -> str:
    """``(2, 0, 1), ('x', 'y', 'z') -> 'x^2*z'`` (``'1'`` for the constant)."""
    parts = []
    for e, name in zip(exp, names):
        e = int(e)
        if e == 1:
            parts.append(name)
        elif e > 1:
            parts.append(f"{name}^{e}")
    return "*".join(parts) if parts else "1"
