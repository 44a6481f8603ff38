r"""Kind ``torque_region``: a leader PI region for the 5-state torque model (SPEC §3.2, §6).

Claim
-----
For the Elisa-3 torque model on the flat arena, state ``x = (px, py, v, θ, ω)``,
wheel torques ``(T_L, T_R)`` held over ``Ts`` (the robot's zero-order hold):
``v' = (T_L + T_R)/(R M_v) − b v``, ``ω' = (D/2)(T_R − T_L)/(R J_v)``.  The
inputs are parametrised by two *targets*, the steady speed ``v_ss = u_v/b`` and
the turn rate at the end of the step ``ω⁺ = ω + Ts u_ω`` (a bijection with the
torques).  With the look-ahead point ``p_h = p + d(cos θ, sin θ)``, the scaled
body-frame state ``z = (a, b, v/v_max, ω/ω_max)``, ``(a, b) = R(θ)^T (p_h − ξ)/L``,
and the linear feedback ``v_ss = v_max Kv(z)``, ``ω⁺ = ω_max Kw(z)``, the set
``Ξ = {x : W(z) <= 1}`` (``W`` a positive definite quadratic form) satisfies,
for every heading and every centre ``ξ`` (translation and rotation invariance):

* ``W(z⁺) <= λ W(z)`` for the true step (contraction; the core is the
  equilibrium ``z = 0``: look-ahead point at ``ξ``, at rest);
* ``|v| <= v_max``, ``|ω| <= ω_max``, ``|v_ss| <= v_max``, ``|ω⁺| <= ω_max`` on
  ``Ξ`` (so ``v(t)``, ``ω(t)`` stay within the limits during the step) and hence
  ``|T_L|, |T_R| <= T_max`` (checked exactly from the model constants);
* every state at rest (``v = ω = 0``) with ``|p_h − ξ| <= ρ_h``, or with
  ``|p − ξ| <= ρ_c``, any heading, is in ``Ξ`` (inscribed discs, exact S-lemma).

The exact step and its polynomial nominal part
----------------------------------------------
``ε = e^{−b Ts}``; ``v(t) = v_ss + (v − v_ss) e^{−bt}``; ``ω(t)`` linear from
``ω`` to ``ω⁺``; heading change ``δ = Ts (ω + ω⁺)/2``.  In the final body frame
``q⁺ = R(−δ)(q − d̃ e1) + d̃ e1 + J/L`` (``d̃ = d/L``) with
``J = ∫ v(t) (cos ψ, sin ψ) dt``, ``ψ(t) = θ(t) − θ⁺ = −∫_t^{Ts} ω``
(so ``∫ψ = −Ts²(ω + 2ω⁺)/6``); ``v⁺ = v_ss + ε (v − v_ss)``, ``ω⁺`` exact.  The
certified map is this true step written as a **polynomial nominal map plus
bounded unknowns** (``dv = v − v_ss``, all lengths in units of ``L``):

* ``a⁺ = a + δ b + d̃ δ²/2 + (Ts v_ss + dv/b)/L + Σ_i s_i r_ai``,
* ``b⁺ = b − δ (a − d̃) − v_ss Ts² (ω + 2ω⁺)/(6L) + Σ_i s_i r_bi``,
* ``ṽ⁺ = Kv + s_v r_v``,  ``ω̃⁺ = Kw``,

one unknown per remainder term, each with a square bound ``(s_i r_i)² <= β_i²``
(``|δ| <= δm = Ts ω_max``, ``Ω = max(|ω|, |ω⁺|) <= ω_max``, ``Ω² <= O2 = ω² + ω⁺²``,
``|ψ(t)| <= (Ts − t) Ω``, ``|v(t)| <= v_max``, ``∫ e^{−bt}(Ts − t) dt <= Ts/b``,
``ε <= ε̄`` a rigorous rational bound from a partial sum of ``e^{b Ts}``):

========  ==========================================  ====================================
unknown   term of the exact step                       ``β²``
========  ==========================================  ====================================
``ra1``   ``(cos δ − 1) a``                            ``δm² δ² a²/4``
``ra2``   ``−d̃ (cos δ − 1 + δ²/2)``                    ``d̃² δm⁴ δ⁴/576``  (``δ⁴/24 <= δm²δ²/24``)
``ra3``   ``(sin δ − δ) b``                            ``δm⁴ δ² b²/36``
``ra4``   ``−ε dv/(bL)``                               ``(ε̄ dv/(bL))²``
``ra5``   ``∫ v (cos ψ − 1)/L``                        ``(v_max Ts³ O2/(6L))²``
``rb1``   ``−(sin δ − δ) a``                           ``δm⁴ δ² a²/36``
``rb2``   ``d̃ (sin δ − δ)``                            ``d̃² δm² δ⁴/36``
``rb3``   ``(cos δ − 1) b``                            ``δm² δ² b²/4``
``rb4``   ``dv ∫ e^{−bt} ψ /L``                         ``Ts² dv² O2/(bL)²``
``rb5``   ``∫ v (sin ψ − ψ)/L``                        ``(v_max ω_max Ts⁴ O2/(24L))²``
``rv``    ``ε dv / v_max``                             ``(ε̄ dv/v_max)²``
========  ==========================================  ====================================

(``|cos δ − 1| <= δ²/2``, ``|sin δ − δ| <= |δ|³/6``, ``|cos δ − 1 + δ²/2| <= δ⁴/24``.)
The true step is the map at an *admissible* choice of the unknowns: the
difference ``d_c`` in coordinate ``c`` is a sum of that coordinate's terms, so
``|d_c| <= Σ β_i`` and ``r_i = d_c β_i /(s_i Σ β_j)`` satisfies every bound
(:func:`step_witness` checks this against RK4).  A certificate that holds for
*all* admissible unknowns therefore holds for the robot.  Every bound vanishes
at the centre (second order there), is valid while the four limits hold
(certified on ``Ξ``) and has degree 4.  The first-order rotation terms ``δ b``,
``−δ a`` and ``d̃ δ²/2`` stay in the nominal map (exact), so the frame rotation
costs a round ``W`` nothing to first order.

Verification (numpy + :mod:`fractions`, no solver): the nominal map and the
bounds are rebuilt in exact rationals from the stored model constants; every
SOS identity (contraction with the S-procedure multipliers ``σ0`` on
``1 − W`` and constants ``τ_i >= 0`` on the eleven remainder bounds; eight
limit constraints) is rebuilt from the stored ``W``, ``K``, multipliers and
Gram matrices and proved
with :func:`~sosdesign.certificates.kinds.leader_region.exact_sos_check`; the
torque bound and the two inscribed discs (3x3 S-lemma matrices) are checked
exactly, and so is ``W ≻ 0``; the model row compares the map at the witness
unknowns with an RK4 integration of the torque ODE and checks every bound
numerically.
Falsification samples ``Ξ`` (half on its boundary, all headings), computes the
torques, and steps the TRUE plant (RK4 of the ODE with the torques held).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from sosdesign.errors import CertificateError

from . import CheckRow, KindBase
from .leader_region import FPoly, _multiplier, _poly_arrays, exact, sos_constraint_rows

__all__ = ["KIND", "TorqueRegionKind", "TorqueModel", "REQUIRED_CONSTRAINTS", "VARS", "STATE",
           "REMAINDERS", "LIMITS", "torque_plant_step", "epsilon_upper", "limit_name",
           "quadratic_form", "sample_ellipsoid", "model_check", "step_witness"]

STATE = ("a", "b", "v", "w")
#: One bounded unknown per remainder term (module docstring): ``ra1..ra5`` enter ``a⁺``,
#: ``rb1..rb5`` enter ``b⁺``, ``rv`` enters ``ṽ⁺``.
REMAINDERS = ("ra1", "ra2", "ra3", "ra4", "ra5", "rb1", "rb2", "rb3", "rb4", "rb5", "rv")
VARS = STATE + REMAINDERS
#: The quantities kept within [-1, 1] on the region (scaled): state v, w and targets.
LIMITS = ("v", "w", "Kv", "Kw")
REL_TOL = 1e-9


def limit_name(which: str, sign: int) -> str:
    return f"limit.{which}.{'upper' if sign > 0 else 'lower'}"


REQUIRED_CONSTRAINTS = (("contraction", "sos", "torque.contraction"),) + tuple(
    (limit_name(w, s), "sos", "torque.limit") for w in LIMITS for s in (1, -1))


def epsilon_upper(b, Ts) -> Fraction:
    """A rigorous upper bound ``ε̄`` on ``e^{−b Ts}`` (an exact binary float):
    ``(1 + 2^-20) / Σ_{k<=N} x^k/k!`` with ``x = b Ts`` (partial sums are lower bounds of
    ``e^x``; the factor keeps the speed-lag bounds strict, so a numerical check of them
    against an integration is not at the mercy of rounding)."""
    x = exact(b) * exact(Ts)
    if x <= 0:
        raise ValueError("b * Ts must be positive")
    s, term, k = Fraction(1), Fraction(1), 0
    while True:
        k += 1
        term = term * x / k
        s += term
        if term < s * Fraction(1, 10**20) and k > x:
            break
    up = (1 + Fraction(1, 2**20)) / s
    f = float(up)
    if Fraction(f) < up:
        f = math.nextafter(f, math.inf)
    return Fraction(f)


def _term_bounds(k: Mapping, vals: Mapping | None) -> dict:
    """``name -> (β², coordinate)``: the square bound of each remainder term (module
    docstring) from the constants ``k`` and the values ``vals`` (``a, b, d2 = δ², dv2 = dv²,
    O2 = ω² + ω⁺²``; exact polynomials or floats).  ``vals=None``: coordinates only."""
    coords = {"ra1": "a", "ra2": "a", "ra3": "a", "ra4": "a", "ra5": "a", "rb1": "b",
              "rb2": "b", "rb3": "b", "rb4": "b", "rb5": "b", "rv": "v"}
    if vals is None:
        return {nm: (None, c) for nm, c in coords.items()}
    Ts, L, dm, dt, bf, eps, vm, wm = (k[x] for x in ("Ts", "L", "dm", "dt", "b", "eps", "vm",
                                                     "wm"))
    a, b, d2, dv2, O2 = (vals[x] for x in ("a", "b", "d2", "dv2", "O2"))
    beta = {
        "ra1": d2 * a * a * (dm * dm / 4),  # (cos δ − 1) a
        "ra2": d2 * d2 * (dt * dt * dm**4 / 576),  # −d̃ (cos δ − 1 + δ²/2)
        "ra3": d2 * b * b * (dm**4 / 36),  # (sin δ − δ) b
        "ra4": dv2 * (eps / (bf * L)) ** 2,  # −ε dv / b
        "ra5": O2 * O2 * (vm * Ts**3 / (6 * L)) ** 2,  # ∫ v (cos ψ − 1)
        "rb1": d2 * a * a * (dm**4 / 36),  # −(sin δ − δ) a
        "rb2": d2 * d2 * (dt * dt * dm * dm / 36),  # d̃ (sin δ − δ)
        "rb3": d2 * b * b * (dm * dm / 4),  # (cos δ − 1) b
        "rb4": dv2 * O2 * (Ts / (bf * L)) ** 2,  # dv ∫ e^{−bt} ψ
        "rb5": O2 * O2 * (vm * wm * Ts**4 / (24 * L)) ** 2,  # ∫ v (sin ψ − ψ)
        "rv": dv2 * (eps / vm) ** 2,  # ε dv (speed)
    }
    return {nm: (beta[nm], coords[nm]) for nm in coords}


@dataclass(frozen=True)
class TorqueModel:
    """Data of the sampled torque model seen from the look-ahead point (module docstring).

    ``scales``: one positive scale per remainder unknown (:data:`REMAINDERS`; empty =
    default, each term's bound at a typical state).
    """

    Ts: float
    d: float
    v_max: float
    omega_max: float
    length_unit: float
    friction: float
    wheel_radius: float
    wheel_distance: float
    effective_mass: float
    effective_inertia: float
    torque_max: float
    scales: tuple = ()

    FIELDS = ("Ts", "d", "v_max", "omega_max", "length_unit", "friction", "wheel_radius",
              "wheel_distance", "effective_mass", "effective_inertia", "torque_max", "scales")

    def __post_init__(self):
        for k in self.FIELDS[:11]:
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v <= 0:
                raise ValueError(f"TorqueModel.{k} must be a positive number, got {v!r}")
            object.__setattr__(self, k, float(v))
        if not self.Ts * self.omega_max < 1.0:
            raise ValueError("TorqueModel: Ts*omega_max must be < 1 rad per step")
        sc = tuple(self.scales) if self.scales else ()
        if not sc:
            sc = self._default_scales()
        if len(sc) != len(REMAINDERS) or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                and x > 0 for x in sc):
            raise ValueError(f"TorqueModel.scales must be {len(REMAINDERS)} positive numbers")
        object.__setattr__(self, "scales", tuple(float(x) for x in sc))

    def _default_scales(self) -> tuple:
        """Each remainder's bound at ``|a| = |b| = 1`` (units of L), inputs at their limits."""
        Ts, vm, wm, L = self.Ts, self.v_max, self.omega_max, self.length_unit
        dm = Ts * wm
        vals = {"a": 1.0, "b": 1.0, "v": 1.0, "w": 1.0, "d2": dm * dm, "dv2": 4 * vm * vm,
                "O2": 2 * wm * wm}
        k = {"Ts": Ts, "vm": vm, "wm": wm, "L": L, "b": self.friction, "dt": self.d / L,
             "dm": dm, "eps": math.exp(-self.friction * Ts) * 1.01}
        out = []
        for nm in REMAINDERS:
            beta2 = _term_bounds(k, vals)[nm][0]
            out.append(float(f"{math.sqrt(beta2):.3g}"))
        return tuple(out)

    def to_dict(self) -> dict:
        out = {k: getattr(self, k) for k in self.FIELDS}
        out["scales"] = list(self.scales)
        return out

    @classmethod
    def from_dict(cls, data: Mapping) -> TorqueModel:
        return cls(**{k: data[k] for k in cls.FIELDS})

    # -- exact constants ------------------------------------------------------------
    def constants(self) -> dict[str, Fraction]:
        cached = self.__dict__.get("_constants")
        if cached is not None:
            return dict(cached)
        Ts, vm, wm, L, b, d = (exact(x) for x in (self.Ts, self.v_max, self.omega_max,
                                                  self.length_unit, self.friction, self.d))
        out = {"Ts": Ts, "vm": vm, "wm": wm, "L": L, "b": b, "dt": d / L, "dm": Ts * wm,
               "eps": epsilon_upper(self.friction, self.Ts)}
        for nm, sc in zip(REMAINDERS, self.scales):
            out[f"s.{nm}"] = exact(sc)
        object.__setattr__(self, "_constants", out)
        return dict(out)

    def torque_bound(self) -> Fraction:
        """Exact upper bound of ``|T_L|, |T_R|`` when ``|v_ss| <= v_max``, ``|ω|, |ω⁺| <= ω_max``:
        ``(b v_max R M_v + (2 ω_max/Ts) 2 R J_v / D)/2``."""
        R, D, Mv, Jv = (exact(x) for x in (self.wheel_radius, self.wheel_distance,
                                           self.effective_mass, self.effective_inertia))
        k = self.constants()
        return (k["b"] * k["vm"] * R * Mv + 2 * k["wm"] / k["Ts"] * 2 * R * Jv / D) / 2

    # -- polynomials ------------------------------------------------------------------
    def _physical(self, Kv: FPoly, Kw: FPoly):
        k = self.constants()
        X = FPoly.variables(VARS)
        z = dict(zip(VARS, X))
        Kv, Kw = Kv.over(VARS), Kw.over(VARS)
        vs = Kv * k["vm"]
        w0, wp = z["w"] * k["wm"], Kw * k["wm"]
        delta = (w0 + wp) * (k["Ts"] / 2)
        vals = {"a": z["a"], "b": z["b"], "d2": delta * delta, "dv": z["v"] * k["vm"] - vs,
                "O2": w0 * w0 + wp * wp}
        vals["dv2"] = vals["dv"] * vals["dv"]
        return k, z, Kv, Kw, vs, w0, wp, delta, vals

    def closed_loop_map(self, Kv: FPoly, Kw: FPoly) -> tuple[FPoly, ...]:
        """``(a⁺, b⁺, ṽ⁺, ω̃⁺)`` over :data:`VARS` (nominal map plus scaled remainders)."""
        k, z, Kv, Kw, vs, w0, wp, delta, vals = self._physical(Kv, Kw)
        Ts, L = k["Ts"], k["L"]
        a, b = z["a"], z["b"]
        ap = a + delta * b + vals["d2"] * (k["dt"] / 2) \
            + (vs * Ts + vals["dv"] * (1 / k["b"])) * (1 / L)
        bp = b - delta * (a - k["dt"]) - vs * (w0 + wp * 2) * (Ts * Ts / (6 * L))
        vp = Kv
        out = {"a": ap, "b": bp, "v": vp}
        for nm, (_, coord) in _term_bounds(k, None).items():
            out[coord] = out[coord] + z[nm] * k[f"s.{nm}"]
        return out["a"], out["b"], out["v"], Kw

    def bounds(self, Kv: FPoly, Kw: FPoly) -> dict[str, FPoly]:
        """``g >= 0`` for each remainder (module docstring), over :data:`VARS`."""
        k, z, Kv, Kw, vs, w0, wp, delta, vals = self._physical(Kv, Kw)
        out = {}
        for nm, (beta2, _) in _term_bounds(k, vals).items():
            out[nm] = beta2 * (1 / (k[f"s.{nm}"] ** 2)) - z[nm] * z[nm]
        return out

    # -- numerics: the true plant ---------------------------------------------------------
    def torques(self, x, vss, wplus) -> np.ndarray:
        """Wheel torques ``(T_L, T_R)`` that realise the targets from states ``x`` (5-state)."""
        R, D, Mv, Jv = self.wheel_radius, self.wheel_distance, self.effective_mass, \
            self.effective_inertia
        tsum = self.friction * np.asarray(vss) * R * Mv
        tdiff = (np.asarray(wplus) - np.asarray(x)[..., 4]) / self.Ts * 2 * R * Jv / D
        return np.stack([(tsum - tdiff) / 2, (tsum + tdiff) / 2], axis=-1)

    def step(self, x, T, substeps: int = 400) -> np.ndarray:
        return torque_plant_step(x, T, self, substeps)

    def body_state(self, x, centre=(0.0, 0.0)) -> np.ndarray:
        """Scaled ``(a, b, v/v_max, ω/ω_max)`` of world states ``x = (px, py, v, θ, ω)``."""
        x = np.asarray(x, dtype=float)
        th = x[..., 3]
        c, s = np.cos(th), np.sin(th)
        ex = x[..., 0] + self.d * c - centre[0]
        ey = x[..., 1] + self.d * s - centre[1]
        L = self.length_unit
        return np.stack([(c * ex + s * ey) / L, (-s * ex + c * ey) / L, x[..., 2] / self.v_max,
                         x[..., 4] / self.omega_max], axis=-1)

    def world_state(self, z, theta, centre=(0.0, 0.0)) -> np.ndarray:
        z = np.asarray(z, dtype=float)
        c, s = np.cos(theta), np.sin(theta)
        L = self.length_unit
        qa, qb = L * z[..., 0], L * z[..., 1]
        hx = centre[0] + c * qa - s * qb
        hy = centre[1] + s * qa + c * qb
        return np.stack([hx - self.d * c, hy - self.d * s, self.v_max * z[..., 2], theta,
                         self.omega_max * z[..., 3]], axis=-1)


def torque_plant_step(x, T, model: TorqueModel, substeps: int = 400) -> np.ndarray:
    """The TRUE plant: RK4 of the flat-arena torque ODE over ``Ts`` with torques held."""
    x = np.array(x, dtype=float)
    T = np.asarray(T, dtype=float)
    R, D, Mv, Jv, b = model.wheel_radius, model.wheel_distance, model.effective_mass, \
        model.effective_inertia, model.friction
    uv = (T[..., 0] + T[..., 1]) / (R * Mv)
    uw = 0.5 * D * (T[..., 1] - T[..., 0]) / (R * Jv)

    def f(z):
        v, th, w = z[..., 2], z[..., 3], z[..., 4]
        return np.stack([v * np.cos(th), v * np.sin(th), uv - b * v, w, uw + 0 * w], axis=-1)

    h = model.Ts / substeps
    for _ in range(substeps):
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def quadratic_form(W: FPoly) -> list[list[Fraction]]:
    """The exact symmetric matrix ``P`` of a quadratic form ``W = z^T P z`` over :data:`STATE`;
    refuses anything that is not a form of degree exactly 2."""
    n = len(STATE)
    Wq = W.over(STATE)
    P = [[Fraction(0)] * n for _ in range(n)]
    for e, c in Wq.terms.items():
        if sum(e) != 2:
            raise CertificateError(f"W must be a quadratic form; it has a term of degree {sum(e)}")
        idx = [i for i in range(n) for _ in range(e[i])]
        i, j = idx
        if i == j:
            P[i][i] += c
        else:
            P[i][j] += c / 2
            P[j][i] += c / 2
    return P


def _disc_matrix(P, s, radius_scaled: Fraction, centre_a: Fraction) -> list[list[Fraction]]:
    """S-lemma: ``1 − q^T P_ab q − s (r² − |q − (c, 0)|²) >= 0`` for all ``q`` as a 3x3 matrix."""
    c = centre_a
    return [[s - P[0][0], -P[0][1], -s * c],
            [-P[1][0], s - P[1][1], Fraction(0)],
            [-s * c, Fraction(0), 1 - s * radius_scaled * radius_scaled + s * c * c]]


def step_witness(model: TorqueModel, n: int = 200, seed: int = 0) -> dict:
    """Numerical check of the certified map against RK4 of the torque ODE.

    At ``n`` random states and targets within the limits, the unknowns are set to the
    *witness* ``r_i = d_c β_i / (s_i Σ_{j in c} β_j)`` (``d_c`` the difference between the
    RK4 step and the nominal map in coordinate ``c``): the map then reproduces the step,
    and every bound ``g_i >= 0`` holds iff ``|d_c| <= Σ β_j`` (the triangle inequality of
    the module docstring).  Returns the worst map error and the smallest bound value.
    """
    rng = np.random.default_rng(seed)
    z = np.column_stack([rng.uniform(-2, 2, (n, 2)), rng.uniform(-1, 1, (n, 2))])
    kv, kw = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    z[:3, 3] = [0.0, 1.0, -1.0]
    kw[:3] = [0.0, 1.0, -1.0]
    th = rng.uniform(-np.pi, np.pi, n)
    x = model.world_state(z, th)
    T = model.torques(x, model.v_max * kv, model.omega_max * kw)
    xp = model.step(x, T, substeps=400)
    zp = model.body_state(xp)
    eps = math.exp(-model.friction * model.Ts)
    zp[:, 2] = kv + eps * (z[:, 2] - kv)  # exact speed (RK4 of the stiff lag errs by ~1e-9)
    k = model.constants()
    kf = {key: float(v) for key, v in k.items()}
    names = list(REMAINDERS)
    coords = {nm: c for nm, (_, c) in _term_bounds(k, None).items()}
    out = {"samples": n, "max_map_error": 0.0, "min_bound": math.inf, "max_identity": 0.0}
    for i in range(n):
        Kv = FPoly.const(float(kv[i]), STATE)
        Kw = FPoly.const(float(kw[i]), STATE)
        m = model.closed_loop_map(Kv, Kw)
        X0 = np.concatenate([z[i], np.zeros(len(names))])
        nom = [float(p(X0)) for p in m]
        w0, wp = model.omega_max * z[i, 3], model.omega_max * kw[i]
        dl = model.Ts * (w0 + wp) / 2
        vals = {"a": z[i, 0], "b": z[i, 1], "d2": dl * dl,
                "dv2": (model.v_max * (z[i, 2] - kv[i])) ** 2, "O2": w0 * w0 + wp * wp}
        beta = {nm: math.sqrt(b2) for nm, (b2, _) in _term_bounds(kf, vals).items()}
        r = np.zeros(len(names))
        for j, c in enumerate("abv"):
            group = [nm for nm in names if coords[nm] == c]
            tot = sum(beta[nm] for nm in group)
            diff = zp[i, j] - nom[j]
            for nm in group:
                share = diff * beta[nm] / tot if tot > 0 else (diff if nm == group[0] else 0.0)
                r[names.index(nm)] = share / kf[f"s.{nm}"]
        X = np.concatenate([z[i], r])
        err = max(abs(float(p(X)) - zp[i, j]) for j, p in enumerate(m))
        out["max_map_error"] = max(out["max_map_error"], err)
        for nm, g in model.bounds(Kv, Kw).items():
            val = float(g(X))
            if val < out["min_bound"]:
                out["min_bound"], out["worst_bound"] = val, nm
    return out


def model_check(model: TorqueModel, n: int = 200, seed: int = 0) -> tuple[bool, str]:
    """:func:`step_witness` with tolerances (a sanity check of the derivation)."""
    w = step_witness(model, n, seed)
    ok = w["max_map_error"] <= 1e-10 and w["min_bound"] >= -1e-10
    return ok, (f"{n} random states/targets vs RK4 of the torque ODE: |map(witness) - step| <= "
                f"{w['max_map_error']:.1e}, every remainder bound holds at the witness "
                f"(min {w['min_bound']:.2e})")


# ==================================================================================
# the certificate kind
# ==================================================================================


class TorqueParts:
    """The validated pieces of a ``torque_region`` certificate (exact)."""

    def __init__(self, cert):
        m, c = cert.model, cert.claim
        self.model = TorqueModel.from_dict(m["torque_model"])
        if tuple(m.get("variables", ())) != VARS:
            raise CertificateError(f"model.variables must be {VARS}")
        self.lam = c["contraction"]
        if not (isinstance(self.lam, float) and 0.0 < self.lam < 1.0):
            raise CertificateError("claim.contraction must be a float in (0, 1)")
        self.W = _poly_arrays(cert, "W", STATE)
        self.Kv = _poly_arrays(cert, "Kv", STATE)
        self.Kw = _poly_arrays(cert, "Kw", STATE)
        self.P = quadratic_form(self.W)
        ins = c["inscribed"]
        self.rho_h, self.s_h = ins["lookahead_radius"], ins["lookahead_multiplier"]
        self.rho_c, self.s_c = ins["centre_radius"], ins["centre_multiplier"]
        for k, v in (("lookahead_radius", self.rho_h), ("centre_radius", self.rho_c),
                     ("lookahead_multiplier", self.s_h), ("centre_multiplier", self.s_c)):
            if not (isinstance(v, float) and math.isfinite(v) and v >= 0):
                raise CertificateError(f"claim.inscribed.{k} must be a non-negative float")


def _contraction_poly(parts: TorqueParts, cert, con, worst) -> FPoly:
    mdl = parts.model
    W = parts.W.over(VARS)
    ap, bp, vp, wp = mdl.closed_loop_map(parts.Kv, parts.Kw)
    Wp = parts.W.compose({"a": ap, "b": bp, "v": vp, "w": wp}, VARS)
    s0 = _multiplier(cert, con, "sigma0", VARS, worst)
    E = W * exact(parts.lam) - Wp - s0 * (1 - W)
    for nm, g in mdl.bounds(parts.Kv, parts.Kw).items():
        E = E - _multiplier(cert, con, f"tau.{nm}", VARS, worst) * g
    return E


def _limit_poly(parts: TorqueParts, cert, con, worst) -> FPoly:
    which, sign = con["params"].get("which"), con["params"].get("sign")
    if limit_name(str(which), sign if sign in (1, -1) else 0) != con["name"]:
        raise CertificateError(f"{con['name']}: params must name the same limit and sign")
    a, b, v, w = FPoly.variables(STATE)
    f = {"v": v, "w": w, "Kv": parts.Kv, "Kw": parts.Kw}[which]
    s = _multiplier(cert, con, "s", STATE, worst)
    return 1 - f * sign - s * (1 - parts.W)


_RECIPES = {"torque.contraction": (_contraction_poly, VARS),
            "torque.limit": (_limit_poly, STATE)}


class TorqueRegionKind(KindBase):
    """Verifier and falsifier of ``torque_region`` certificates (see the module docstring)."""

    kind = "torque_region"
    schema_versions = (1,)

    @staticmethod
    def required_constraints(cert=None):
        return list(REQUIRED_CONSTRAINTS)

    def verify(self, cert) -> list[CheckRow]:
        from sosdesign.certificates.rigorous import constraint_set_row, exact_psd

        try:
            parts = TorqueParts(cert)
        except (CertificateError, KeyError, TypeError, ValueError) as exc:
            return [CheckRow("claim structure", False, None, str(exc), "integrity")]
        rows = [CheckRow("claim structure", True, None,
                         "torque model, quadratic W, Kv, Kw, inscribed discs present",
                         "integrity")]
        rows.append(constraint_set_row(cert, REQUIRED_CONSTRAINTS))
        rows.append(self._consistency_row(cert, parts))
        ok, why = model_check(parts.model)
        rows.append(CheckRow("model: exact step vs RK4", ok, None, why, "integrity"))
        P = parts.P
        ok, margin, why = exact_psd([[P[i][j] - (Fraction(1, 10**9) if i == j else 0)
                                      for j in range(4)] for i in range(4)])
        rows.append(CheckRow("W positive definite", ok, margin if ok else None,
                             f"W - 1e-9 |z|^2 >= 0 (so Xi is a bounded ellipsoid and its core "
                             f"the equilibrium); {why}"))
        mdl = parts.model
        tb = mdl.torque_bound()
        tmax = exact(mdl.torque_max)
        rows.append(CheckRow("torque limits", tb <= tmax, float(1 - tb / tmax),
                             f"|T_L|, |T_R| <= {float(tb):.3g} N m <= T_max = {mdl.torque_max:g} "
                             "whenever the certified speed / turn-rate limits hold (exact)"))
        rows.extend(sos_constraint_rows(cert, parts, _RECIPES))
        k = mdl.constants()
        for label, rho, s, c in (("lookahead", parts.rho_h, parts.s_h, Fraction(0)),
                                 ("centre", parts.rho_c, parts.s_c, k["dt"])):
            if rho == 0.0:
                rows.append(CheckRow(f"inscribed {label}", None, None, "no disc claimed"))
                continue
            M = _disc_matrix(parts.P, exact(s), exact(rho) / k["L"], c)
            ok, margin, why = exact_psd(M)
            rows.append(CheckRow(f"inscribed {label}", ok, margin if ok else None,
                                 f"at rest, |{'p_h' if label == 'lookahead' else 'p'} - xi| <= "
                                 f"{rho:.5f} m, any heading => in Xi (S-lemma); {why}"))
        return rows

    @staticmethod
    def _consistency_row(cert, parts: TorqueParts) -> CheckRow:
        m, c, mdl = cert.model, cert.claim, parts.model
        try:
            tests = [
                (m["Ts"] == mdl.Ts, "model.Ts differs from the torque model's Ts"),
                (c["lookahead"] == mdl.d, "claim.lookahead differs from the model's d"),
                (c["scale"] == mdl.length_unit, "claim.scale differs from the model's unit"),
                (c["level"] == 1.0, "claim.level must be 1.0 (Xi = {W <= 1})"),
                (c["limits"]["v_max"] == mdl.v_max and c["limits"]["omega_max"] == mdl.omega_max
                 and c["limits"]["torque_max"] == mdl.torque_max,
                 "claim.limits differ from the limits the remainder bounds assume"),
                (c["core_level"] == 0.0, "claim.core_level must be 0 (contraction on all of Xi)"),
                (parts.Kv.degree <= 1 and parts.Kw.degree <= 1
                 and not parts.Kv.coefficient((0, 0, 0, 0))
                 and not parts.Kw.coefficient((0, 0, 0, 0)),
                 "the feedback must be linear (no constant term)"),
            ]
        except (KeyError, TypeError) as exc:
            return CheckRow("claim consistency", False, None, f"malformed claim: {exc}",
                            "integrity")
        for ok, why in tests:
            if not ok:
                return CheckRow("claim consistency", False, None, why, "integrity")
        return CheckRow("claim consistency", True, None,
                        "Ts, d, scale, limits, level agree; linear feedback", "integrity")

    # ---------------------------------------------------------------- falsification
    def falsify(self, cert, n_samples: int, rng: np.random.Generator) -> list[CheckRow]:
        stage = "falsification"
        try:
            parts = TorqueParts(cert)
        except (CertificateError, KeyError, TypeError, ValueError) as exc:
            return [CheckRow("falsify", False, None, str(exc), stage)]
        mdl = parts.model
        W = parts.W.to_polynomial().with_vars(STATE)
        Kv = parts.Kv.to_polynomial().with_vars(STATE)
        Kw = parts.Kw.to_polynomial().with_vars(STATE)
        P = np.array([[float(x) for x in r] for r in parts.P])
        n = max(int(n_samples), 16)
        z = sample_ellipsoid(P, n, rng)
        th = rng.uniform(-np.pi, np.pi, n)
        th[:4] = [np.pi, -np.pi, 0.0, np.pi / 2]
        xi = rng.uniform(-1.0, 1.0, (n, 2))
        x = mdl.world_state(z, th) + np.column_stack([xi, np.zeros((n, 3))])
        zb = mdl.body_state(x, (xi[:, 0], xi[:, 1]))
        V0 = W(zb)
        rows = []
        inside = float(V0.max())
        rows.append(CheckRow("falsify sampling", inside <= 1.0 + 1e-9, 1.0 - inside,
                             f"{n} states in Xi ({int(np.sum(np.abs(V0 - 1) < 1e-9))} on the "
                             f"boundary), all headings, random centres; max W = {inside:.9f}",
                             stage))
        vss, wpl = mdl.v_max * Kv(zb), mdl.omega_max * Kw(zb)
        T = mdl.torques(x, vss, wpl)
        mu = min(1 - float(np.abs(vss).max()) / mdl.v_max,
                 1 - float(np.abs(wpl).max()) / mdl.omega_max,
                 1 - float(np.abs(x[:, 2]).max()) / mdl.v_max,
                 1 - float(np.abs(x[:, 4]).max()) / mdl.omega_max)
        rows.append(CheckRow("falsify limits", mu >= -REL_TOL, mu,
                             f"|v|, |v_ss| <= {mdl.v_max:g}, |omega|, |omega+| <= "
                             f"{mdl.omega_max:g}; worst relative margin {mu:.3g}", stage))
        mt = 1 - float(np.abs(T).max()) / mdl.torque_max
        rows.append(CheckRow("falsify torques", mt >= -REL_TOL, mt,
                             f"max |T| = {np.abs(T).max():.3g} N m <= {mdl.torque_max:g}", stage))
        xp = mdl.step(x, T, substeps=200)
        zp = mdl.body_state(xp, (xi[:, 0], xi[:, 1]))
        V1 = W(zp)
        worst = float(V1.max())
        rows.append(CheckRow("falsify invariance (torque ODE)", worst <= 1.0 + REL_TOL,
                             1.0 - worst, f"true plant (RK4, torques held), one step: max "
                             f"W(x+) = {worst:.6f} (<= 1)", stage))
        big = V0 > 1e-6
        ratio = V1[big] / (parts.lam * V0[big])
        wr = float(ratio.max()) if big.any() else 0.0
        rows.append(CheckRow("falsify contraction (torque ODE)", wr <= 1.0 + 1e-6, 1.0 - wr,
                             f"max W(x+)/(lambda W(x)) = {wr:.6f} over states with W > 1e-6 "
                             f"(lambda = {parts.lam:g})", stage))
        return rows


def sample_ellipsoid(P: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points of ``{z^T P z <= 1}``: even indices on the boundary, odd ones inside."""
    Lc = np.linalg.cholesky(np.linalg.inv(P))
    u = rng.standard_normal((n, P.shape[0]))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    r = np.where(np.arange(n) % 2 == 0, 1.0, rng.random(n) ** (1 / P.shape[0]))
    z = (u * r[:, None]) @ Lc.T
    # land the boundary points on W = 1 to rounding
    q = np.einsum("ij,jk,ik->i", z, P, z)
    on = np.arange(n) % 2 == 0
    z[on] /= (np.sqrt(q[on]) * (1 + 1e-12))[:, None]
    return z


KIND = TorqueRegionKind()
