r"""Kind ``leader_region``: a leader PI region and its polynomial feedback (SPEC §6).

Claim
-----
For the sampled Elisa-3 unicycle (velocity commands, the robot's real
zero-order-hold step with ``Ts``), with the look-ahead point
``p_h = p + d(cos θ, sin θ)``, ``e = (p_h − ξ)/L`` and the feedback
``v = v_max Kv(a, b)``, ``ω = omega_max Kw(a, b)`` (``a, b`` the body-frame
error, below), the set ``Ξ = {x : V(x) = W(a, b) <= 1}`` satisfies, for every
heading and every centre ``ξ`` (translation invariance):

* ``V(x⁺) <= λ V(x)`` on ``Ξ`` (contraction, so invariance; no core);
* ``|v| <= v_max``, ``|ω| <= omega_max`` on ``Ξ``;
* every robot centre of ``Ξ`` is within ``R`` of ``ξ`` (footprint disc; the
  stored polygon contains the disc);
* every state with ``|p − ξ| <= ρ_c`` (resp. ``|p_h − ξ| <= ρ_h``), any heading,
  is in ``Ξ`` (inscribed discs).

Verification (numpy + :mod:`fractions`, no solver, no sympy): the exact map
and the identities / bounds of the true step are rebuilt from the stored model
data (``Ts``, ``d``, limits, scales) below; every SOS identity (contraction,
four input limits, footprint, two inscribed discs) is rebuilt in exact
rational arithmetic from ``W``, ``K``, the stored multipliers and Gram
matrices, rounded, and proved with :func:`~sosdesign.sos.check.check_sos`
plus a rigorous bound on the rounding (:func:`exact_sos_check`); SOS
multipliers are ``z^T S z`` with ``S`` proved PSD.  Integrity rows check the
constraint set, the claim's consistency with the model, the stored
world-frame polynomials, and (numerically) the exact map against
:func:`~sosdesign.models.unicycle_step.unicycle_zoh_step`.

Falsification samples ``Ξ`` (half on its boundary), all headings, random
centres, and steps the TRUE plant once: next state in ``Ξ`` and contracted,
inputs within the limits, centres in the footprint, inscribed discs inside.

The model
---------

numpy + :mod:`fractions` only (no sympy, no solver): the verifier rebuilds
every polynomial from this exact model, and the synthesis
(:mod:`sosdesign.synthesis.leader`, through :mod:`sosdesign.synthesis.leader_model`)
uses the same formulas rounded to floats.

Why a look-ahead point (Brockett)
---------------------------------
No continuous time-invariant feedback stabilises the unicycle to a full pose
(Brockett's condition fails: the map ``(x, u) -> f(x, u)`` does not cover a
neighbourhood of 0 -- no ``(v, ω)`` gives a sideways velocity).  The
look-ahead point ``p_h = p + d (cos θ, sin θ)`` is fully actuated,
``ṗ_h = R(θ) diag(1, d) (v, ω)``, so it can be regulated to a point ``ξ``
while the heading stays free; the region ``Ξ`` is then a set of full poses
whose look-ahead points are near ``ξ``, for *every* heading.

Body-frame reduction (exact)
----------------------------
With ``e = p_h − ξ`` and the heading's rotation ``R(θ)``, the body-frame error
``q = (a, b) = R(θ)^T e`` (``a`` along-track, ``b`` cross-track) is
rotation invariant: the whole closed loop commutes with rotations of the
plane, so ``V`` and ``K`` are taken as functions of ``q`` only,

.. math::
    V(e, s, c) = W(a, b),\quad K(e, s, c) = K_b(a, b),\qquad
    a = c\,e_x + s\,e_y,\ b = −s\,e_x + c\,e_y,

polynomials in ``(e, s, c)`` (degree 2 in ``(e, s, c)`` per degree of ``W``).
The robot's **zero-order-hold step** (the arc, SPEC §3.4; ``δ = Ts ω``) in
these coordinates is, exactly (``p⁺ = p + v Ts R(θ)(S, C)``,
``S = sin δ/δ``, ``C = (1 − cos δ)/δ``, ``R(θ⁺) = R(θ)R(δ)``):

.. math::
    q^+ = R(−δ)\,(q − d e_1) + d e_1 + v T_s (S, −C),

i.e. ``a⁺ = cos δ (a − d) + sin δ b + d + Ts v S``,
``b⁺ = −sin δ (a − d) + cos δ b − Ts v C``.  It is polynomial in ``q``,
``v`` and the four bounded unknowns

* ``γc = cos δ = 1 + sc·wc``,   ``γs = sin δ = ss·gs``,
* ``S = 1 + sa·ba``,            ``C = sb·bb``,

(``sc, ss, sa, sb`` are scale constants of order ``δmax²/2``, ``δmax``,
``δmax²/6``, ``δmax/2``, ``δmax = Ts ω_max``), which satisfy, for every
``|δ| ≤ δmax`` (guaranteed on ``Ξ`` by the certified input limit on ``ω``):

* ``circle``:    ``γc² + γs² = 1``;
* ``sin_link``:  ``γs = δ S``            (``sin δ = δ · sin δ/δ``);
* ``arc_link``:  ``δ C = 1 − γc``        (``(1 − cos δ)/δ · δ``);
* ``cos_lower``: ``γc ≥ 1 − δmax²/2``;   ``cos_upper``: ``γc ≤ 1``;
* ``S_range``:   ``−δmax²/6 ≤ S − 1 ≤ 0``; ``C_range``: ``|C| ≤ δmax/2``.

These are *identities and bounds of the true map*, not approximations: the
SOS program treats ``(wc, gs, ba, bb)`` as unknowns constrained by them (the
remainder is a bounded unknown with S-procedure multipliers), so the
certificate is about the robot's real step.  Setting ``γc = 1``,
``γs = δ``, ``S = 1``, ``C = 0`` would give the (wrong) Euler map of the
recast variables.

Units: lengths in units of ``L`` (default 0.1 m), inputs as fractions of
their limits: ``v = v_max·ṽ``, ``ω = ω_max·ω̃``; ``|ṽ| ≤ 1``, ``|ω̃| ≤ 1``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from sosdesign.errors import CertificateError
from sosdesign.models.unicycle_step import unicycle_zoh_step

from . import CheckRow, KindBase

__all__ = [
    "KIND",
    "LeaderRegionKind",
    "REQUIRED_CONSTRAINTS",
    "exact_sos_check",
    "model_check",
    "region_evaluator",
    "region_parameters",
    "sample_region",
    "world_polynomials",
    "BODY_VARS",
    "STATE_VARS",
    "UNKNOWN_VARS",
    "WORLD_VARS",
    "EQUALITY_NAMES",
    "INEQUALITY_NAMES",
    "FPoly",
    "LeaderModel",
    "exact",
    "body_coordinates",
    "true_unknowns",
]

#: Scaled body-frame error (look-ahead point minus centre, units of ``L``).
STATE_VARS = ("a", "b")
#: Scaled unknowns of the true step: ``cos δ = 1 + sc wc``, ``sin δ = ss gs``,
#: ``S = 1 + sa ba``, ``C = sb bb``.
UNKNOWN_VARS = ("wc", "gs", "ba", "bb")
BODY_VARS = STATE_VARS + UNKNOWN_VARS
#: World-frame variables of ``V`` and ``K``: look-ahead error in units of ``L``
#: (``e = (p_h − ξ)/L``) and the heading's ``sin``, ``cos``.
WORLD_VARS = ("ex", "ey", "s", "c")
#: Names of the equalities and inequalities (``g >= 0``) on the unknowns.
EQUALITY_NAMES = ("circle", "sin_link", "arc_link")
INEQUALITY_NAMES = ("cos_lower", "cos_upper", "S_range", "C_range")
#: Variables that vanish at the centre of the region (``q = 0`` forces
#: ``δ = 0``, so ``γs = 0`` and ``γc = 1``); ``ba``, ``bb`` stay free there.
VANISHING_VARS = ("a", "b", "wc", "gs")


def exact(x) -> Fraction:
    """The exact rational value of a float / int / Fraction (refuses non-finite values)."""
    if isinstance(x, Fraction):
        return x
    if isinstance(x, (bool, np.bool_)):
        raise TypeError("booleans are not numbers here")
    if isinstance(x, (int, np.integer)):
        return Fraction(int(x))
    f = float(x)
    if not math.isfinite(f):
        raise ValueError(f"non-finite value {x!r}")
    return Fraction(f)


# ----------------------------------------------------------------------------------
# exact sparse polynomials
# ----------------------------------------------------------------------------------


class FPoly:
    """A sparse polynomial with exact :class:`~fractions.Fraction` coefficients.

    ``terms`` maps exponent tuples (over :attr:`vars`) to non-zero Fractions.
    Binary operations require the same variable tuple (use :meth:`over`).
    """

    __slots__ = ("vars", "terms")

    def __init__(self, vars: Sequence[str], terms: Mapping[tuple, Fraction] | None = None):
        self.vars = tuple(vars)
        n = len(self.vars)
        clean = {}
        for e, c in (terms or {}).items():
            e = tuple(int(k) for k in e)
            if len(e) != n or any(k < 0 for k in e):
                raise ValueError(f"bad exponent {e} for variables {self.vars}")
            c = exact(c)
            if c:
                clean[e] = clean.get(e, Fraction(0)) + c
                if not clean[e]:
                    del clean[e]
        self.terms = clean

    # -- constructors --------------------------------------------------------------
    @classmethod
    def const(cls, value, vars: Sequence[str]) -> FPoly:
        return cls(vars, {(0,) * len(tuple(vars)): exact(value)})

    @classmethod
    def var(cls, name: str, vars: Sequence[str]) -> FPoly:
        vars = tuple(vars)
        e = [0] * len(vars)
        e[vars.index(name)] = 1
        return cls(vars, {tuple(e): Fraction(1)})

    @classmethod
    def variables(cls, vars: Sequence[str]) -> tuple[FPoly, ...]:
        return tuple(cls.var(v, vars) for v in vars)

    @classmethod
    def from_arrays(cls, vars: Sequence[str], exps, coefs) -> FPoly:
        """From exponent rows and float coefficients (each float taken exactly)."""
        exps = np.asarray(exps, dtype=np.int64).reshape(-1, len(tuple(vars)))
        coefs = np.asarray(coefs, dtype=np.float64).reshape(-1)
        if exps.shape[0] != coefs.shape[0]:
            raise ValueError("exponents and coefficients disagree in length")
        out: dict = {}
        for row, c in zip(exps.tolist(), coefs.tolist()):
            key = tuple(row)
            out[key] = out.get(key, Fraction(0)) + exact(c)
        return cls(vars, out)

    @classmethod
    def from_polynomial(cls, p, vars: Sequence[str] | None = None) -> FPoly:
        """From a :class:`~sosdesign.poly.Polynomial` (float coefficients taken exactly)."""
        if vars is not None:
            p = p.with_vars(tuple(vars))
        return cls.from_arrays(p.vars, p.exps, p.coefs)

    @classmethod
    def gram(cls, vars: Sequence[str], basis, G) -> FPoly:
        """``z^T G_s z`` exactly, ``G_s = (G + G^T)/2`` (exact symmetric part of a float matrix)."""
        basis = np.asarray(basis, dtype=np.int64)
        G = np.asarray(G, dtype=np.float64)
        k = basis.shape[0]
        if G.shape != (k, k):
            raise ValueError(f"Gram matrix of shape {G.shape} for a basis of {k} monomials")
        out: dict = {}
        rows = basis.tolist()
        Gl = G.tolist()
        for i in range(k):
            for j in range(k):
                c = (exact(Gl[i][j]) + exact(Gl[j][i])) / 2
                if c:
                    key = tuple(x + y for x, y in zip(rows[i], rows[j]))
                    out[key] = out.get(key, Fraction(0)) + c
        return cls(vars, out)

    # -- inspection ----------------------------------------------------------------
    @property
    def degree(self) -> int:
        return max((sum(e) for e in self.terms), default=-1)

    def is_zero(self) -> bool:
        return not self.terms

    def coefficient(self, exp) -> Fraction:
        return self.terms.get(tuple(exp), Fraction(0))

    def over(self, vars: Sequence[str]) -> FPoly:
        """The same polynomial over another variable tuple (containing every used one)."""
        vars = tuple(vars)
        if vars == self.vars:
            return self
        pos = {v: i for i, v in enumerate(vars)}
        out = {}
        for e, c in self.terms.items():
            new = [0] * len(vars)
            for v, k in zip(self.vars, e):
                if k:
                    if v not in pos:
                        raise ValueError(f"variable {v!r} occurs but is not in {vars}")
                    new[pos[v]] = k
            out[tuple(new)] = c
        return FPoly(vars, out)

    # -- arithmetic ----------------------------------------------------------------
    def _coerce(self, other) -> FPoly:
        if isinstance(other, FPoly):
            if other.vars != self.vars:
                raise ValueError(f"variable tuples differ: {self.vars} vs {other.vars}")
            return other
        return FPoly.const(exact(other), self.vars)

    def __add__(self, other):
        o = self._coerce(other)
        out = dict(self.terms)
        for e, c in o.terms.items():
            s = out.get(e, Fraction(0)) + c
            if s:
                out[e] = s
            else:
                out.pop(e, None)
        r = FPoly.__new__(FPoly)
        r.vars, r.terms = self.vars, out
        return r

    __radd__ = __add__

    def __neg__(self):
        r = FPoly.__new__(FPoly)
        r.vars, r.terms = self.vars, {e: -c for e, c in self.terms.items()}
        return r

    def __sub__(self, other):
        return self + (-self._coerce(other))

    def __rsub__(self, other):
        return self._coerce(other) + (-self)

    def __mul__(self, other):
        if not isinstance(other, FPoly):
            c = exact(other)
            r = FPoly.__new__(FPoly)
            r.vars = self.vars
            r.terms = {e: v * c for e, v in self.terms.items()} if c else {}
            return r
        o = self._coerce(other)
        out: dict = {}
        for e1, c1 in self.terms.items():
            for e2, c2 in o.terms.items():
                e = tuple(x + y for x, y in zip(e1, e2))
                out[e] = out.get(e, Fraction(0)) + c1 * c2
        r = FPoly.__new__(FPoly)
        r.vars = self.vars
        r.terms = {e: c for e, c in out.items() if c}
        return r

    __rmul__ = __mul__

    def __pow__(self, k: int):
        if not isinstance(k, int) or k < 0:
            raise ValueError("powers must be non-negative integers")
        out = FPoly.const(1, self.vars)
        for _ in range(k):
            out = out * self
        return out

    def compose(self, mapping: Mapping[str, FPoly], vars: Sequence[str] | None = None) -> FPoly:
        """Substitute polynomials (over ``vars``) for variables; the others stay."""
        if vars is None:
            vars = next(iter(mapping.values())).vars if mapping else self.vars
        vars = tuple(vars)
        subs = []
        for v in self.vars:
            if v in mapping:
                q = mapping[v]
                if q.vars != vars:
                    q = q.over(vars)
                subs.append(q)
            else:
                subs.append(FPoly.var(v, vars))
        powers: list[dict[int, FPoly]] = [dict() for _ in self.vars]
        one = FPoly.const(1, vars)

        def power(j, k):
            if k == 0:
                return one
            cache = powers[j]
            if k not in cache:
                cache[k] = power(j, k - 1) * subs[j]
            return cache[k]

        out = FPoly(vars)
        for e, c in self.terms.items():
            term = FPoly.const(c, vars)
            for j, k in enumerate(e):
                if k:
                    term = term * power(j, k)
            out = out + term
        return out

    def diff(self, name: str) -> FPoly:
        j = self.vars.index(name)
        out = {}
        for e, c in self.terms.items():
            if e[j]:
                new = list(e)
                new[j] -= 1
                out[tuple(new)] = c * e[j]
        return FPoly(self.vars, out)

    # -- conversion ----------------------------------------------------------------
    def arrays(self) -> tuple[np.ndarray, list[Fraction]]:
        """``(exps, exact_coefs)`` in a deterministic (sorted) order."""
        keys = sorted(self.terms)
        exps = np.array(keys, dtype=np.int64).reshape(len(keys), len(self.vars))
        return exps, [self.terms[k] for k in keys]

    def float_arrays(self) -> tuple[np.ndarray, np.ndarray, list[Fraction]]:
        """``(exps, nearest float coefs, exact rounding errors coef − float)``."""
        exps, coefs = self.arrays()
        fl = np.array([float(c) for c in coefs], dtype=np.float64)
        err = [c - Fraction(f) for c, f in zip(coefs, fl.tolist())]
        return exps, fl, err

    def to_polynomial(self):
        """The nearest-float :class:`~sosdesign.poly.Polynomial` (numpy only)."""
        from sosdesign.poly.polynomial import Polynomial

        exps, fl, _ = self.float_arrays()
        return Polynomial(self.vars, exps, fl)

    def __call__(self, X) -> np.ndarray:
        """Float evaluation at points ``X`` of shape ``(..., n)`` (not exact)."""
        X = np.asarray(X, dtype=float)
        out = np.zeros(X.shape[:-1])
        for e, c in self.terms.items():
            term = np.full(X.shape[:-1], float(c))
            for j, k in enumerate(e):
                if k:
                    term = term * X[..., j] ** k
            out = out + term
        return out

    def max_abs_coef(self) -> float:
        return max((abs(float(c)) for c in self.terms.values()), default=0.0)

    def __repr__(self) -> str:
        return f"FPoly({self.to_polynomial()!r})"


# ----------------------------------------------------------------------------------
# the model
# ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class LeaderModel:
    """Data of the sampled unicycle seen from its look-ahead point (see the module docstring).

    Attributes
    ----------
    Ts : float
        Sampling period [s].
    d : float
        Look-ahead distance [m].
    v_max, omega_max : float
        Input limits [m/s], [rad/s] (the certified bounds, and the validity of
        the remainder bounds: ``|δ| <= Ts·omega_max``).
    length_unit : float
        ``L`` [m]: the body-frame error is stored as ``q / L``.
    sc, ss, sa, sb : float
        Scale constants of the unknowns (any positive floats; defaults from
        :meth:`default_scales`).
    """

    Ts: float
    d: float
    v_max: float
    omega_max: float
    length_unit: float = 0.1
    sc: float = 0.0
    ss: float = 0.0
    sa: float = 0.0
    sb: float = 0.0

    def __post_init__(self):
        for k in ("Ts", "d", "v_max", "omega_max", "length_unit"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v <= 0:
                raise ValueError(f"LeaderModel.{k} must be a positive number, got {v!r}")
            object.__setattr__(self, k, float(v))
        dmax = self.Ts * self.omega_max
        if not dmax < 1.0:
            raise ValueError(f"Ts*omega_max = {dmax:g} rad per step is too large (must be < 1)")
        defaults = {"ss": dmax, "sc": dmax * dmax / 2, "sa": dmax * dmax / 6, "sb": dmax / 2}
        for k, v in defaults.items():
            cur = getattr(self, k)
            if not cur:
                object.__setattr__(self, k, float(v))
            elif not (isinstance(cur, (int, float)) and math.isfinite(cur) and cur > 0):
                raise ValueError(f"LeaderModel.{k} must be a positive number")
            else:
                object.__setattr__(self, k, float(cur))

    # -- exact constants ----------------------------------------------------------
    @property
    def delta_max(self) -> Fraction:
        """``Ts·omega_max`` exactly (the largest turn per step on the region)."""
        return exact(self.Ts) * exact(self.omega_max)

    def constants(self) -> dict[str, Fraction]:
        """Exact constants of the map and of the bounds."""
        dm = self.delta_max
        sc, ss, sa, sb = (exact(x) for x in (self.sc, self.ss, self.sa, self.sb))
        L = exact(self.length_unit)
        return {
            "dt": exact(self.d) / L,  # look-ahead distance in units of L
            "kappa": exact(self.Ts) * exact(self.v_max) / L,  # Ts v_max / L
            "delta_max": dm,
            "sc": sc, "ss": ss, "sa": sa, "sb": sb,
            "r_c": dm * dm / (2 * sc),  # wc >= -r_c    (1 - cos d <= d^2/2)
            "r_a": dm * dm / (6 * sa),  # ba in [-r_a, 0] (1 - sin d/d <= d^2/6)
            "r_b": dm / (2 * sb),  # |bb| <= r_b   (|(1 - cos d)/d| <= |d|/2)
        }

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("Ts", "d", "v_max", "omega_max", "length_unit",
                                              "sc", "ss", "sa", "sb")}

    @classmethod
    def from_dict(cls, data: Mapping) -> LeaderModel:
        return cls(**{k: data[k] for k in ("Ts", "d", "v_max", "omega_max", "length_unit",
                                           "sc", "ss", "sa", "sb")})

    # -- polynomials ----------------------------------------------------------------
    def lift(self, p: FPoly) -> FPoly:
        """A polynomial in ``(a, b)`` (or already over the body variables) over :data:`BODY_VARS`."""
        return p.over(BODY_VARS)

    def closed_loop_map(self, Kv: FPoly, Kw: FPoly) -> tuple[FPoly, FPoly]:
        """``(a⁺, b⁺)`` over :data:`BODY_VARS` for ``ṽ = Kv(a, b)`` (``ω`` enters only the links)."""
        k = self.constants()
        a, b, wc, gs, ba, bb = FPoly.variables(BODY_VARS)
        v = self.lift(Kv)
        gc = 1 + k["sc"] * wc
        sn = k["ss"] * gs
        am = a - k["dt"]
        ap = gc * am + sn * b + k["dt"] + k["kappa"] * v * (1 + k["sa"] * ba)
        bp = -(sn * am) + gc * b - k["kappa"] * k["sb"] * v * bb
        return ap, bp

    def equalities(self, Kw: FPoly) -> dict[str, FPoly]:
        """The identities of the true step (``h = 0``), over :data:`BODY_VARS`."""
        k = self.constants()
        a, b, wc, gs, ba, bb = FPoly.variables(BODY_VARS)
        w = self.lift(Kw)
        Tw = exact(self.Ts) * exact(self.omega_max)  # delta = Tw * w
        ss2 = k["ss"] * k["ss"]
        return {
            # (1 + sc wc)^2 + (ss gs)^2 - 1 = 0, divided by ss^2
            "circle": (2 * k["sc"] / ss2) * wc + (k["sc"] * k["sc"] / ss2) * wc * wc + gs * gs,
            # ss gs = delta (1 + sa ba), divided by ss
            "sin_link": (Tw / k["ss"]) * w * (1 + k["sa"] * ba) - gs,
            # delta * sb bb = -(sc wc), divided by sc
            "arc_link": (Tw * k["sb"] / k["sc"]) * w * bb + wc,
        }

    def inequalities(self) -> dict[str, FPoly]:
        """The bounds ``g >= 0`` of the true step's unknowns, over :data:`BODY_VARS`."""
        k = self.constants()
        a, b, wc, gs, ba, bb = FPoly.variables(BODY_VARS)
        return {
            "cos_lower": wc + k["r_c"],
            "cos_upper": -wc,
            "S_range": -(ba * (ba + k["r_a"])),
            "C_range": k["r_b"] * k["r_b"] - bb * bb,
        }

    # -- world frame ----------------------------------------------------------------
    def world_substitution(self) -> dict[str, FPoly]:
        """``a, b`` as polynomials in :data:`WORLD_VARS` (both in units of ``L``)."""
        ex, ey, s, c = FPoly.variables(WORLD_VARS)
        return {"a": c * ex + s * ey, "b": c * ey - s * ex}

    def to_world(self, p: FPoly, scale=1) -> FPoly:
        """``scale · p(a(e, s, c), b(e, s, c))`` over :data:`WORLD_VARS`."""
        return p.over(STATE_VARS).compose(self.world_substitution(), WORLD_VARS) * exact(scale)

    # -- numerics for falsification ----------------------------------------------------
    def body_of_world(self, x, centre=(0.0, 0.0)) -> np.ndarray:
        """Scaled ``(a, b)`` of world states ``x = (px, py, θ)`` (float)."""
        return body_coordinates(x, self.d, centre) / self.length_unit


def body_coordinates(x, d: float, centre=(0.0, 0.0)) -> np.ndarray:
    """``q = R(θ)^T (p + d(cos θ, sin θ) − ξ)`` for states ``(..., 3)``; metres."""
    x = np.asarray(x, dtype=float)
    th = x[..., 2]
    c, s = np.cos(th), np.sin(th)
    ex = x[..., 0] + d * c - centre[0]
    ey = x[..., 1] + d * s - centre[1]
    return np.stack([c * ex + s * ey, -s * ex + c * ey], axis=-1)


def true_unknowns(model: LeaderModel, omega) -> np.ndarray:
    """Scaled true values ``(wc, gs, ba, bb)`` of the unknowns for turn rates ``omega``."""
    d = model.Ts * np.asarray(omega, dtype=float)
    S = np.sinc(d / np.pi)
    C = np.sin(0.5 * d) * np.sinc(d / (2.0 * np.pi))
    wc = -2.0 * np.sin(0.5 * d) ** 2 / model.sc
    return np.stack([wc, np.sin(d) / model.ss, (S - 1.0) / model.sa, C / model.sb], axis=-1)


def symmetric_monomials(degree: int, parity_b: int, min_degree: int = 1) -> np.ndarray:
    """Exponents ``(i, j)`` of ``a^i b^j`` with ``min_degree <= i + j <= degree`` and
    ``j ≡ parity_b (mod 2)`` (the reflection ``b -> −b`` of the problem)."""
    rows = [(i, t - i) for t in range(min_degree, degree + 1) for i in range(t, -1, -1)
            if (t - i) % 2 == parity_b]
    return np.array(rows, dtype=np.int64).reshape(-1, 2)


def monomial_count_pairs(basis: np.ndarray) -> dict[tuple, int]:
    """Number of *ordered* index pairs ``(i, j)`` with ``z_i z_j`` equal to each monomial."""
    out: dict[tuple, int] = {}
    rows = [tuple(r) for r in np.asarray(basis, dtype=np.int64).tolist()]
    for r1 in rows:
        for r2 in rows:
            key = tuple(x + y for x, y in zip(r1, r2))
            out[key] = out.get(key, 0) + 1
    return out


def iter_rows(a: np.ndarray) -> Iterable[tuple]:
    return (tuple(int(v) for v in r) for r in np.asarray(a).tolist())


# ==================================================================================
# the certificate kind
# ==================================================================================

#: ``(name, type, recipe)`` of every constraint a leader-region claim needs.
REQUIRED_CONSTRAINTS = (
    ("contraction", "sos", "leader.contraction"),
    ("input.v.upper", "sos", "leader.input"),
    ("input.v.lower", "sos", "leader.input"),
    ("input.omega.upper", "sos", "leader.input"),
    ("input.omega.lower", "sos", "leader.input"),
    ("footprint", "sos", "leader.footprint"),
    ("inscribed.centre", "sos", "leader.inscribed"),
    ("inscribed.lookahead", "sos", "leader.inscribed"),
)
INPUT_PARAMS = {
    "input.v.upper": ("v", 1), "input.v.lower": ("v", -1),
    "input.omega.upper": ("omega", 1), "input.omega.lower": ("omega", -1),
}
REL_TOL = 1e-9  # falsification: floating-point slack relative to the bound


def _round_down(x: Fraction) -> float:
    f = float(x)
    if Fraction(f) > x:
        f = math.nextafter(f, -math.inf)
    return f


def _sqrt_up(x: Fraction) -> Fraction:
    if x <= 0:
        return Fraction(0)
    f = float(x)
    if Fraction(f) < x:
        f = math.nextafter(f, math.inf)
    r = math.sqrt(f)
    while Fraction(r) * Fraction(r) < x:
        r = math.nextafter(r, math.inf)
    return Fraction(r)


def exact_sos_check(E: FPoly, basis, gram) -> tuple[bool, float, str]:
    """Prove the *exact* polynomial ``E`` SOS with the float Gram matrix ``gram``.

    ``E`` is rounded to the nearest floats ``Ê`` and :func:`~sosdesign.sos.check.check_sos`
    proves ``Ê = z^T (Q + E1) z`` with ``λmin(Q + E1) >= m``.  The exact rounding
    error ``r = E − Ê`` is a polynomial; spread over the ordered Gram pairs that
    produce each monomial it is a symmetric ``E2`` with ``z^T E2 z = r`` and
    ``||E2||_2 <= ||E2||_F = sqrt(Σ r_α² / M_α)`` (``M_α`` pairs produce ``α``).
    By Weyl, ``E = z^T (Q + E1 + E2) z`` with ``λmin >= m − ||E2||``: proved when
    that bound is positive.  Returns ``(proved, margin, reason)``.
    """
    from sosdesign.sos.check import check_sos  # numpy-only; imported lazily for the runtime

    exps, fl, err = E.float_arrays()
    basis = np.asarray(basis, dtype=np.int64)
    try:
        res = check_sos(exps, fl, basis, np.asarray(gram, dtype=np.float64))
    except Exception as exc:  # malformed data is a failed check
        return False, math.nan, f"malformed SOS data: {exc}"
    if not res.proved:
        return False, math.nan, res.reason
    M = monomial_count_pairs(basis)
    tot = Fraction(0)
    for row, r in zip(exps.tolist(), err):
        if r:
            m = M.get(tuple(row), 0)
            if m == 0:
                return False, math.nan, (f"rounding error at a monomial {tuple(row)} that no "
                                         "Gram pair produces")
            tot += r * r / m
    tau = _sqrt_up(tot)
    lower = Fraction(res.margin) - tau
    if lower > 0:
        return True, _round_down(lower), (f"Gram margin {_round_down(lower):.3g} "
                                          f"({res.method}; residual {res.residual_max:.1e}, "
                                          f"rounding {float(tau):.1e})")
    return False, math.nan, (f"Gram margin {res.margin:.3g} does not exceed the coefficient "
                             f"rounding bound {float(tau):.3g}")


def _poly_arrays(cert, prefix: str, vars: Sequence[str]) -> FPoly:
    exps = np.asarray(cert.array(f"{prefix}.exps"))
    coefs = np.asarray(cert.array(f"{prefix}.coefs"))
    if exps.dtype.kind not in "iu" or coefs.dtype != np.float64:
        raise CertificateError(f"arrays {prefix}.exps / {prefix}.coefs must be int / float64")
    if exps.ndim != 2 or exps.shape[1] != len(vars) or coefs.shape != (exps.shape[0],):
        raise CertificateError(f"arrays {prefix}.exps {exps.shape} / {prefix}.coefs "
                               f"{coefs.shape} do not describe a polynomial in {tuple(vars)}")
    if np.any(exps < 0) or not np.all(np.isfinite(coefs)):
        raise CertificateError(f"polynomial {prefix}: negative exponent or non-finite coefficient")
    return FPoly.from_arrays(vars, exps, coefs)


def sos_constraint_rows(cert, parts, recipes: Mapping) -> list:
    """One ``sos NAME`` row per stored constraint: rebuild its polynomial exactly and prove it.

    ``recipes`` maps a constraint's ``recipe`` to ``(build, vars)``: ``build(parts,
    cert, con, worst)`` returns the exact polynomial the constraint's Gram matrix
    must represent (from the model and the stored ``V``/``W``, ``K`` and
    multipliers; it appends the proved minimum eigenvalue of each multiplier it
    checks to ``worst``), ``vars`` its indeterminates.  The check never reads a
    stored residual or result polynomial.
    """
    rows = []
    for con in cert.constraints:
        name, recipe = con["name"], con["recipe"]
        if recipe not in recipes:
            rows.append(CheckRow(f"sos {name}", False, None, f"unknown recipe {recipe!r}"))
            continue
        build, vars = recipes[recipe]
        worst: list = []
        try:
            E = build(parts, cert, con, worst)
            basis, gram = _gram_pair(cert, con, "", vars)
        except (CertificateError, KeyError, IndexError, TypeError, ValueError) as exc:
            rows.append(CheckRow(f"sos {name}", False, None, f"cannot rebuild: {exc}"))
            continue
        proved, margin, why = exact_sos_check(E, basis, gram)
        if proved and worst:
            why += f"; {len(worst)} multiplier(s) PSD (min eig >= {min(worst):.2g})"
        rows.append(CheckRow(f"sos {name}", proved, margin if proved else None, why))
    return rows


def _gram_pair(cert, con, role: str, vars: Sequence[str]):
    """``(basis, gram)`` of a role of a constraint (``role`` = "" for the main Gram)."""
    pre = f"{role}." if role else ""
    bname = con["arrays"][f"{pre}basis"]
    gname = con["arrays"][f"{pre}gram"]
    basis = np.asarray(cert.array(bname))
    gram = np.asarray(cert.array(gname))
    if basis.dtype.kind not in "iu" or basis.ndim != 2 or basis.shape[1] != len(vars) \
            or np.any(basis < 0):
        raise CertificateError(f"{bname}: not a monomial basis over {tuple(vars)}")
    if gram.dtype != np.float64 or gram.shape != (basis.shape[0], basis.shape[0]):
        raise CertificateError(f"{gname}: Gram matrix of shape {gram.shape} for a basis of "
                               f"{basis.shape[0]} monomials")
    return basis.astype(np.int64), gram


def _multiplier(cert, con, role, vars, worst: list) -> FPoly:
    """An SOS multiplier ``z^T S z`` rebuilt exactly from its Gram ``S`` (proved PSD)."""
    from sosdesign.sos.check import check_psd

    basis, S = _gram_pair(cert, con, role, vars)
    if not np.array_equal(S, S.T):
        raise CertificateError(f"multiplier {role} of {con['name']}: Gram matrix not symmetric")
    res = check_psd(S)
    if not res.proved:
        raise CertificateError(f"multiplier {role} of {con['name']} is not SOS: {res.reason}")
    worst.append(res.min_eig_lower)
    return FPoly.gram(vars, basis, S)


class LeaderParts:
    """The validated pieces of a ``leader_region`` certificate (exact)."""

    def __init__(self, cert):
        m = cert.model
        c = cert.claim
        self.model = LeaderModel.from_dict(m["leader_model"])
        if tuple(m.get("body_variables", ())) != BODY_VARS or \
                tuple(m.get("world_variables", ())) != WORLD_VARS:
            raise CertificateError(f"model variables must be {BODY_VARS} / {WORLD_VARS}")
        self.lam = c["contraction"]
        if not (isinstance(self.lam, float) and 0.0 < self.lam < 1.0):
            raise CertificateError("claim.contraction must be a float in (0, 1)")
        self.W = _poly_arrays(cert, "W", STATE_VARS)
        self.Kv = _poly_arrays(cert, "Kv", STATE_VARS)
        self.Kw = _poly_arrays(cert, "Kw", STATE_VARS)
        fp = c["footprint"]
        self.R = fp["radius"]
        self.rho_c = c["inscribed_radius_centre"]
        self.rho_h = c["inscribed_radius"]
        for k, v in (("footprint.radius", self.R), ("inscribed_radius_centre", self.rho_c),
                     ("inscribed_radius", self.rho_h)):
            if not (isinstance(v, float) and math.isfinite(v) and v >= 0):
                raise CertificateError(f"claim.{k} must be a non-negative float")
        self.polygon = np.asarray(fp["polygon"], dtype=float)
        if self.polygon.ndim != 2 or self.polygon.shape[1] != 2 or len(self.polygon) < 3:
            raise CertificateError("claim.footprint.polygon must be >= 3 vertices (x, y)")


def _contraction_poly(parts: LeaderParts, cert, con, worst) -> FPoly:
    mdl = parts.model
    V = BODY_VARS
    W = mdl.lift(parts.W)
    ap, bp = mdl.closed_loop_map(parts.Kv, parts.Kw)
    Wp = parts.W.compose({"a": ap, "b": bp}, V)
    s0 = _multiplier(cert, con, "sigma0", V, worst)
    E = W * exact(parts.lam) - Wp - s0 * (1 - W)
    for nm, h in mdl.equalities(parts.Kw).items():
        eta = FPoly.from_arrays(V, cert.array(con["arrays"][f"eta.{nm}.exps"]),
                                cert.array(con["arrays"][f"eta.{nm}.coefs"]))
        E = E - eta * h
    for nm, g in mdl.inequalities().items():
        E = E - _multiplier(cert, con, f"tau.{nm}", V, worst) * g
    return E


def _input_poly(parts: LeaderParts, cert, con, worst) -> FPoly:
    which, sign = INPUT_PARAMS[con["name"]]
    p = con["params"]
    if p.get("input") != which or p.get("sign") != sign:
        raise CertificateError(f"{con['name']}: params must be input={which!r}, sign={sign}")
    K = parts.Kv if which == "v" else parts.Kw
    s = _multiplier(cert, con, "s", STATE_VARS, worst)
    return 1 - K * sign - s * (1 - parts.W)


def _disc(parts: LeaderParts, offset: Fraction, radius) -> tuple[FPoly, Fraction]:
    a, b = FPoly.variables(STATE_VARS)
    r = exact(radius) / exact(parts.model.length_unit)
    return (a - offset) * (a - offset) + b * b, r * r


def _footprint_poly(parts, cert, con, worst) -> FPoly:
    k = parts.model.constants()
    q2, R2 = _disc(parts, k["dt"], parts.R)
    s = _multiplier(cert, con, "s", STATE_VARS, worst)
    return R2 - q2 - s * (1 - parts.W)


def _inscribed_poly(parts, cert, con, worst) -> FPoly:
    k = parts.model.constants()
    about = con["params"].get("about")
    want = {"inscribed.centre": "centre", "inscribed.lookahead": "lookahead"}[con["name"]]
    if about != want:
        raise CertificateError(f"{con['name']}: params.about must be {want!r}")
    if about == "centre":
        q2, r2 = _disc(parts, k["dt"], parts.rho_c)
    else:
        q2, r2 = _disc(parts, Fraction(0), parts.rho_h)
    s = _multiplier(cert, con, "s", STATE_VARS, worst)
    return 1 - parts.W - s * (r2 - q2)


_RECIPES = {
    "leader.contraction": (_contraction_poly, BODY_VARS),
    "leader.input": (_input_poly, STATE_VARS),
    "leader.footprint": (_footprint_poly, STATE_VARS),
    "leader.inscribed": (_inscribed_poly, STATE_VARS),
}


def world_polynomials(model: LeaderModel, W: FPoly, Kv: FPoly, Kw: FPoly) -> dict[str, FPoly]:
    """``V``, ``v``, ``ω`` over :data:`WORLD_VARS` (errors in units of ``L``; physical inputs)."""
    return {"V": model.to_world(W), "Kv_world": model.to_world(Kv, model.v_max),
            "Kw_world": model.to_world(Kw, model.omega_max)}


def model_check(model: LeaderModel, n: int = 256, seed: int = 0) -> tuple[bool, float, str]:
    """Numerical identity check of the exact map and constraints against the true ZOH step.

    At ``n`` random states / inputs within the limits: the closed-loop map with
    the *true* unknowns reproduces :func:`~sosdesign.models.unicycle_step.unicycle_zoh_step`
    in body coordinates, the equalities vanish and the bounds hold.  A sanity
    check of the derivation (the derivation itself is in the module docstring).
    """
    rng = np.random.default_rng(seed)
    x = np.column_stack([rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n),
                         rng.uniform(-7, 7, n)])
    u = np.column_stack([rng.uniform(-1, 1, n) * model.v_max,
                         rng.uniform(-1, 1, n) * model.omega_max])
    u[:4, 1] = [0.0, model.omega_max, -model.omega_max, 1e-9]
    q = model.body_of_world(x)
    qp = model.body_of_world(unicycle_zoh_step(x, u, model.Ts))
    X = np.column_stack([q, true_unknowns(model, u[:, 1])])
    zero = FPoly.const(0, STATE_VARS)
    one = FPoly.const(1, STATE_VARS)
    m0 = model.closed_loop_map(zero, zero)
    m1 = model.closed_loop_map(one, one)
    vt = u[:, 0] / model.v_max
    wt = u[:, 1] / model.omega_max
    err = 0.0
    for k in range(2):
        pred = m0[k](X) + vt * (m1[k](X) - m0[k](X))
        err = max(err, float(np.abs(pred - qp[:, k]).max()))
    e0, e1 = model.equalities(zero), model.equalities(one)
    eq = max(float(np.abs(e0[nm](X) + wt * (e1[nm](X) - e0[nm](X))).max()) for nm in e0)
    ineq = min(float(g(X).min()) for g in model.inequalities().values())
    tol = 1e-10
    ok = err <= tol and eq <= tol and ineq >= -tol
    return ok, float(min(tol - err, tol - eq, ineq + tol)), (
        f"{n} random states/inputs: |map - ZOH| <= {err:.1e}, |identities| <= {eq:.1e}, "
        f"min bound {ineq:.2e} (tolerance {tol:g})")


def polygon_contains_disc(poly: np.ndarray, radius: float) -> bool:
    """Exact test: the convex polygon (either orientation) contains the disc ``|p| <= radius``."""
    P = [(exact(x), exact(y)) for x, y in np.asarray(poly, dtype=float).tolist()]
    n = len(P)
    area2 = sum(P[i][0] * P[(i + 1) % n][1] - P[(i + 1) % n][0] * P[i][1] for i in range(n))
    if area2 == 0:
        return False
    sgn = 1 if area2 > 0 else -1
    R2 = exact(radius) ** 2
    for i in range(n):
        (x1, y1), (x2, y2) = P[i], P[(i + 1) % n]
        ex, ey = x2 - x1, y2 - y1
        cross = sgn * (ex * (-y1) - ey * (-x1))  # > 0: origin on the inner side
        if cross <= 0 or cross * cross < R2 * (ex * ex + ey * ey):
            return False
        # convexity: next edge turns the same way
        x3, y3 = P[(i + 2) % n]
        if sgn * (ex * (y3 - y2) - ey * (x3 - x2)) < 0:
            return False
    return True


class LeaderRegionKind(KindBase):
    """Verifier and falsifier of ``leader_region`` certificates (see the module docstring)."""

    kind = "leader_region"
    schema_versions = (1,)

    @staticmethod
    def required_constraints(cert=None):
        return list(REQUIRED_CONSTRAINTS)

    # ---------------------------------------------------------------- rigorous
    def verify(self, cert) -> list[CheckRow]:
        from sosdesign.certificates.rigorous import constraint_set_row

        try:
            parts = LeaderParts(cert)
        except (CertificateError, KeyError, TypeError, ValueError) as exc:
            return [CheckRow("claim structure", False, None, str(exc), "integrity")]
        rows = [CheckRow("claim structure", True, None, "model, W, Kv, Kw, radii present",
                         "integrity")]
        rows.append(constraint_set_row(cert, REQUIRED_CONSTRAINTS))
        rows.append(self._consistency_row(cert, parts))
        ok, margin, why = model_check(parts.model)
        rows.append(CheckRow("model: exact ZOH map", ok, None, why, "integrity"))
        rows.append(self._world_row(cert, parts))
        rows.extend(sos_constraint_rows(cert, parts, _RECIPES))
        return rows

    @staticmethod
    def _consistency_row(cert, parts: LeaderParts) -> CheckRow:
        m, c, mdl = cert.model, cert.claim, parts.model
        try:
            tests = [
                (m["Ts"] == mdl.Ts, "model.Ts differs from the leader model's Ts"),
                (c["lookahead"] == mdl.d, "claim.lookahead differs from the model's d"),
                (c["scale"] == mdl.length_unit, "claim.scale differs from the model's unit"),
                (c["level"] == 1.0, "claim.level must be 1.0 (Xi = {V <= 1})"),
                (c["limits"]["v_max"] == mdl.v_max and c["limits"]["omega_max"] == mdl.omega_max,
                 "claim.limits differ from the limits the remainder bounds assume"),
                (c["core_level"] == 0.0, "claim.core_level must be 0 (contraction on all of Xi)"),
                (polygon_contains_disc(parts.polygon, parts.R),
                 "claim.footprint.polygon does not contain the certified footprint disc"),
                (exact(parts.rho_c) <= exact(parts.R), "inscribed radius exceeds the footprint"),
            ]
        except (KeyError, TypeError) as exc:
            return CheckRow("claim consistency", False, None, f"malformed claim: {exc}",
                            "integrity")
        for ok, why in tests:
            if not ok:
                return CheckRow("claim consistency", False, None, why, "integrity")
        return CheckRow("claim consistency", True, None,
                        "Ts, d, scale, limits, level agree; polygon contains the footprint disc",
                        "integrity")

    @staticmethod
    def _world_row(cert, parts: LeaderParts) -> CheckRow:
        polys = world_polynomials(parts.model, parts.W, parts.Kv, parts.Kw)
        for key, p in polys.items():
            try:
                exps = np.asarray(cert.array(f"{key}.exps"))
                coefs = np.asarray(cert.array(f"{key}.coefs"))
            except CertificateError as exc:
                return CheckRow("world polynomials", False, None, str(exc), "integrity")
            e2, f2, _ = p.float_arrays()
            if exps.shape != e2.shape or not (np.array_equal(exps, e2)
                                               and np.array_equal(coefs, f2)):
                return CheckRow("world polynomials", False, None,
                                f"stored {key} is not W/K composed with a = c ex + s ey, "
                                "b = c ey - s ex (rounded)", "integrity")
        return CheckRow("world polynomials", True, None,
                        "V, v, omega in (ex, ey, s, c) equal the exact composition, rounded",
                        "integrity")

    # ---------------------------------------------------------------- falsification
    def falsify(self, cert, n_samples: int, rng: np.random.Generator) -> list[CheckRow]:
        stage = "falsification"
        try:
            parts = LeaderParts(cert)
            R = region_evaluator(cert)
        except (CertificateError, KeyError, TypeError, ValueError) as exc:
            return [CheckRow("falsify", False, None, str(exc), stage)]
        mdl = parts.model
        n = max(int(n_samples), 16)
        Wf = parts.W.to_polynomial()
        q = sample_region(Wf, n, rng)  # scaled body-frame errors, half on the boundary
        N = q.shape[0]
        th = rng.uniform(-np.pi, np.pi, N)
        xi = rng.uniform(-1.0, 1.0, (N, 2))
        c, s = np.cos(th), np.sin(th)
        L, d = mdl.length_unit, mdl.d
        hx = xi[:, 0] + L * (c * q[:, 0] - s * q[:, 1])
        hy = xi[:, 1] + L * (s * q[:, 0] + c * q[:, 1])
        x = np.column_stack([hx - d * c, hy - d * s, th])
        V0, u = R.evaluate(x, xi)
        rows = []
        inside = float(V0.max())
        rows.append(CheckRow("falsify sampling", inside <= 1.0 + 1e-9, 1.0 - inside,
                             f"{N} states in Xi ({int(np.sum(np.abs(Wf(q) - 1) < 1e-9))} on the "
                             f"boundary), all headings, random centres; max V = {inside:.9f}",
                             stage))
        vm, wm = mdl.v_max, mdl.omega_max
        mu = min(1 - float(np.abs(u[:, 0]).max()) / vm, 1 - float(np.abs(u[:, 1]).max()) / wm)
        rows.append(CheckRow("falsify inputs", mu >= -REL_TOL, mu,
                             f"|v| <= {vm:g}, |omega| <= {wm:g}; worst relative margin {mu:.3g}",
                             stage))
        xp = unicycle_zoh_step(x, u, mdl.Ts)
        V1 = R.value(xp, xi)
        worst = float(V1.max())
        rows.append(CheckRow("falsify invariance (zoh)", worst <= 1.0 + REL_TOL, 1.0 - worst,
                             f"true ZOH plant, one step: max V(x+) = {worst:.6f} (<= 1)", stage))
        ratio = V1 / np.maximum(parts.lam * V0, 1e-300)
        big = V0 > 1e-6
        wr = float(ratio[big].max()) if big.any() else 0.0
        rows.append(CheckRow("falsify contraction (zoh)", wr <= 1.0 + 1e-6, 1.0 - wr,
                             f"max V(x+)/(lambda V(x)) = {wr:.6f} over states with V > 1e-6 "
                             f"(lambda = {parts.lam:g})", stage))
        # footprint: robot centres within R of xi
        dist = np.hypot(x[:, 0] - xi[:, 0], x[:, 1] - xi[:, 1])
        mf = 1 - float(dist.max()) / parts.R
        rows.append(CheckRow("falsify footprint", mf >= -REL_TOL, mf,
                             f"max |p - xi| = {dist.max():.5f} m <= R = {parts.R:.5f} m", stage))
        # inscribed discs: any heading
        for label, rho, off in (("centre", parts.rho_c, 0.0), ("lookahead", parts.rho_h, d)):
            m2 = max(n // 4, 16)
            t = rng.uniform(0, 2 * np.pi, m2)
            r = rho * np.where(np.arange(m2) % 2 == 0, 1.0, np.sqrt(rng.random(m2)))
            th2 = rng.uniform(-np.pi, np.pi, m2)
            px, py = r * np.cos(t), r * np.sin(t)  # centre (or look-ahead point) positions
            x2 = np.column_stack([px - off * np.cos(th2), py - off * np.sin(th2), th2])
            v2 = float(R.value(x2, np.zeros(2)).max())
            rows.append(CheckRow(f"falsify inscribed {label}", v2 <= 1.0 + 1e-9, 1.0 - v2,
                                 f"{m2} states with |{'p' if label == 'centre' else 'p_h'} - xi| "
                                 f"<= {rho:.5f} m, any heading: max V = {v2:.6f}", stage))
        return rows


def sample_region(W, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points of ``{W <= 1}`` in the ``(a, b)`` plane: half on the boundary (rays,
    bisection to ``W = 1`` from inside), half inside (uniform radius fraction)."""
    Wq = W.with_vars(STATE_VARS)
    t = rng.uniform(0, 2 * np.pi, n)
    u = np.column_stack([np.cos(t), np.sin(t)])
    lo = np.zeros(n)
    hi = np.full(n, 1e-3)
    for _ in range(80):
        out = Wq(hi[:, None] * u) > 1.0
        if out.all():
            break
        hi = np.where(out, hi, 2 * hi)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        ok = Wq(mid[:, None] * u) <= 1.0
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    frac = np.where(np.arange(n) % 2 == 0, 1.0, np.sqrt(rng.random(n)))
    return (lo * frac)[:, None] * u


class RegionEvaluator:
    """Numpy evaluation of a certificate's world-frame ``V`` and ``K`` (what a runtime uses)."""

    def __init__(self, V, Kv, Kw, lookahead: float, scale: float):
        self.V, self.Kv, self.Kw = V, Kv, Kw
        self.d, self.L = float(lookahead), float(scale)

    def coordinates(self, x, xi) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        xi = np.asarray(xi, dtype=float)
        th = x[..., 2]
        s, c = np.sin(th), np.cos(th)
        ex = (x[..., 0] + self.d * c - xi[..., 0]) / self.L
        ey = (x[..., 1] + self.d * s - xi[..., 1]) / self.L
        return np.stack(np.broadcast_arrays(ex, ey, s, c), axis=-1)

    def value(self, x, xi) -> np.ndarray:
        return self.V(self.coordinates(x, xi))

    def evaluate(self, x, xi):
        Z = self.coordinates(x, xi)
        return self.V(Z), np.stack([self.Kv(Z), self.Kw(Z)], axis=-1)


def region_evaluator(cert) -> RegionEvaluator:
    """The certificate's stored world-frame ``V``, ``K`` as numpy :class:`Polynomial` s."""
    from sosdesign.poly.polynomial import Polynomial

    def poly(key):
        return Polynomial(WORLD_VARS, np.asarray(cert.array(f"{key}.exps"), dtype=np.int64),
                          np.asarray(cert.array(f"{key}.coefs"), dtype=float))

    c = cert.claim
    return RegionEvaluator(poly("V"), poly("Kv_world"), poly("Kw_world"), c["lookahead"],
                           c["scale"])


def region_parameters(cert) -> dict:
    """Plain data for a runtime member (``sosdesign.runtime.regions.LeaderRegion``):
    ``V``, ``K = (v, ω)`` over ``variables`` (errors ``(p_h − ξ)/scale``), ``lookahead``,
    ``scale``, ``level``, ``footprint`` (outer polygon, CCW, relative to ``ξ``),
    ``inscribed_radius`` (look-ahead point), ``v_max``, ``omega_max``,
    ``contraction``, ``core_level``, ``Ts``."""
    ev = region_evaluator(cert)
    c = cert.claim
    return {"name": cert.name, "V": ev.V, "K": (ev.Kv, ev.Kw), "variables": WORLD_VARS,
            "lookahead": c["lookahead"], "scale": c["scale"], "level": c["level"],
            "footprint": np.asarray(c["footprint"]["polygon"], dtype=float),
            "inscribed_radius": c["inscribed_radius"],
            "inscribed_radius_centre": c["inscribed_radius_centre"],
            "v_max": c["limits"]["v_max"], "omega_max": c["limits"]["omega_max"],
            "contraction": c["contraction"], "core_level": c["core_level"],
            "Ts": cert.model["Ts"], "speed": dict(c.get("speed", {}))}


KIND = LeaderRegionKind()
