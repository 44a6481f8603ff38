"""The SOS program: decision polynomials, SOS / Positivstellensatz constraints, objectives.

An :class:`SOSProgram` is a model, not a solver: it records decision
variables (columns of one decision vector ``x``), parameters (numbers that
can change between solves without recompiling) and constraints as
:class:`~sosdesign.sos.expression.PolyExpr` objects.  :meth:`SOSProgram.compile`
reduces it to conic data (:mod:`sosdesign.sos.conic`) once; solving with new
parameter values reuses that compiled problem.

Conventions
-----------
* ``add_sos(p)``: ``p = z(x)^T Q z(x)`` with a new Gram block ``Q >= 0`` and
  coefficient matching ``coef(p) - coef(z^T Q z) = 0``, built as one sparse
  matrix per constraint.
* ``add_nonnegative_on(p, ineqs=[g], eqs=[h])``: the S-procedure /
  Positivstellensatz certificate ``p - sum sigma_i g_i - sum lambda_j h_j``
  SOS with ``sigma_i`` SOS and ``lambda_j`` free (thesis A.9).
* ``add_sos_matrix(P)``: ``y^T P(x) y`` SOS in ``(x, y)``.

Numerical hygiene: the solver sees the coefficients as given.  Scale the
indeterminates so that the region of interest has size about one (for the
Elisa-3: errors in units of 0.1 m, not metres; see
:meth:`sosdesign.poly.Polynomial.scale_vars`), and keep coefficient
magnitudes within a few orders of magnitude.  :meth:`SOSProgram.stats`
reports the coefficient range so this can be checked.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..poly.basis import gram_pairs, monomials_up_to, newton_basis
from ..poly.polynomial import Polynomial, merge_vars
from .expression import NONE, PolyExpr


@dataclass(frozen=True)
class GramBlock:
    """A symmetric decision matrix ``Q >= 0`` over a monomial basis.

    Without a ``transform`` the ``k(k+1)/2`` entries ``Q[i, j]`` (``i <= j``,
    row-major upper triangle) occupy decision columns
    ``offset ... offset + k(k+1)/2 - 1``.  With a (facially reducing) ``transform``
    ``W`` (``k x r``, exact integers, see :mod:`sosdesign.sos.facial`) the block
    represents ``Q = W R W^T`` and the columns hold the upper triangle of the
    ``r x r`` decision matrix ``R >= 0``; :attr:`size` is then ``r``, the side of
    the PSD cone.
    """

    name: str
    vars: tuple[str, ...]
    basis: np.ndarray
    offset: int
    transform: np.ndarray | None = None

    @property
    def size(self) -> int:
        """Side of the decision (PSD cone) matrix: ``k``, or ``r`` with a transform."""
        if self.transform is not None:
            return int(self.transform.shape[1])
        return int(self.basis.shape[0])

    @property
    def basis_size(self) -> int:
        """Number ``k`` of basis monomials (side of :meth:`matrix`)."""
        return int(self.basis.shape[0])

    @property
    def ncols(self) -> int:
        k = self.size
        return k * (k + 1) // 2

    def reduced_matrix(self, x: np.ndarray) -> np.ndarray:
        """The symmetric decision matrix (``R``; equal to :meth:`matrix` without transform)."""
        k = self.size
        i, j = np.triu_indices(k)
        Q = np.zeros((k, k))
        Q[i, j] = x[self.offset : self.offset + self.ncols]
        Q[j, i] = Q[i, j]
        return Q

    def matrix(self, x: np.ndarray) -> np.ndarray:
        """The ``k x k`` Gram matrix ``Q`` (``W R W^T`` with a transform) for values ``x``."""
        R = self.reduced_matrix(x)
        if self.transform is None:
            return R
        W = np.asarray(self.transform, dtype=np.float64)
        return W @ R @ W.T

    def poly(self) -> PolyExpr:
        """``z^T Q z`` (``(W^T z)^T R (W^T z)``) as an expression in the decision entries."""
        if self.transform is not None:
            from .facial import face_triplets

            monos, rows, cols, vals = face_triplets(self.basis, self.transform)
            return PolyExpr(
                self.vars, monos, rows, self.offset + cols, np.full(rows.shape[0], NONE), vals
            )
        i, j, monos, which = gram_pairs(self.basis)
        # Already canonical: unique sorted monomials, one triplet per entry; sort the
        # triplets by monomial (entries ascending within one) as the canonical form has them.
        order = np.argsort(which, kind="stable")
        vals = np.where(i == j, 1.0, 2.0)[order]
        cols = self.offset + order.astype(np.int64)
        return PolyExpr(
            self.vars, monos, which[order].astype(np.int64), cols, np.full(i.shape[0], NONE),
            vals, _clean=True,
        )


@dataclass(frozen=True)
class SOSConstraint:
    """``expr`` is SOS, with Gram block ``gram``."""

    name: str
    expr: PolyExpr
    gram: GramBlock


@dataclass(frozen=True)
class Multipliers:
    """The multipliers of a Positivstellensatz constraint (what :meth:`add_nonnegative_on` returns)."""

    name: str
    sos: tuple[PolyExpr, ...]
    free: tuple[PolyExpr, ...]
    constraint: SOSConstraint


@dataclass(frozen=True)
class Parameter:
    """A number that can be changed between solves without recompiling."""

    name: str
    index: int
    expr: PolyExpr = field(repr=False)

    def __mul__(self, other):
        return self.expr * other

    __rmul__ = __mul__

    def __add__(self, other):
        return self.expr + other

    __radd__ = __add__

    def __sub__(self, other):
        return self.expr - other

    def __rsub__(self, other):
        return other - self.expr

    def __neg__(self):
        return -self.expr


def _as_expr(e) -> PolyExpr:
    if isinstance(e, Parameter):
        return e.expr
    out = PolyExpr._coerce(e)
    if out is None:
        raise InputError(f"cannot use {type(e).__name__} as a polynomial expression")
    return out


class SOSProgram:
    """A sum-of-squares program over named indeterminates.

    Parameters
    ----------
    indeterminates : sequence of str
        Names of the polynomial variables (more may appear through expressions).
    name : str
        Used in messages and certificates.
    eliminate : {"singletons", "all", "none"} or bool
        Which coefficient-matching rows the compiler removes by solving them
        for a Gram entry no other equality contains
        (:mod:`sosdesign.sos.eliminate`).  ``"singletons"`` (default): only rows
        with one entry, i.e. entries fixed to a constant -- no fill-in, the
        rest of the problem unchanged, fewer variables (Rosenbrock n=4: 41
        instead of 67; ~30 % less solver time).  ``"all"`` (or ``True``): every
        such row (Rosenbrock n=4: 21 variables); bounds come out as accurate or
        more, but on some degenerate programs Clarabel converges worse in the
        reduced form (measured: the leader-region K-step SDPs end
        ``AlmostSolved`` where the full form ends ``Solved``), so it is opt-in.
        ``"none"`` (or ``False``): the full form.
    """

    def __init__(self, indeterminates: Sequence[str] = (), name: str = "sos",
                 eliminate: str | bool = "singletons"):
        self.name = name
        self._eliminate = _elimination_mode(eliminate)
        self.indeterminates: tuple[str, ...] = tuple(indeterminates)
        self.ncols = 0
        self.column_names: list[tuple[str, int]] = []  # (group name, count)
        self.grams: dict[str, GramBlock] = {}
        self.sos_constraints: list[SOSConstraint] = []
        self.equalities: list[tuple[str, PolyExpr]] = []  # every coefficient == 0
        self.inequalities: list[tuple[str, PolyExpr]] = []  # scalar expr >= 0
        self.psd_constraints: list[tuple[str, list[list[PolyExpr]]]] = []
        self.parameters: list[Parameter] = []
        self.param_values: list[float] = []
        self.objective: PolyExpr = PolyExpr.lift(0.0)
        self.sense = "feasibility"
        self._names: set[str] = set()
        self._compiled = None

    @property
    def eliminate(self) -> str:
        """Which rows the compiler eliminates: ``"singletons"``, ``"all"`` or ``"none"``."""
        return self._eliminate

    @eliminate.setter
    def eliminate(self, value: str | bool) -> None:
        self._eliminate = _elimination_mode(value)
        self._compiled = None

    # ------------------------------------------------------------------ bookkeeping
    def _new_name(self, name: str | None, prefix: str) -> str:
        if name is None:
            for k in itertools.count():
                cand = f"{prefix}{k}"
                if cand not in self._names:
                    name = cand
                    break
        if name in self._names:
            raise InputError(f"name {name!r} is used twice in SOS program {self.name!r}")
        self._names.add(name)
        self._compiled = None
        return name

    def _alloc(self, count: int, group: str) -> int:
        off = self.ncols
        self.ncols += count
        self.column_names.append((group, count))
        return off

    def _basis_for(self, basis, vars: tuple[str, ...]) -> np.ndarray:
        if isinstance(basis, Polynomial):
            raise InputError("pass a basis as an exponent array or a degree")
        b = np.asarray(basis, dtype=np.int64)
        if b.ndim == 0:
            return monomials_up_to(len(vars), int(b))
        if b.ndim != 2 or b.shape[1] != len(vars):
            raise InputError(f"basis has shape {b.shape}, expected (k, {len(vars)})")
        return b

    # ------------------------------------------------------------------ decision objects
    def new_variable(self, name: str | None = None) -> PolyExpr:
        """A free scalar decision variable (e.g. a level ``gamma``)."""
        name = self._new_name(name, "t")
        col = self._alloc(1, name)
        return PolyExpr.scalar(col=col)

    def new_free_poly(
        self, degree_or_basis, vars: Sequence[str] | None = None, name: str | None = None,
        min_degree: int = 0,
    ) -> PolyExpr:
        """A polynomial with free coefficients over a basis (exponent rows) or all monomials
        of ``min_degree <= deg <= degree``."""
        vars = tuple(self.indeterminates if vars is None else vars)
        name = self._new_name(name, "p")
        if np.ndim(degree_or_basis) == 0:
            basis = monomials_up_to(len(vars), int(degree_or_basis), min_degree)
        else:
            basis = self._basis_for(degree_or_basis, vars)
        off = self._alloc(basis.shape[0], name)
        return PolyExpr.from_columns(vars, basis, off + np.arange(basis.shape[0]))

    def new_gram(self, basis, vars: Sequence[str] | None = None, name: str | None = None) -> GramBlock:
        """A new Gram block ``Q >= 0`` over ``basis`` (exponent rows or a half degree)."""
        vars = tuple(self.indeterminates if vars is None else vars)
        name = self._new_name(name, "Q")
        basis = self._basis_for(basis, vars)
        basis.setflags(write=False)
        k = basis.shape[0]
        block = GramBlock(name, vars, basis, self._alloc(k * (k + 1) // 2, name))
        self.grams[name] = block
        return block

    def new_sos_poly(
        self, half_degree_or_basis, vars: Sequence[str] | None = None, name: str | None = None,
        min_half_degree: int = 0,
    ) -> PolyExpr:
        """An SOS decision polynomial ``z^T Q z`` (``Q`` a new Gram block)."""
        vars = tuple(self.indeterminates if vars is None else vars)
        if np.ndim(half_degree_or_basis) == 0:
            basis = monomials_up_to(len(vars), int(half_degree_or_basis), min_half_degree)
        else:
            basis = half_degree_or_basis
        return self.new_gram(basis, vars, name).poly()

    def parameter(self, name: str, value: float) -> Parameter:
        """A parameter (e.g. a bisection level) that enters affinely."""
        self._new_name(name, "theta")
        idx = len(self.parameters)
        par = Parameter(name, idx, PolyExpr.scalar(par=idx))
        self.parameters.append(par)
        self.param_values.append(float(value))
        return par

    def set_parameter(self, par: Parameter | str, value: float) -> None:
        """Change a parameter's value; the compiled problem is reused."""
        idx = par.index if isinstance(par, Parameter) else self._param_index(par)
        self.param_values[idx] = float(value)

    def _param_index(self, name: str) -> int:
        for p in self.parameters:
            if p.name == name:
                return p.index
        raise InputError(f"SOS program {self.name!r} has no parameter {name!r}")

    # ------------------------------------------------------------------ constraints
    def add_sos(
        self, expr, name: str | None = None, basis="newton", zeros=None
    ) -> SOSConstraint:
        """Require ``expr`` to be a sum of squares.

        Parameters
        ----------
        basis : "newton", "full", int or (k, n) array
            Gram basis: Newton-polytope reduced (default), all monomials up to
            half the degree, all monomials up to a given degree, or explicit rows.
        zeros : sequence of points, optional
            Real points where ``expr`` is known to vanish (each a sequence in the
            order of ``expr``'s variables, i.e. the constraint's ``gram.vars``, or a
            mapping ``name -> value``; ints, :class:`fractions.Fraction` or floats,
            a float meaning its exact binary value).  Every Gram matrix then has
            ``z(x*)`` in its kernel, so the Gram block is facially reduced to
            ``Q = W R W^T`` with an exact integer ``W`` (``gram.transform``) and
            ``R >= 0`` the decision block (:mod:`sosdesign.sos.facial`).  A point
            that is not a zero makes the program infeasible (or its check fail).
        """
        e = _as_expr(expr)
        if zeros is not None:
            from .facial import exact_point, face_transform

            points = [exact_point(pt, e.vars) for pt in zeros]  # validated before naming
        name = self._new_name(name, "sos")
        if e.nvars == 0:
            raise InputError(f"SOS constraint {name!r} has no indeterminates; use add_inequality")
        if isinstance(basis, str):
            if basis == "newton":
                z = newton_basis(e.support())
            elif basis == "full":
                d = max(e.degree, 0)
                z = monomials_up_to(e.nvars, d // 2)
            else:
                raise InputError(f"unknown Gram basis strategy {basis!r} (newton, full)")
        else:
            z = self._basis_for(basis, e.vars)
        if zeros is None:
            block = self.new_gram(z, e.vars, name=f"{name}.gram")
        else:
            W = face_transform(z, points)
            gname = self._new_name(f"{name}.gram", "Q")
            z = np.array(z, dtype=np.int64)
            z.setflags(write=False)
            r = W.shape[1]
            block = GramBlock(gname, e.vars, z, self._alloc(r * (r + 1) // 2, gname), W)
            self.grams[gname] = block
        c = SOSConstraint(name, e, block)
        self.sos_constraints.append(c)
        self.equalities.append((name, e - block.poly()))
        return c

    def add_nonnegative_on(
        self,
        expr,
        ineqs: Sequence = (),
        eqs: Sequence = (),
        multiplier_degree: int | Sequence[int] | None = None,
        eq_multiplier_degree: int | Sequence[int] | None = None,
        name: str | None = None,
        basis="newton",
    ) -> Multipliers:
        """``expr >= 0`` on ``{g_i >= 0, h_j = 0}`` via ``expr - sum s_i g_i - sum l_j h_j`` SOS.

        Default multiplier degrees: the even number at least ``deg(expr) - deg(g_i)``
        for the SOS ``s_i``, and ``deg(expr) - deg(h_j)`` for the free ``l_j``.
        """
        e = _as_expr(expr)
        name = self._new_name(name, "psatz")
        self._names.discard(name)
        gs = [_as_expr(g) for g in ineqs]
        hs = [_as_expr(h) for h in eqs]
        vars = e.vars
        for q in gs + hs:
            vars = merge_vars(vars, q.vars)
        target_deg = max([e.degree] + [q.degree for q in gs + hs])
        sdeg = _per_constraint(multiplier_degree, len(gs), "multiplier_degree")
        ldeg = _per_constraint(eq_multiplier_degree, len(hs), "eq_multiplier_degree")
        cert = e
        sos_mults = []
        for k, g in enumerate(gs):
            d = sdeg[k] if sdeg[k] is not None else max(0, target_deg - g.degree)
            d += d % 2
            s = self.new_sos_poly(d // 2, vars, name=f"{name}.sigma{k}")
            sos_mults.append(s)
            cert = cert - s * g
        free_mults = []
        for k, h in enumerate(hs):
            d = ldeg[k] if ldeg[k] is not None else max(0, target_deg - h.degree)
            lam = self.new_free_poly(d, vars, name=f"{name}.lambda{k}")
            free_mults.append(lam)
            cert = cert - lam * h
        c = self.add_sos(cert, name=name, basis=basis)
        return Multipliers(name, tuple(sos_mults), tuple(free_mults), c)

    def add_sos_matrix(self, P, name: str | None = None, basis="newton") -> SOSConstraint:
        """Require the symmetric polynomial matrix ``P(x)`` to be SOS (``y^T P y`` SOS)."""
        rows = [[_as_expr(e) for e in row] for row in P]
        r = len(rows)
        if any(len(row) != r for row in rows):
            raise InputError("SOS matrix must be square")
        name = self._new_name(name, "sosmat")
        self._names.discard(name)
        ynames = tuple(f"{name}.y{i}" for i in range(r))
        ys = Polynomial.variables(*ynames)
        form = PolyExpr.lift(0.0)
        for i in range(r):
            for j in range(r):
                form = form + rows[i][j] * (ys[i] * ys[j])
        return self.add_sos(form, name=name, basis=basis)

    def add_psd(self, M, name: str | None = None) -> None:
        """Linear matrix inequality ``M >= 0`` with scalar affine entries."""
        rows = [[_as_expr(e) for e in row] for row in M]
        r = len(rows)
        if any(len(row) != r for row in rows):
            raise InputError("PSD constraint matrix must be square")
        for row in rows:
            for e in row:
                if e.nvars and e.degree > 0:
                    raise InputError("PSD constraint entries must be scalars; use add_sos_matrix")
        name = self._new_name(name, "lmi")
        self.psd_constraints.append((name, rows))

    def add_equality(self, expr, rhs=0.0, name: str | None = None) -> None:
        """``expr == rhs`` coefficient-wise (a polynomial identity or a scalar equation)."""
        name = self._new_name(name, "eq")
        self.equalities.append((name, _as_expr(expr) - _as_expr(rhs)))

    def add_inequality(self, expr, rhs=0.0, sense: str = ">=", name: str | None = None) -> None:
        """Scalar ``expr >= rhs`` (or ``<=``)."""
        e = _as_expr(expr) - _as_expr(rhs)
        if e.nvars and e.degree > 0:
            raise InputError("add_inequality takes scalars; use add_sos for polynomials")
        if sense == "<=":
            e = -e
        elif sense != ">=":
            raise InputError(f"unknown sense {sense!r}")
        name = self._new_name(name, "ineq")
        self.inequalities.append((name, e.with_vars(())))

    def add_bounds(self, expr, lo: float | None = None, hi: float | None = None) -> None:
        """``lo <= expr <= hi`` for a scalar (or every coefficient of a decision polynomial)."""
        e = _as_expr(expr)
        for r in range(e.exps.shape[0]):
            sel = e.rows == r
            coef = PolyExpr(
                (), np.zeros((1, 0)), np.zeros(sel.sum(), np.int64), e.cols[sel], e.pars[sel],
                e.vals[sel],
            )
            if lo is not None:
                self.add_inequality(coef, lo, ">=")
            if hi is not None:
                self.add_inequality(coef, hi, "<=")

    # ------------------------------------------------------------------ objective
    def minimize(self, expr) -> None:
        self._set_objective(expr, "min")

    def maximize(self, expr) -> None:
        self._set_objective(expr, "max")

    def _set_objective(self, expr, sense):
        e = _as_expr(expr)
        if e.nvars and e.degree > 0:
            raise InputError("the objective must be a scalar (e.g. a level or a trace)")
        self.objective = e.with_vars(())
        self.sense = sense
        self._compiled = None

    # ------------------------------------------------------------------ solving
    def compile(self):
        """Reduce to conic data (cached until the program changes)."""
        if self._compiled is None:
            from .conic import compile_program

            self._compiled = compile_program(self)
        return self._compiled

    def solve(self, solver: str = "clarabel", raise_on_failure: bool = True, **settings):
        """Compile (once) and solve; returns an :class:`~sosdesign.sos.result.SOSResult`.

        Raises
        ------
        InfeasibleError, UnboundedError, InaccurateError
            Unless ``raise_on_failure=False``, in which case the result has
            ``success == False`` and no values.
        """
        return self.compile().solve(
            np.asarray(self.param_values, dtype=float), solver, raise_on_failure, **settings
        )

    def stats(self) -> dict:
        """Sizes of the compiled problem (Gram block sizes, rows, coefficient range)."""
        return self.compile().stats()


def _elimination_mode(value) -> str:
    if value is True:
        return "all"
    if value is False or value is None:
        return "none"
    if value in ("singletons", "all", "none"):
        return value
    raise InputError(f"eliminate: expected 'singletons', 'all', 'none' or a bool, got {value!r}")


def _per_constraint(value, n: int, what: str) -> list:
    if value is None or np.ndim(value) == 0:
        return [value] * n
    value = list(value)
    if len(value) != n:
        raise InputError(f"{what} has {len(value)} entries for {n} constraints")
    return value
