"""Reduction of an :class:`~sosdesign.sos.program.SOSProgram` to conic standard form.

The compiled problem is, for decision vector ``x`` and parameters ``theta``::

    minimise    c(theta)^T x + d(theta)
    subject to  A(theta) x + s = b(theta),   s in K = {0}^z x R_+^l x PSD_1 x ... x PSD_p

with every cone row written as ``s = expr(x)`` for an affine expression
(so ``A = -coefficients``, ``b = constant``).  PSD blocks use Clarabel's
``svec``: upper triangle stacked by column, off-diagonals scaled by ``sqrt(2)``.

``A``, ``b`` and ``c`` depend affinely on the parameters; their sparsity
pattern is fixed at compile time and new parameter values only recompute
the data vectors (one sparse mat-vec each), so a level bisection compiles
once (the ``apply`` of a reduction) and only re-solves.  :meth:`CompiledProgram.solve`
maps the solver's ``x`` back to Gram matrices and decision polynomials
(the ``invert``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import InaccurateError, InfeasibleError, InputError, SolverError, UnboundedError
from ..poly.monomials import unique_inverse
from .eliminate import Triplets, eliminate
from .expression import NONE, PolyExpr

SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class Cone:
    """One block of the product cone: ``kind`` in ``{'zero', 'nonneg', 'psd'}``."""

    kind: str
    dim: int  # number of rows
    size: int = 0  # matrix side for PSD


@dataclass
class ConicData:
    """Conic standard-form data for given parameter values (see module docstring)."""

    A: sp.csc_matrix
    b: np.ndarray
    c: np.ndarray
    offset: float
    cones: list[Cone]

    @property
    def n(self) -> int:
        return self.A.shape[1]


class _AffineSparse:
    """A sparse matrix (or vector) with data affine in the parameters, fixed pattern."""

    def __init__(self, rows, cols, pars, vals, shape, npar):
        nrows, ncols = shape
        key = cols.astype(np.int64) * max(nrows, 1) + rows  # column-major: CSC order
        ukey, _, inv = unique_inverse(key)
        nnz = ukey.shape[0]
        self.shape = shape
        self.indices = (ukey % max(nrows, 1)).astype(np.int32)
        colidx = ukey // max(nrows, 1)
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(colidx, minlength=ncols))]).astype(
            np.int32
        )
        plain = pars == NONE
        self.has_params = not bool(plain.all())
        if self.has_params:
            self.base = np.bincount(inv[plain], weights=vals[plain], minlength=nnz)
            self.pmap = sp.csr_matrix(
                (vals[~plain], (inv[~plain], pars[~plain])), shape=(nnz, max(npar, 1))
            )
        else:
            self.base = np.bincount(inv, weights=vals, minlength=nnz)
            self.pmap = None

    def data(self, theta: np.ndarray) -> np.ndarray:
        if not self.has_params:
            return self.base
        return self.base + self.pmap @ theta

    def matrix(self, theta) -> sp.csc_matrix:
        return sp.csc_matrix((self.data(theta), self.indices, self.indptr), shape=self.shape)

    def dense_vector(self, theta) -> np.ndarray:
        """For a single-column pattern: the dense vector."""
        out = np.zeros(self.shape[0])
        out[self.indices] = self.data(theta)
        return out


class CompiledProgram:
    """The conic form of an SOS program, reusable across parameter values."""

    def __init__(self, program, A, b, c, offset, cones, build_time, elimination=None,
                 b_full=None):
        self.program = program
        self._A = A
        self._b = b
        self._c = c
        self._offset = offset
        self.cones = cones
        self.build_time = build_time
        self.n = program.ncols
        self.elimination = elimination  # how to recover eliminated variables (or None)
        self._b_full = b if b_full is None else b_full  # right-hand side before elimination

    def data(self, theta: np.ndarray) -> ConicData:
        """Conic data at parameter values ``theta``."""
        return ConicData(
            self._A.matrix(theta),
            self._b.dense_vector(theta),
            self._c.dense_vector(theta),
            float(self._offset.dense_vector(theta)[0]) if self._offset.shape[0] else 0.0,
            self.cones,
        )

    def stats(self) -> dict:
        psd = [c.size for c in self.cones if c.kind == "psd"]
        d = self._A.base
        return {
            "variables": self._A.shape[1],
            "eliminated": self.elimination.count if self.elimination is not None else 0,
            "rows": int(sum(c.dim for c in self.cones)),
            "equality_rows": int(sum(c.dim for c in self.cones if c.kind == "zero")),
            "psd_blocks": psd,
            "largest_psd": max(psd) if psd else 0,
            "nnz": int(d.shape[0]),
            "coef_range": (
                float(np.abs(d[d != 0]).min()) if np.any(d != 0) else 0.0,
                float(np.abs(d).max()) if d.size else 0.0,
            ),
            "build_time": self.build_time,
        }

    def solve(self, theta, solver="clarabel", raise_on_failure=True, **settings):
        from .result import SOSResult
        from .solvers import get_solver

        t0 = time.perf_counter()
        data = self.data(np.asarray(theta, dtype=float))
        backend = get_solver(solver)
        t1 = time.perf_counter()
        raw = backend.solve(data, **settings)
        t2 = time.perf_counter()
        prog = self.program
        sign = -1.0 if prog.sense == "max" else 1.0
        objective = None
        x = None
        if raw.status == "optimal":
            objective = sign * (float(data.c @ raw.x) + data.offset)
            x = raw.x
            if self.elimination is not None:
                x = self.elimination.invert(x, self._b_full.dense_vector(theta), raw.s)
        result = SOSResult(
            program=prog,
            status=raw.status,
            solver=backend.name,
            solver_status=raw.solver_status,
            objective=objective,
            x=x,
            params=np.array(theta, dtype=float),
            solve_time=raw.solve_time,
            setup_time=self.build_time + (t1 - t0),
            wall_time=t2 - t0,
            iterations=raw.iterations,
        )
        if raise_on_failure and not result.success:
            raise_for_status(raw.status, raw.solver_status, backend.name, prog.name)
        return result


def raise_for_status(status: str, solver_status: str, solver: str, name: str) -> None:
    """Raise the documented error for a non-optimal normalised status."""
    msg = f"SOS program {name!r}: {solver} returned {solver_status}"
    if status == "infeasible":
        raise InfeasibleError(msg + " (infeasible)", solver_status)
    if status == "unbounded":
        raise UnboundedError(msg + " (unbounded)", solver_status)
    if status == "inaccurate":
        raise InaccurateError(msg + " (did not reach its tolerances)", solver_status)
    raise SolverError(msg, solver_status)


def _rows_of(expr: PolyExpr, row0: int, scale: np.ndarray | None = None):
    """Triplets of the cone rows ``s = expr`` (one row per monomial of ``expr``)."""
    vals = expr.vals if scale is None else expr.vals * scale[expr.rows]
    return expr.rows + row0, expr.cols, expr.pars, vals


def compile_program(program) -> CompiledProgram:
    """Build the parametric conic data of ``program`` (the reduction's ``apply``)."""
    t0 = time.perf_counter()
    npar = len(program.parameters)
    A_parts = []  # (rows, cols, pars, vals) for s = expr, i.e. A = -coef, b = const
    cones: list[Cone] = []
    row = 0

    def add_expr_rows(expr: PolyExpr, scale=None):
        nonlocal row
        r, c, p, v = _rows_of(expr, row, scale)
        A_parts.append((r, c, p, v))
        m = expr.exps.shape[0]
        row += m
        return m

    # Zero cone: every coefficient of every equality expression.
    zrows = 0
    for _, e in program.equalities:
        zrows += add_expr_rows(e)
    if zrows:
        cones.append(Cone("zero", zrows))
    # Nonnegative cone: scalar inequalities.
    lrows = 0
    for _, e in program.inequalities:
        if e.exps.shape[0] == 0:  # 0 >= 0: keep one (empty) row so counts match
            e = PolyExpr((), np.zeros((1, 0)), np.zeros(0), np.zeros(0), np.zeros(0),
                         np.zeros(0), _clean=True)
        lrows += add_expr_rows(e)
    if lrows:
        cones.append(Cone("nonneg", lrows))
    # PSD cones: Gram blocks (s = svec(Q) of their own columns) and LMIs.
    for block in program.grams.values():
        k = block.size
        if k == 0:
            continue
        i, j = np.triu_indices(k)  # row-major upper triangle = column order of our columns
        # Clarabel order: upper triangle by column -> sort pairs by (j, i).
        order = np.lexsort((i, j))
        pos = np.empty_like(order)
        pos[order] = np.arange(order.shape[0])
        scale = np.where(i == j, 1.0, SQRT2)
        m = i.shape[0]
        A_parts.append(
            (row + pos, block.offset + np.arange(m), np.full(m, NONE), scale)
        )
        row += m
        cones.append(Cone("psd", m, k))
    for _, M in program.psd_constraints:
        k = len(M)
        pairs = [(i, j) for j in range(k) for i in range(j + 1)]
        for idx, (i, j) in enumerate(pairs):
            e = M[i][j]
            if e.exps.shape[0] == 0:
                continue
            e = e.with_vars(()) if e.nvars else e
            r, c, p, v = _rows_of(e, row + idx)
            A_parts.append((r, c, p, v * (1.0 if i == j else SQRT2)))
        row += len(pairs)
        cones.append(Cone("psd", len(pairs), k))

    if A_parts:
        rows = np.concatenate([p[0] for p in A_parts]).astype(np.int64)
        cols = np.concatenate([p[1] for p in A_parts]).astype(np.int64)
        pars = np.concatenate([p[2] for p in A_parts]).astype(np.int64)
        vals = np.concatenate([p[3] for p in A_parts]).astype(float)
    else:
        rows = cols = pars = np.zeros(0, np.int64)
        vals = np.zeros(0)
    if np.any(cols >= program.ncols):
        raise InputError("an expression uses a decision variable of another SOS program")
    dec = cols != NONE
    n = program.ncols
    obj = program.objective
    sign = -1.0 if program.sense == "max" else 1.0
    od = obj.cols != NONE
    zero = np.zeros
    A_t = Triplets(rows[dec], cols[dec], pars[dec], -vals[dec])
    b_t = Triplets(rows[~dec], zero((~dec).sum(), np.int64), pars[~dec], vals[~dec])
    c_t = Triplets(obj.cols[od].astype(np.int64), zero(od.sum(), np.int64),
                   obj.pars[od].astype(np.int64), sign * obj.vals[od])
    o_t = Triplets(zero((~od).sum(), np.int64), zero((~od).sum(), np.int64),
                   obj.pars[~od].astype(np.int64), sign * obj.vals[~od])
    b_full = _AffineSparse(b_t.rows, b_t.cols, b_t.pars, b_t.vals, (row, 1), npar)
    shape = (row, n)
    elimination = None
    if program.eliminate != "none" and zrows:
        A_t, b_t, c_t, o_t, shape, z2, elimination = eliminate(A_t, b_t, c_t, o_t, zrows,
                                                               shape, npar, program.eliminate)
        cones = ([Cone("zero", z2)] if z2 else []) + cones[1:]
    A = _AffineSparse(A_t.rows, A_t.cols, A_t.pars, A_t.vals, shape, npar)
    b = _AffineSparse(b_t.rows, b_t.cols, b_t.pars, b_t.vals, (shape[0], 1), npar)
    c = _AffineSparse(c_t.rows, c_t.cols, c_t.pars, c_t.vals, (shape[1], 1), npar)
    off = _AffineSparse(o_t.rows, o_t.cols, o_t.pars, o_t.vals, (1, 1), npar)
    return CompiledProgram(program, A, b, c, off, cones, time.perf_counter() - t0,
                           elimination, b_full)
