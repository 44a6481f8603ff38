"""Reduction: eliminate coefficient-matching rows that own a private variable.

In an SOS program most equality rows are coefficient matches
``sum_(i,j) c_ij Q_ij + ... = p_alpha`` in which some Gram entry ``Q_ij``
occurs in *no other* equality row (it only also sits in its own PSD row).
Such a row fixes that entry as an affine function of the others::

    x_j = (b_r - sum_(m != j) A_rm x_m) / A_rj

so the row and the column can both be removed from the conic problem and
``x_j`` substituted into the rows (PSD, nonnegative) where it appears.  This
is Gaussian elimination restricted to pivots that create no fill-in between
equality rows, so it stays sparse: the fill is (entries of column ``j``
outside row ``r``) x (entries of row ``r``), one PSD row times one
monomial's Gram pairs for a plain SOS constraint.

The solver then sees fewer variables and rows (Rosenbrock n=4: 67 x 112 ->
21 x 66).  :meth:`Elimination.invert` reads an eliminated Gram entry back
from the PSD slack the solver returned (so the Gram matrix is exactly the one
the solver kept in the cone, as without the reduction) and any other
eliminated variable from its equality.

Pivot rules:

* the pivot row's ``A`` entries and the whole pivot column must be
  parameter-free (the row's right-hand side ``b_r`` may depend on
  parameters), so the reduced data stay affine in the parameters with a
  fixed pattern and a bisection still compiles once;
* a variable of the objective is never eliminated: the objective would move
  into an offset the solver does not see, and its relative duality-gap test
  would be taken on a different, possibly much larger, number (measured: a
  bound whose polynomial has coefficients of 1e6 ended 6e-5 off instead of
  1e-8);
* per row, the private entry of largest magnitude is taken, and only if it
  is at least :data:`PIVOT_RATIO` of the row's largest entry;
* one variable always remains, so the solver (not this code) decides
  feasibility.

Two modes.  ``"singletons"`` (the :class:`~sosdesign.sos.program.SOSProgram`
default) removes only rows with a single entry: Gram entries whose monomial
no other pair produces are fixed to a constant (usually zero), nothing is
filled in and the rest of the problem is untouched (Rosenbrock n=4: 26 of 67
variables, Clarabel 17 iterations either way, ~30 % less solver time).
``"all"`` removes every eligible row (Rosenbrock n=4: 46), which can change
Clarabel's path on degenerate programs (measured: the leader K-step SDPs end
``AlmostSolved`` instead of ``Solved``), so it is opt-in.

``apply`` is :func:`eliminate`, ``invert`` is :meth:`Elimination.invert`,
as in cvxpy's reductions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..poly.monomials import unique_inverse
from .expression import NONE

PIVOT_RATIO = 0.1

__all__ = ["Elimination", "Triplets", "eliminate"]


@dataclass(frozen=True)
class Triplets:
    """Entries ``(row, col, par, val)`` of an affine sparse matrix (``par == NONE``: constant)."""

    rows: np.ndarray
    cols: np.ndarray
    pars: np.ndarray
    vals: np.ndarray

    @staticmethod
    def concat(parts) -> Triplets:
        parts = list(parts)
        return Triplets(*(np.concatenate([getattr(p, f) for p in parts]) for f in
                          ("rows", "cols", "pars", "vals")))

    def take(self, mask) -> Triplets:
        return Triplets(self.rows[mask], self.cols[mask], self.pars[mask], self.vals[mask])


@dataclass(frozen=True)
class Elimination:
    """How to recover the full decision vector from the reduced one.

    ``keep`` are the surviving columns (in order), ``pivot_cols`` / ``pivot_rows``
    the eliminated columns and the equality rows that defined them, ``pivots``
    their coefficients; ``rest_k, rest_col, rest_val`` are the other entries of
    the pivot rows (pivot index, reduced column, value).
    """

    n: int
    keep: np.ndarray
    pivot_cols: np.ndarray
    pivot_rows: np.ndarray
    pivots: np.ndarray
    rest_k: np.ndarray
    rest_col: np.ndarray
    rest_val: np.ndarray
    slack_cols: np.ndarray  # eliminated Gram entries read back from their own PSD slack row
    slack_rows: np.ndarray  # (row index in the reduced problem)
    slack_scale: np.ndarray  # x_j = s_row * slack_scale

    @property
    def count(self) -> int:
        return int(self.pivot_cols.shape[0])

    def invert(self, x_reduced: np.ndarray, b_full: np.ndarray,
               slack: np.ndarray | None = None) -> np.ndarray:
        """Full ``x``: ``x_j = (b_r - A_r,rest x_rest) / A_rj`` for every pivot.

        With the solver's cone slacks, an eliminated Gram entry is instead read
        from its PSD row (``Q_ij`` = the slack entry the solver kept in the cone),
        exactly as without the reduction: the Gram matrix is then the one the
        solver certified PSD and the equality carries the solver's residual,
        which the rigorous checker absorbs.
        """
        x = np.empty(self.n)
        x[self.keep] = x_reduced
        if self.count:
            ax = np.bincount(self.rest_k, weights=self.rest_val * x_reduced[self.rest_col],
                             minlength=self.count)
            x[self.pivot_cols] = (b_full[self.pivot_rows] - ax) / self.pivots
            if slack is not None and self.slack_cols.size:
                x[self.slack_cols] = slack[self.slack_rows] * self.slack_scale
        return x


def _join(k_left: np.ndarray, k_right: np.ndarray, nk: int) -> tuple[np.ndarray, np.ndarray]:
    """Every pair ``(i, j)`` with ``k_left[i] == k_right[j]`` (a sparse product's index join)."""
    order = np.argsort(k_right, kind="stable")
    counts = np.bincount(k_right, minlength=nk)
    starts = np.cumsum(counts) - counts
    rep = counts[k_left]
    total = int(rep.sum())
    li = np.repeat(np.arange(k_left.shape[0]), rep)
    offs = np.arange(total) - np.repeat(np.cumsum(rep) - rep, rep)
    rj = order[np.repeat(starts[k_left], rep) + offs]
    return li, rj


def _select_pivots(A: Triplets, zrows: int, ncols: int, c: Triplets, mode: str = "all"):
    """``(rows, cols, values)`` of the pivots (at most one per equality row)."""
    const = A.pars == NONE
    bad_cols = np.zeros(ncols, dtype=bool)
    bad_cols[A.cols[~const]] = True
    # Objective variables stay: substituting them would move the objective into an offset
    # the solver does not see, and its relative gap test would then be taken on a
    # different (possibly much larger) number.  (c is a column: its "rows" are columns.)
    bad_cols[c.rows] = True
    bad_rows = np.zeros(zrows, dtype=bool)
    bad_rows[A.rows[(~const) & (A.rows < zrows)]] = True
    zc = const & (A.rows < zrows)
    key = A.rows[zc] * ncols + A.cols[zc]
    ukey, _, inv = unique_inverse(key)
    zval = np.bincount(inv, weights=A.vals[zc], minlength=ukey.shape[0])
    nz = zval != 0.0
    ukey, zval = ukey[nz], zval[nz]
    zrow, zcol = ukey // ncols, ukey % ncols
    count = np.bincount(zcol, minlength=ncols)
    rowmax = np.zeros(zrows)
    np.maximum.at(rowmax, zrow, np.abs(zval))
    ok = (count[zcol] == 1) & ~bad_cols[zcol] & ~bad_rows[zrow]
    ok &= np.abs(zval) >= PIVOT_RATIO * rowmax[zrow]
    if mode == "singletons":  # rows that fix one entry to a constant: no fill-in at all
        ok &= np.bincount(zrow, minlength=zrows)[zrow] == 1
    zrow, zcol, zval = zrow[ok], zcol[ok], zval[ok]
    # Per row: the largest |value|, ties to the lowest column.
    order = np.lexsort((zcol, -np.abs(zval), zrow))
    zrow, zcol, zval = zrow[order], zcol[order], zval[order]
    first = np.ones(zrow.shape[0], dtype=bool)
    first[1:] = zrow[1:] != zrow[:-1]
    return zrow[first], zcol[first], zval[first]


def eliminate(A: Triplets, b: Triplets, c: Triplets, offset: Triplets, zrows: int,
              shape: tuple[int, int], npar: int, mode: str = "all"):
    """Apply the reduction to conic triplets (see module docstring).

    ``mode`` is ``"all"`` (every eligible row) or ``"singletons"`` (only rows with
    a single entry, which fix that entry to a constant).

    ``A`` has shape ``shape`` (rows: the zero cone first, ``zrows`` of them);
    ``b`` is a column (its ``cols`` are 0), ``c`` a column over the variables and
    ``offset`` a 1x1.  Returns ``(A, b, c, offset, shape, zrows, elimination)``
    of the reduced problem.
    """
    nrows, ncols = shape
    if mode not in ("all", "singletons"):
        raise ValueError(f"elimination mode must be 'all' or 'singletons', got {mode!r}")
    prow, pcol, pval = _select_pivots(A, zrows, ncols, c, mode)
    if prow.shape[0] == ncols:  # keep one variable: the solver, not this code, decides feasibility
        prow, pcol, pval = prow[:-1], pcol[:-1], pval[:-1]
    npiv = prow.shape[0]
    i64 = np.int64
    none = np.zeros(0, i64)
    if npiv == 0:
        el = Elimination(ncols, np.arange(ncols), pcol, prow, pval, none, none, np.zeros(0),
                         none, none, np.zeros(0))
        return A, b, c, offset, shape, zrows, el
    is_prow = np.zeros(nrows, dtype=bool)
    is_prow[prow] = True
    is_pcol = np.zeros(ncols, dtype=bool)
    is_pcol[pcol] = True
    k_of_row = np.full(nrows, -1, dtype=i64)
    k_of_row[prow] = np.arange(npiv)
    k_of_col = np.full(ncols, -1, dtype=i64)
    k_of_col[pcol] = np.arange(npiv)
    inv_d = 1.0 / pval
    keep = np.flatnonzero(~is_pcol)
    new_col = np.full(ncols, -1, dtype=i64)
    new_col[keep] = np.arange(keep.shape[0])
    new_row = np.cumsum(~is_prow) - 1

    # R: the pivot rows without their pivots (constant by the choice of pivots).
    in_p = is_prow[A.rows]
    rest = in_p & ~is_pcol[A.cols]
    r_k, r_col, r_val = k_of_row[A.rows[rest]], A.cols[rest], A.vals[rest]
    # E D^-1: each pivot column's entries outside its pivot row, divided by the pivot.
    ecol = is_pcol[A.cols] & ~in_p
    e_row, e_k = A.rows[ecol], k_of_col[A.cols[ecol]]
    e_f = A.vals[ecol] * inv_d[e_k]
    # Right-hand sides of the pivot rows.
    bp = is_prow[b.rows]
    bp_k, bp_par, bp_val = k_of_row[b.rows[bp]], b.pars[bp], b.vals[bp]

    # A' = A_rest - E D^-1 R ;  b' = b - E D^-1 b_P
    li, rj = _join(e_k, r_k, npiv)
    a_keep = A.take(~in_p & ~is_pcol[A.cols])
    a_fill = Triplets(e_row[li], r_col[rj], np.full(li.shape[0], NONE, i64), -e_f[li] * r_val[rj])
    A2 = Triplets.concat([a_keep, a_fill])
    A2 = Triplets(new_row[A2.rows], new_col[A2.cols], A2.pars, A2.vals)
    li, bj = _join(e_k, bp_k, npiv)
    b_keep = b.take(~bp)
    b_fill = Triplets(e_row[li], np.zeros(li.shape[0], i64), bp_par[bj], -e_f[li] * bp_val[bj])
    b2 = Triplets.concat([b_keep, b_fill])
    b2 = Triplets(new_row[b2.rows], b2.cols, b2.pars, b2.vals)
    # Pivots never carry objective terms (see _select_pivots): c only loses those columns.
    c2 = Triplets(new_col[c.rows], c.cols, c.pars, c.vals)
    off2 = offset

    # Pivot columns whose only other entry is a pure PSD row ``s_i = a x_j`` (a Gram entry).
    row_nnz = np.bincount(A.rows, minlength=nrows)
    col_out = np.bincount(A.cols[ecol], minlength=ncols)
    has_b = np.zeros(nrows, dtype=bool)
    has_b[b.rows] = True
    pure = ecol & (col_out[A.cols] == 1) & (row_nnz[A.rows] == 1) & ~has_b[A.rows]
    el = Elimination(ncols, keep, pcol, prow, pval, r_k, new_col[r_col], r_val,
                     A.cols[pure].astype(i64), new_row[A.rows[pure]].astype(i64),
                     -1.0 / A.vals[pure])
    return A2, b2, c2, off2, (nrows - npiv, keep.shape[0]), zrows - npiv, el
