"""Sparse multivariate polynomials with float coefficients over named variables.

A :class:`Polynomial` is an immutable value: a tuple of variable names, an
``(m, n)`` array of exponent rows (unique, graded-lex sorted) and an ``(m,)``
array of non-zero coefficients.  Arithmetic aligns variable sets by name, so
``x + y`` over ``('x',)`` and ``('y',)`` lives over ``('x', 'y')``.

The module is numpy-only; conversion to and from sympy lives in
:mod:`sosdesign.poly.sympy_bridge` and imports sympy lazily.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence

import numpy as np

from .monomials import EXP_DTYPE, as_exps, format_monomial, monomial_power_table, unique_rows


def _combine(exps: np.ndarray, coefs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merge duplicate exponent rows (summing coefficients) and drop exact zeros."""
    m, n = exps.shape
    if m == 0:
        return exps, coefs
    if m <= 48:
        # Small (most arithmetic): one pass through a dict, then graded-lex order.
        acc: dict[tuple, float] = {}
        for r, c in zip(map(tuple, exps.tolist()), coefs.tolist()):
            acc[r] = acc.get(r, 0.0) + c
        items = sorted((kv for kv in acc.items() if kv[1] != 0.0),
                       key=lambda kv: (sum(kv[0]), kv[0]))
        out_e = np.array([k for k, _ in items], dtype=EXP_DTYPE).reshape(len(items), n)
        return out_e, np.array([v for _, v in items], dtype=float)
    uniq, inv = unique_rows(exps)
    summed = np.bincount(inv, weights=coefs, minlength=uniq.shape[0])
    keep = summed != 0.0
    return uniq[keep], summed[keep]


def merge_vars(a: Sequence[str], b: Sequence[str]) -> tuple[str, ...]:
    """Union of two variable tuples, keeping ``a``'s order then ``b``'s new names."""
    out = list(a)
    seen = set(a)
    for name in b:
        if name not in seen:
            out.append(name)
            seen.add(name)
    return tuple(out)


def reindex_exps(exps: np.ndarray, src: Sequence[str], dst: Sequence[str]) -> np.ndarray:
    """Rewrite exponent rows over variables ``src`` as rows over ``dst`` (a superset)."""
    src = tuple(src)
    dst = tuple(dst)
    if src == dst:
        return exps
    pos = {name: k for k, name in enumerate(dst)}
    out = np.zeros((exps.shape[0], len(dst)), dtype=EXP_DTYPE)
    for j, name in enumerate(src):
        if name not in pos:
            if np.any(exps[:, j] != 0):
                raise ValueError(f"variable {name!r} occurs but is not in {dst}")
            continue
        out[:, pos[name]] = exps[:, j]
    return out


class Polynomial:
    """An immutable sparse polynomial with float coefficients.

    Parameters
    ----------
    vars : sequence of str
        Variable names, in the order of the exponent columns.
    exps : array_like, shape (m, n)
        Exponent rows (duplicates are summed).
    coefs : array_like, shape (m,)
        Coefficients.

    Examples
    --------
    >>> x, y = Polynomial.variables("x", "y")
    >>> p = (x + 2 * y) ** 2
    >>> p
    x^2 + 4*x*y + 4*y^2
    >>> float(p([1.0, 1.0]))
    9.0
    """

    __slots__ = ("vars", "exps", "coefs")
    __array_priority__ = 100  # so that ``numpy_scalar * poly`` calls our __rmul__

    def __init__(self, vars: Sequence[str], exps, coefs, *, _clean: bool = False):
        vars = tuple(vars)
        if len(set(vars)) != len(vars):
            raise ValueError(f"duplicate variable names in {vars}")
        exps = as_exps(exps, len(vars))
        coefs = np.asarray(coefs, dtype=float).reshape(-1)
        if coefs.shape[0] != exps.shape[0]:
            raise ValueError("exps and coefs disagree in length")
        if not np.all(np.isfinite(coefs)):
            raise ValueError("polynomial coefficients must be finite")
        if not _clean:
            exps, coefs = _combine(exps, coefs)
        exps.setflags(write=False)
        coefs.setflags(write=False)
        object.__setattr__(self, "vars", vars)
        object.__setattr__(self, "exps", exps)
        object.__setattr__(self, "coefs", coefs)

    def __setattr__(self, name, value):
        raise AttributeError("Polynomial is immutable")

    @classmethod
    def _make(cls, vars: tuple, exps: np.ndarray, coefs: np.ndarray) -> Polynomial:
        """Internal constructor for results of our own arithmetic (already valid, combined)."""
        out = object.__new__(cls)
        exps.setflags(write=False)
        coefs.setflags(write=False)
        object.__setattr__(out, "vars", vars)
        object.__setattr__(out, "exps", exps)
        object.__setattr__(out, "coefs", coefs)
        return out

    @classmethod
    def _merged(cls, vars: tuple, exps: np.ndarray, coefs: np.ndarray) -> Polynomial:
        """Internal: combine duplicate rows of an arithmetic result."""
        exps, coefs = _combine(exps, coefs)
        if not np.isfinite(coefs).all():
            raise ValueError("polynomial coefficients must be finite (overflow)")
        return cls._make(vars, exps, coefs)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def variables(cls, *names: str) -> tuple[Polynomial, ...]:
        """One polynomial per name, each the bare variable over all ``names``."""
        if len(names) == 1 and not isinstance(names[0], str):
            names = tuple(names[0])
        n = len(names)
        eye = np.eye(n, dtype=EXP_DTYPE)
        return tuple(cls(names, eye[i : i + 1], [1.0], _clean=True) for i in range(n))

    @classmethod
    def constant(cls, value: float, vars: Sequence[str] = ()) -> Polynomial:
        """The constant polynomial ``value`` over ``vars``."""
        vars = tuple(vars)
        return cls(vars, np.zeros((1, len(vars)), dtype=EXP_DTYPE), [float(value)])

    @classmethod
    def zero(cls, vars: Sequence[str] = ()) -> Polynomial:
        """The zero polynomial over ``vars``."""
        vars = tuple(vars)
        return cls(vars, np.zeros((0, len(vars)), dtype=EXP_DTYPE), [], _clean=True)

    @classmethod
    def from_dict(cls, terms: Mapping[tuple, float], vars: Sequence[str]) -> Polynomial:
        """Build from ``{exponent_tuple: coefficient}``."""
        vars = tuple(vars)
        if not terms:
            return cls.zero(vars)
        exps = np.array(list(terms.keys()), dtype=EXP_DTYPE).reshape(len(terms), len(vars))
        return cls(vars, exps, np.array(list(terms.values()), dtype=float))

    @classmethod
    def from_sympy(cls, expr, variables: Sequence) -> Polynomial:
        """Convert a sympy expression; raises :class:`NotPolynomialError` naming the term."""
        from .sympy_bridge import from_sympy

        return from_sympy(expr, variables)

    def to_sympy(self, symbols: Mapping | Sequence | None = None):
        """Return the sympy expression (symbols created from the names if not given)."""
        from .sympy_bridge import to_sympy

        return to_sympy(self, symbols)

    # ------------------------------------------------------------------ inspection
    @property
    def nvars(self) -> int:
        return len(self.vars)

    @property
    def nterms(self) -> int:
        return int(self.exps.shape[0])

    @property
    def degree(self) -> int:
        """Total degree (``-1`` for the zero polynomial)."""
        return int(self.exps.sum(axis=1).max()) if self.nterms else -1

    @property
    def min_degree(self) -> int:
        """Smallest total degree of a term (``-1`` for the zero polynomial)."""
        return int(self.exps.sum(axis=1).min()) if self.nterms else -1

    def degree_in(self, name: str) -> int:
        """Degree in one variable (0 if absent)."""
        if name not in self.vars or not self.nterms:
            return 0
        return int(self.exps[:, self.vars.index(name)].max())

    def is_zero(self) -> bool:
        return self.nterms == 0

    def is_constant(self) -> bool:
        return self.nterms == 0 or (self.nterms == 1 and not self.exps.any())

    def constant_term(self) -> float:
        rows = np.flatnonzero(~self.exps.any(axis=1))
        return float(self.coefs[rows[0]]) if rows.size else 0.0

    def occurring_vars(self) -> tuple[str, ...]:
        """Names of the variables that actually occur."""
        used = self.exps.any(axis=0) if self.nterms else np.zeros(self.nvars, bool)
        return tuple(v for v, u in zip(self.vars, used) if u)

    def coefficient(self, exp: Sequence[int]) -> float:
        """Coefficient of one monomial (0 if absent)."""
        exp = np.asarray(exp, dtype=EXP_DTYPE)
        hit = np.flatnonzero(np.all(self.exps == exp, axis=1))
        return float(self.coefs[hit[0]]) if hit.size else 0.0

    def to_dict(self) -> dict[tuple, float]:
        return {tuple(int(e) for e in row): float(c) for row, c in zip(self.exps, self.coefs)}

    # ------------------------------------------------------------------ variables
    def with_vars(self, vars: Sequence[str]) -> Polynomial:
        """The same polynomial over another variable tuple (must contain every used one)."""
        vars = tuple(vars)
        if vars == self.vars:
            return self
        return Polynomial(vars, reindex_exps(self.exps, self.vars, vars), self.coefs, _clean=True)

    def rename(self, mapping: Mapping[str, str]) -> Polynomial:
        """Rename variables (``{'x': 'y'}``)."""
        new = tuple(mapping.get(v, v) for v in self.vars)
        if len(set(new)) != len(new):
            return self.compose({old: Polynomial.variables(nv)[0] for old, nv in mapping.items()})
        return Polynomial(new, self.exps, self.coefs)

    def _aligned(self, other: Polynomial) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
        if self.vars == other.vars:
            return self.vars, self.exps, other.exps
        vars = merge_vars(self.vars, other.vars)
        return (
            vars,
            reindex_exps(self.exps, self.vars, vars),
            reindex_exps(other.exps, other.vars, vars),
        )

    # ------------------------------------------------------------------ arithmetic
    @staticmethod
    def _coerce(other) -> Polynomial | None:
        if isinstance(other, Polynomial):
            return other
        if isinstance(other, numbers.Real) or (
            isinstance(other, np.ndarray) and other.ndim == 0
        ):
            c = float(other)
            if c == 0.0:
                return Polynomial.zero(())
            return Polynomial._make((), np.zeros((1, 0), dtype=EXP_DTYPE), np.array([c]))
        return None

    def __add__(self, other):
        o = self._coerce(other)
        if o is None:
            return NotImplemented
        vars, ea, eb = self._aligned(o)
        return Polynomial._merged(vars, np.concatenate([ea, eb]),
                                  np.concatenate([self.coefs, o.coefs]))

    __radd__ = __add__

    def __neg__(self):
        return Polynomial._make(self.vars, self.exps, -self.coefs)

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
            if c == 0.0:
                return Polynomial.zero(self.vars)
            if not math.isfinite(c):
                raise ValueError("polynomial coefficients must be finite")
            return Polynomial._make(self.vars, self.exps, self.coefs * c)
        if not isinstance(other, Polynomial):
            return NotImplemented
        vars, ea, eb = self._aligned(other)
        if self.nterms == 0 or other.nterms == 0:
            return Polynomial.zero(vars)
        exps = (ea[:, None, :] + eb[None, :, :]).reshape(ea.shape[0] * eb.shape[0], len(vars))
        coefs = np.outer(self.coefs, other.coefs).reshape(-1)
        return Polynomial._merged(vars, exps, coefs)

    __rmul__ = __mul__

    def __truediv__(self, other):
        if isinstance(other, numbers.Real):
            return self * (1.0 / float(other))
        return NotImplemented

    def __pow__(self, k: int):
        if not isinstance(k, numbers.Integral) or k < 0:
            raise ValueError("polynomial powers must be non-negative integers")
        k = int(k)
        if k == 0:
            return Polynomial.constant(1.0, self.vars)
        result = None
        base = self
        while k:
            if k & 1:
                result = base if result is None else result * base
            k >>= 1
            if k:
                base = base * base
        return result

    def __eq__(self, other):
        o = self._coerce(other)
        if o is None:
            return NotImplemented
        d = self - o
        return d.is_zero()

    __hash__ = None  # mutable-looking arrays; use to_dict() for hashing

    def allclose(self, other, atol: float = 1e-12, rtol: float = 0.0) -> bool:
        """Coefficient-wise closeness after alignment."""
        d = self - other
        if d.is_zero():
            return True
        ref = max(np.abs(self.coefs).max(initial=0.0), 1.0)
        return bool(np.abs(d.coefs).max() <= atol + rtol * ref)

    def truncate(self, tol: float) -> Polynomial:
        """Drop terms with ``|coef| <= tol``."""
        keep = np.abs(self.coefs) > tol
        return Polynomial(self.vars, self.exps[keep], self.coefs[keep], _clean=True)

    # ------------------------------------------------------------------ calculus
    def diff(self, name: str) -> Polynomial:
        """Partial derivative with respect to ``name``."""
        if name not in self.vars:
            return Polynomial.zero(self.vars)
        j = self.vars.index(name)
        e = self.exps[:, j]
        keep = e > 0
        exps = self.exps[keep].copy()
        coefs = self.coefs[keep] * e[keep]
        exps[:, j] -= 1
        return Polynomial(self.vars, exps, coefs, _clean=True)

    def gradient(self, names: Sequence[str] | None = None) -> list[Polynomial]:
        names = self.vars if names is None else names
        return [self.diff(v) for v in names]

    # ------------------------------------------------------------------ evaluation
    def __call__(self, X) -> np.ndarray:
        """Evaluate at points.

        ``X`` is an array of shape ``(..., n)`` in the order of ``self.vars``, or
        a mapping ``{name: array}`` (broadcast together).  Returns shape ``(...)``.
        """
        if isinstance(X, Mapping):
            missing = [v for v in self.occurring_vars() if v not in X]
            if missing:
                raise ValueError(f"no value given for variable(s) {missing}")
            arrays = np.broadcast_arrays(
                *[np.asarray(X.get(v, 0.0), dtype=float) for v in self.vars]
            )
            X = np.stack(arrays, axis=-1) if arrays else np.zeros((0,))
        X = np.asarray(X, dtype=float)
        if self.nvars == 0:
            return np.full(X.shape[:-1] if X.ndim else (), self.constant_term())
        return monomial_power_table(X, self.exps) @ self.coefs

    evaluate = __call__

    def subs(self, values: Mapping[str, float]) -> Polynomial:
        """Substitute numbers for some variables; the result keeps the others."""
        keep = [v for v in self.vars if v not in values]
        if len(keep) == self.nvars:
            return self
        factor = np.ones(self.nterms)
        for j, v in enumerate(self.vars):
            if v in values:
                factor *= float(values[v]) ** self.exps[:, j]
        cols = [self.vars.index(v) for v in keep]
        return Polynomial(tuple(keep), self.exps[:, cols], self.coefs * factor)

    def compose(self, mapping: Mapping[str, Polynomial | float]) -> Polynomial:
        """Substitute polynomials for variables: ``p.compose({'x': f})`` is ``p(f, ...)``.

        Variables not in ``mapping`` stay as they are.  Used for ``V(f(x))``.
        """
        images = monomial_images(self.exps, self.vars, mapping)
        if not images:
            return Polynomial.zero(_image_vars(self.vars, mapping))
        out_vars = images[0].vars
        return Polynomial(
            out_vars,
            np.vstack([q.exps for q in images]),
            np.concatenate([q.coefs * c for q, c in zip(images, self.coefs)]),
        )

    def scale_vars(self, factors: Mapping[str, float]) -> Polynomial:
        """``q(x') = p(D x')`` for a diagonal change of units ``x = factor * x'``.

        Example: ``p`` in metres, ``factors={'x': 1e-3}`` gives ``q`` in millimetres.
        """
        scale = np.ones(self.nterms)
        for j, v in enumerate(self.vars):
            if v in factors:
                scale *= float(factors[v]) ** self.exps[:, j]
        return Polynomial(self.vars, self.exps, self.coefs * scale)

    # ------------------------------------------------------------------ printing
    def __repr__(self) -> str:
        return self.format()

    def format(self, precision: int = 6) -> str:
        """Human-readable form, e.g. ``2*x^2 - 0.5*x*y + 1``."""
        if self.nterms == 0:
            return "0"
        pieces = []
        # Highest degree first.
        for k, (row, c) in enumerate(zip(self.exps[::-1], self.coefs[::-1])):
            mono = format_monomial(row, self.vars)
            mag = abs(c)
            cs = f"{mag:.{precision}g}"
            if mono == "1":
                body = cs
            elif cs == "1":
                body = mono
            else:
                body = f"{cs}*{mono}"
            sign = "-" if c < 0 else "+"
            pieces.append((f"-{body}" if sign == "-" else body) if k == 0 else f" {sign} {body}")
        return "".join(pieces)


def _image_vars(vars: Sequence[str], mapping: Mapping) -> tuple[str, ...]:
    out: tuple[str, ...] = ()
    for name in vars:
        q = mapping.get(name)
        if q is None:
            out = merge_vars(out, (name,))
        elif isinstance(q, Polynomial):
            out = merge_vars(out, q.vars)
    return out


def monomial_images(
    exps: np.ndarray, vars: Sequence[str], mapping: Mapping[str, Polynomial | float]
) -> list[Polynomial]:
    """``[z^alpha(f)]`` for every exponent row ``alpha``: each monomial after substitution.

    Powers of each substituted polynomial are computed once and shared, so
    composing a quartic ``V`` with a polynomial map costs one product per term.
    All images share one variable tuple.
    """
    vars = tuple(vars)
    out_vars = _image_vars(vars, mapping)
    subst = []
    for name in vars:
        q = mapping.get(name)
        if q is None:
            q = Polynomial.variables(name)[0]
        elif not isinstance(q, Polynomial):
            q = Polynomial.constant(float(q))
        subst.append(q.with_vars(out_vars))
    one = Polynomial.constant(1.0, out_vars)
    tables = []
    for j, q in enumerate(subst):
        dmax = int(exps[:, j].max()) if exps.shape[0] else 0
        table = [one]
        for _ in range(dmax):
            table.append(table[-1] * q)
        tables.append(table)
    images = []
    for row in exps:
        term = one
        for j in range(len(vars)):
            if row[j]:
                term = term * tables[j][int(row[j])]
        images.append(term)
    return images


def poly_vector_call(polys: Sequence[Polynomial], X) -> np.ndarray:
    """Evaluate a list of polynomials at points ``X``; returns shape ``(..., len(polys))``."""
    return np.stack([p(X) for p in polys], axis=-1)


def jacobian(polys: Sequence[Polynomial], names: Sequence[str]) -> list[list[Polynomial]]:
    """Matrix of partial derivatives ``d polys[i] / d names[j]``."""
    return [[p.diff(v) for v in names] for p in polys]
