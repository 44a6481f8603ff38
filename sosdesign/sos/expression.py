"""Polynomials whose coefficients are affine in decision variables and parameters.

A :class:`PolyExpr` stores its coefficients as sparse triplets
``(monomial row, decision column, parameter index, value)``: the coefficient
of monomial ``r`` is ``sum(value * x[col] * theta[par])`` over its triplets,
where ``col == -1`` stands for the constant 1 and ``par == -1`` for "no
parameter".  Everything the SOS program needs (sums, products with numeric
polynomials, composition ``V(f(x))``, derivatives, coefficient matching) is
a vectorised operation on these arrays, so a program with thousands of
coefficients never builds thousands of scalar expression objects.

Products are allowed as long as every term stays affine in the decision
variables and affine in the parameters (``theta * x`` is allowed,
``x * x`` and ``theta * theta`` are not).
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence

import numpy as np
import scipy.sparse as sp

from ..poly.monomials import EXP_DTYPE, unique_inverse, unique_rows
from ..poly.polynomial import Polynomial, merge_vars, monomial_images, reindex_exps

NONE = -1  # sentinel for "constant" (col) and "no parameter" (par)


class PolyExpr:
    """A polynomial in named indeterminates with decision-affine coefficients.

    Instances are immutable; create them with :class:`~sosdesign.sos.SOSProgram`
    methods or from a :class:`~sosdesign.poly.Polynomial` via :meth:`lift`.
    """

    __slots__ = ("vars", "exps", "rows", "cols", "pars", "vals")
    __array_priority__ = 200

    def __init__(self, vars, exps, rows, cols, pars, vals, *, _clean=False):
        self.vars = tuple(vars)
        exps = np.asarray(exps, dtype=EXP_DTYPE)
        if exps.ndim != 2:
            exps = exps.reshape(len(rows) if exps.size == 0 else -1, len(self.vars))
        rows = np.asarray(rows, dtype=np.int64)
        cols = np.asarray(cols, dtype=np.int64)
        pars = np.asarray(pars, dtype=np.int64)
        vals = np.asarray(vals, dtype=float)
        if not _clean:
            exps, rows, cols, pars, vals = _canonical(exps, rows, cols, pars, vals)
        self.exps, self.rows, self.cols, self.pars, self.vals = exps, rows, cols, pars, vals

    # ------------------------------------------------------------------ constructors
    @classmethod
    def lift(cls, p: Polynomial | float, vars: Sequence[str] = ()) -> PolyExpr:
        """A numeric polynomial (or number) as a constant expression."""
        if not isinstance(p, Polynomial):
            p = Polynomial.constant(float(p), vars)
        m = p.nterms
        return cls(
            p.vars, p.exps, np.arange(m), np.full(m, NONE), np.full(m, NONE), p.coefs, _clean=True
        )

    @classmethod
    def from_columns(
        cls, vars: Sequence[str], exps: np.ndarray, cols: np.ndarray, vals=None
    ) -> PolyExpr:
        """``sum_r vals[r] * x[cols[r]] * z^{exps[r]}``: a fresh decision polynomial."""
        m = exps.shape[0]
        vals = np.ones(m) if vals is None else vals
        return cls(vars, exps, np.arange(m), cols, np.full(m, NONE), vals)

    @classmethod
    def scalar(cls, col: int | None = None, par: int | None = None, value: float = 1.0):
        """A single decision variable (``col``), parameter (``par``) or constant."""
        return cls(
            (),
            np.zeros((1, 0), dtype=EXP_DTYPE),
            [0],
            [NONE if col is None else col],
            [NONE if par is None else par],
            [value],
            _clean=value != 0.0,  # one triplet is canonical unless it is zero
        )

    # ------------------------------------------------------------------ inspection
    @property
    def nvars(self) -> int:
        return len(self.vars)

    @property
    def degree(self) -> int:
        return int(self.exps.sum(axis=1).max()) if self.exps.shape[0] else -1

    def support(self) -> np.ndarray:
        """Exponent rows that carry at least one triplet (may be non-zero)."""
        used = np.unique(self.rows)
        return self.exps[used]

    def decision_columns(self) -> np.ndarray:
        return np.unique(self.cols[self.cols != NONE])

    def is_constant(self) -> bool:
        """True when no decision variable occurs (parameters may)."""
        return bool(np.all(self.cols == NONE))

    def has_parameters(self) -> bool:
        return bool(np.any(self.pars != NONE))

    def with_vars(self, vars: Sequence[str]) -> PolyExpr:
        vars = tuple(vars)
        if vars == self.vars:
            return self
        return PolyExpr(
            vars,
            reindex_exps(self.exps, self.vars, vars),
            self.rows,
            self.cols,
            self.pars,
            self.vals,
            _clean=True,
        )

    # ------------------------------------------------------------------ arithmetic
    @staticmethod
    def _coerce(other) -> PolyExpr | None:
        if isinstance(other, PolyExpr):
            return other
        if isinstance(other, Polynomial):
            return PolyExpr.lift(other)
        if isinstance(other, numbers.Real) or (isinstance(other, np.ndarray) and other.ndim == 0):
            return PolyExpr.lift(float(other))
        return None

    def __add__(self, other):
        o = self._coerce(other)
        if o is None:
            return NotImplemented
        vars = merge_vars(self.vars, o.vars)
        a, b = self.with_vars(vars), o.with_vars(vars)
        return PolyExpr(
            vars,
            np.vstack([a.exps, b.exps]),
            np.concatenate([a.rows, b.rows + a.exps.shape[0]]),
            np.concatenate([a.cols, b.cols]),
            np.concatenate([a.pars, b.pars]),
            np.concatenate([a.vals, b.vals]),
        )

    __radd__ = __add__

    def __neg__(self):
        return PolyExpr(
            self.vars, self.exps, self.rows, self.cols, self.pars, -self.vals, _clean=True
        )

    def __sub__(self, other):
        o = self._coerce(other)
        if o is None:
            return NotImplemented
        return self + (-o)

    def __rsub__(self, other):
        o = self._coerce(other)
        if o is None:
            return NotImplemented
        return o + (-self)

    def __mul__(self, other):
        if isinstance(other, numbers.Real) or (isinstance(other, np.ndarray) and other.ndim == 0):
            c = float(other)
            return PolyExpr(
                self.vars, self.exps, self.rows, self.cols, self.pars, self.vals * c
            )
        o = self._coerce(other)
        if o is None:
            return NotImplemented
        return _product(self, o)

    __rmul__ = __mul__

    def __truediv__(self, other):
        if isinstance(other, numbers.Real):
            return self * (1.0 / float(other))
        return NotImplemented

    def __pow__(self, k: int):
        if not self.is_constant() or self.has_parameters():
            if k == 1:
                return self
            raise ValueError("only numeric expressions can be raised to powers above 1")
        raise ValueError("raise the numeric Polynomial instead")

    # ------------------------------------------------------------------ calculus
    def diff(self, name: str) -> PolyExpr:
        """Partial derivative in the indeterminate ``name``."""
        if name not in self.vars:
            return PolyExpr.lift(0.0, self.vars)
        j = self.vars.index(name)
        e = self.exps[:, j]
        mult = e[self.rows].astype(float)
        new_exps = self.exps.copy()
        new_exps[:, j] = np.maximum(e - 1, 0)
        keep = mult > 0
        return PolyExpr(
            self.vars,
            new_exps,
            self.rows[keep],
            self.cols[keep],
            self.pars[keep],
            self.vals[keep] * mult[keep],
        )

    def compose(self, mapping: Mapping[str, Polynomial | float]) -> PolyExpr:
        """Substitute numeric polynomials for indeterminates (``V(f(x))``)."""
        images = monomial_images(self.exps, self.vars, mapping)
        if not images:
            return PolyExpr.lift(0.0, self.vars)
        out_vars = images[0].vars
        counts = np.array([q.nterms for q in images], dtype=np.int64)
        if counts.sum() == 0:
            return PolyExpr.lift(0.0, out_vars)
        img_exps = np.vstack([q.exps for q in images])
        img_coefs = np.concatenate([q.coefs for q in images])
        start = np.concatenate([[0], np.cumsum(counts)[:-1]])
        # Expand every triplet over the terms of its monomial's image.
        reps = counts[self.rows]
        t_idx = np.repeat(np.arange(self.rows.shape[0]), reps)
        offs = np.arange(reps.sum()) - np.repeat(np.cumsum(reps) - reps, reps)
        img_rows = start[self.rows][t_idx] + offs
        return PolyExpr(
            out_vars,
            img_exps,
            img_rows,
            self.cols[t_idx],
            self.pars[t_idx],
            self.vals[t_idx] * img_coefs[img_rows],
        )

    # ------------------------------------------------------------------ values
    def coefficient_matrix(self, ncols: int, params: np.ndarray | None = None):
        """``(C, c0)`` with the coefficient vector ``C @ x + c0`` over ``self.exps``.

        Parameter-tagged triplets are multiplied by ``params[par]``.
        """
        vals = self.vals
        if np.any(self.pars != NONE):
            if params is None:
                raise ValueError("expression has parameters but no values were given")
            vals = vals * np.where(self.pars == NONE, 1.0, params[np.maximum(self.pars, 0)])
        m = self.exps.shape[0]
        dec = self.cols != NONE
        C = sp.csr_matrix((vals[dec], (self.rows[dec], self.cols[dec])), shape=(m, ncols))
        c0 = np.bincount(self.rows[~dec], weights=vals[~dec], minlength=m)
        return C, c0

    def evaluate(self, x: np.ndarray, params: np.ndarray | None = None) -> Polynomial:
        """The numeric polynomial for decision values ``x`` (and parameter values)."""
        vals = self.vals
        if np.any(self.pars != NONE):
            if params is None:
                raise ValueError("expression has parameters but no values were given")
            vals = vals * np.where(self.pars == NONE, 1.0, params[np.maximum(self.pars, 0)])
        xv = np.where(self.cols == NONE, 1.0, x[np.maximum(self.cols, 0)])
        coefs = np.bincount(self.rows, weights=vals * xv, minlength=self.exps.shape[0])
        return Polynomial(self.vars, self.exps, coefs)

    def __repr__(self) -> str:
        return (
            f"PolyExpr(vars={self.vars}, monomials={self.exps.shape[0]}, "
            f"terms={self.vals.shape[0]}, decision={self.decision_columns().shape[0]})"
        )


def _canonical(exps, rows, cols, pars, vals):
    """Unique monomials, merged duplicate triplets, zero triplets dropped."""
    n = exps.shape[1]
    if exps.shape[0] == 0 or rows.shape[0] == 0:
        return np.zeros((0, n), dtype=EXP_DTYPE), *(np.zeros(0, np.int64),) * 3, np.zeros(0)
    used = unique_inverse(rows)[0]
    sub = exps[used]
    uniq, inv = unique_rows(sub)
    remap = np.empty(exps.shape[0], dtype=np.int64)
    remap[used] = inv
    rows = remap[rows]
    ncol = int(cols.max()) + 2
    npar = int(pars.max()) + 2
    key = (rows * ncol + (cols + 1)) * npar + (pars + 1)
    ukey, _, kinv = unique_inverse(key)
    summed = np.bincount(kinv, weights=vals, minlength=ukey.shape[0])
    keep = summed != 0.0
    ukey = ukey[keep]
    summed = summed[keep]
    p = ukey % npar - 1
    rc = ukey // npar
    c = rc % ncol - 1
    r = rc // ncol
    # Drop monomials left without triplets.
    used_rows, _, r_new = unique_inverse(r)
    return uniq[used_rows], r_new, c, p, summed


def _product(a: PolyExpr, b: PolyExpr) -> PolyExpr:
    vars = merge_vars(a.vars, b.vars)
    a, b = a.with_vars(vars), b.with_vars(vars)
    na, nb = a.vals.shape[0], b.vals.shape[0]
    if na == 0 or nb == 0:
        return PolyExpr.lift(0.0, vars)
    ia = np.repeat(np.arange(na), nb)
    ib = np.tile(np.arange(nb), na)
    ca, cb = a.cols[ia], b.cols[ib]
    pa, pb = a.pars[ia], b.pars[ib]
    if np.any((ca != NONE) & (cb != NONE)):
        raise ValueError("product of two decision-dependent expressions is not affine")
    if np.any((pa != NONE) & (pb != NONE)):
        raise ValueError("product of two parameter-dependent expressions is not affine")
    exps = a.exps[a.rows[ia]] + b.exps[b.rows[ib]]
    return PolyExpr(
        vars,
        exps,
        np.arange(exps.shape[0]),
        np.maximum(ca, cb),
        np.maximum(pa, pb),
        a.vals[ia] * b.vals[ib],
    )
