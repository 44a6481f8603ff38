"""Monomial bases: all monomials up to a degree, and Newton-polytope reduction.

For ``p = z(x)^T Q z(x)`` only monomials ``z_i`` with ``2 z_i`` in the Newton
polytope of ``p`` (the convex hull of its exponents) can occur (Reznick 1978).
Diagonal consistency then removes ``z_i`` whose square ``2 z_i`` is neither a
monomial of ``p`` nor a cross product ``z_j + z_k`` (``j != k``) of the basis,
because then ``Q_ii`` would be forced to zero and with it row ``i``.
"""

from __future__ import annotations

from functools import lru_cache
from itertools import combinations_with_replacement

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from .monomials import EXP_DTYPE, as_exps, grlex_order, unique_rows


def monomials_up_to(n: int, degree: int, min_degree: int = 0) -> np.ndarray:
    """All exponent rows in ``n`` variables with ``min_degree <= |alpha| <= degree``.

    Rows are in graded-lexicographic order; the count is ``C(n+d, d) - C(n+m-1, m-1)``.
    The result is a fresh (writable) array.
    """
    return _monomials_up_to(int(n), int(degree), int(min_degree)).copy()


@lru_cache(maxsize=256)
def _monomials_up_to(n: int, degree: int, min_degree: int) -> np.ndarray:
    if degree < 0 or min_degree > degree:
        return np.zeros((0, n), dtype=EXP_DTYPE)
    rows = []
    for d in range(max(min_degree, 0), degree + 1):
        for combo in combinations_with_replacement(range(n), d):
            e = np.zeros(n, dtype=EXP_DTYPE)
            for j in combo:
                e[j] += 1
            rows.append(e)
    if not rows:
        return np.zeros((0, n), dtype=EXP_DTYPE)
    out = np.array(rows, dtype=EXP_DTYPE).reshape(-1, n)
    return out[grlex_order(out)]


def _in_hull(points: np.ndarray, candidates: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Boolean mask: which candidate rows lie in the convex hull of ``points``."""
    points = np.asarray(points, dtype=float)
    candidates = np.asarray(candidates, dtype=float)
    if candidates.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    centre = points.mean(axis=0)
    P = points - centre
    C = candidates - centre
    # Affine span of the points, via SVD.
    _, s, vt = np.linalg.svd(P, full_matrices=False)
    rank = int(np.sum(s > 1e-9 * max(1.0, s.max(initial=0.0))))
    if rank == 0:
        return np.all(np.abs(C) <= tol, axis=1)
    basis = vt[:rank]
    in_span = np.linalg.norm(C - (C @ basis.T) @ basis, axis=1) <= 1e-7
    Pr = P @ basis.T
    Cr = C @ basis.T
    if rank == 1:
        lo, hi = Pr.min(), Pr.max()
        inside = (Cr[:, 0] >= lo - tol) & (Cr[:, 0] <= hi + tol)
    else:
        try:
            hull = ConvexHull(Pr)
        except QhullError:  # pragma: no cover - degenerate after SVD is unexpected
            hull = ConvexHull(Pr, qhull_options="QJ")
        eq = hull.equations
        inside = np.all(Cr @ eq[:, :-1].T + eq[:, -1] <= 1e-7, axis=1)
    return in_span & inside


def newton_basis(support, diagonal_consistency: bool = True) -> np.ndarray:
    """Half-degree Gram basis for a polynomial with the given exponent support.

    Parameters
    ----------
    support : (m, n) array_like
        Exponents that may carry a non-zero coefficient.
    diagonal_consistency : bool
        Also drop monomials whose square cannot be matched (see module docstring).

    Returns
    -------
    (k, n) int array of basis monomials in graded-lex order.
    """
    support = as_exps(support)
    m, n = support.shape
    if m == 0:
        return np.zeros((0, n), dtype=EXP_DTYPE)
    degs = support.sum(axis=1)
    lo = int(np.ceil(degs.min() / 2))
    hi = int(degs.max() // 2)
    # Tighten per-variable bounds: 2*alpha_j must lie in [min_j, max_j] of the support.
    cand = monomials_up_to(n, hi, lo)
    if cand.shape[0] == 0:
        return cand
    mins = support.min(axis=0)
    maxs = support.max(axis=0)
    box = np.all((2 * cand >= mins) & (2 * cand <= maxs), axis=1)
    cand = cand[box]
    # Cheap sufficient test first: 2*alpha is a support point or the midpoint of two.
    # Integer keys are linear in the exponents (base above any entry of 4*alpha or of a
    # pair sum), so the pair sums' keys are sums of keys.
    base = int(max(2 * int(maxs.max(initial=0)), 4 * hi)) + 1
    if base ** n < 2**62:
        weights = base ** np.arange(n, dtype=np.int64)
        skey = support @ weights
        supp = set(skey.tolist())
        pair_sums = set((skey[:, None] + skey[None, :]).ravel().tolist()) if m <= 2000 else set()
        easy = np.array([2 * c in supp or 4 * c in pair_sums for c in (cand @ weights).tolist()],
                        dtype=bool).reshape(-1)
    else:
        supp = {tuple(r) for r in support.tolist()}
        easy = np.array([tuple(c2) in supp for c2 in (2 * cand).tolist()], dtype=bool)
        easy = easy.reshape(-1)
    hard = ~easy
    if hard.any():
        # Cheap rejections (separating functionals): 2*alpha beyond the support along its own
        # direction from the centroid, or in the degree weighted by each variable's maximum.
        pts = 2.0 * cand[hard]
        centre = support.mean(axis=0)
        w = pts - centre
        beyond = np.einsum("ij,ij->i", w, pts) > (w @ support.T).max(axis=1) + 1e-9
        u = 1.0 / np.maximum(maxs, 1)
        beyond |= pts @ u > (support @ u).max() + 1e-9
        idx = np.flatnonzero(hard)
        hard[idx[beyond]] = False
        if hard.any():
            hard[hard] = _in_hull(support, 2 * cand[hard])
    cand = cand[easy | hard]
    if diagonal_consistency:
        cand = _diagonal_consistent(cand, support)
    return cand


def _diagonal_consistent(basis: np.ndarray, support: np.ndarray) -> np.ndarray:
    n = basis.shape[1]
    base = int(max(support.max(initial=0), 2 * basis.max(initial=0))) + 1
    if base ** n < 2**62:  # integer keys, linear in the exponents
        weights = base ** np.arange(n, dtype=np.int64)
        supp = set((support @ weights).tolist())
        key = basis @ weights
    else:
        supp = {tuple(r) for r in support.tolist()}
        key = None
    current = np.arange(basis.shape[0])
    while current.shape[0]:
        k = current.shape[0]
        i, j = _triu(k, 1)
        if key is not None:
            kc = key[current]
            cross = set((kc[i] + kc[j]).tolist())
            squares = (2 * kc).tolist()
        else:
            b = basis[current]
            cross = {tuple(r) for r in (b[i] + b[j]).tolist()}
            squares = [tuple(r) for r in (2 * b).tolist()]
        keep = np.array([sq in supp or sq in cross for sq in squares], dtype=bool)
        if keep.all():
            break
        current = current[keep]
    return basis[current]


@lru_cache(maxsize=128)
def _triu_cached(k: int, offset: int) -> tuple[np.ndarray, np.ndarray]:
    i, j = np.triu_indices(k, offset)
    i.setflags(write=False)
    j.setflags(write=False)
    return i, j


def _triu(k: int, offset: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``np.triu_indices(k, offset)``, cached (read-only arrays)."""
    return _triu_cached(int(k), int(offset))


def gram_pairs(basis: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Upper-triangle pairs of a Gram basis and the monomial each produces.

    Returns
    -------
    i, j : (k(k+1)/2,) int arrays with ``i <= j`` (row-major upper triangle)
    monos : (u, n) array of the distinct products ``z_i + z_j``
    which : index into ``monos`` for every pair
    """
    k = basis.shape[0]
    i, j = _triu(k)
    prod = basis[i] + basis[j]
    monos, which = unique_rows(prod)
    return i, j, monos, which
