r"""A proved leader region for the 5-state torque model (SPEC §3.2, §6; issue 4, part 2).

Status: **proved** (every SOS identity passes the exact-rational verifier of the
``torque_region`` kind; the falsifier steps the true torque ODE).  Measured
numbers: end of this docstring.

Model and certified map
-----------------------
State ``(px, py, v, θ, ω)``, wheel torques held over ``Ts``; inputs
parametrised by the targets ``v_ss = u_v/b`` and ``ω⁺ = ω + Ts u_ω`` (a
bijection with the torques).  In the look-ahead body frame the scaled state is
``z = (a, b, ṽ, ω̃)`` (errors in units of ``L``, speed and turn rate as
fractions of their limits; ``ṽ, ω̃`` are the memory of the previous step).
The certified map is the TRUE zero-order-hold step, written as a *polynomial
nominal map* (linear, plus the first-order rotation ``δ b``, ``−δ a``
(``δ = Ts(ω + ω⁺)/2``), ``d̃ δ²/2`` and the bilinear ``v_ss (ω + 2ω⁺)`` of the
lateral displacement) *plus eleven bounded unknowns*, one per remainder term,
each with a square bound of degree 4 that vanishes at the centre.  Derivation,
the table of terms and bounds, and why the true step is the map at admissible
unknowns: :mod:`sosdesign.certificates.kinds.torque_region`.  The verifier
rebuilds everything from those formulas in exact rationals.

Why this is tractable (the earlier attempt was not)
---------------------------------------------------
The attempt kept ``cos δ``, ``sin δ``, ``sin δ/δ`` and three remainders as
unknowns with identities between them: 10 indeterminates, a 63x63 Gram block,
~37 s per Clarabel solve, many ``AlmostSolved``, level 0.003, not proved.
Here ``cos δ − 1`` and ``sin δ − δ`` are remainder terms (second order once the
first-order rotation stays in the nominal map), so there are no equality
identities and the contraction polynomial is *quadratic in the unknowns*: its
Gram basis is ``{z_i} ∪ {z_i z_j} ∪ {r_k}`` (4 + 10 + 11 = **25** monomials,
no constant one: the polynomial vanishes at the centre), in 15 indeterminates.
Multipliers: ``σ0`` SOS over the linear state monomials (4x4), constants
``τ_k >= 0`` on the eleven remainder bounds, constants ``s >= 0`` for the eight
limits (``|ṽ|, |ω̃|, |Kv|, |Kw| <= 1`` on ``Ξ``, 5x5 Grams).  One Clarabel solve
takes ~0.05-0.1 s.  One unknown per term instead of one per coordinate (with
a Cauchy-Schwarz bound ``(Σ t_i)² <= 5 Σ t_i²``), and ``d̃ δ²/2`` moved into
the nominal map, raised the certified level of the same ``(W, K)`` (the
``λ_lin = 0.93`` candidate) from 0.079 to 0.21 (measured).

Algorithm
---------
1. **Linear design** on the nominal map's linear part (4-state error system
   ``a, b, ṽ, ω̃``, inputs ``Kv, Kw``), an LMI (cvxpy + Clarabel) in
   ``Y = W^{-1}``, ``Z = K Y``: contraction ``λ_lin < λ``, the four limits on
   ``{W <= 1}``, maximise the disc at rest.  (An LQR / ``dlyap`` start was tried
   first: its regions were 2-3x smaller, the ellipsoid too long in ``ṽ, ω̃``.)
   The reflection ``b -> −b`` is imposed exactly (``Kv(a, ṽ)``, ``Kw(b, ω̃)``,
   ``W`` block diagonal).  One candidate per rate in ``rates``.
2. **Analysis**: bisection on the level of ``{W <= γ}`` (solver failures and
   crashes count as *not certified*); the candidate with the largest
   look-ahead disc at rest wins.
3. **Alternation**: V-steps (``K``, ``σ0``, ``s`` fixed; ``W`` and ``τ`` free;
   maximise the disc at rest) each followed by an analysis, then a K-step
   (pattern search on the four gains, each trial re-shaped by one V-step and
   scored by its certified disc), until neither helps or the time budget.
4. **Certify**: ``W ← W/(1 − backoff)`` (2 %), re-solve with every Gram block
   ``⪰ t I`` (``t`` maximised), assemble the ``torque_region`` certificate, run
   its rigorous verifier and the falsifier (10,000 states, RK4 of the torque
   ODE) -- proved only if every row passes; on failure back off again.

Measured (committed ``certificates/elisa3/torque_d040_l095``; d = 0.04 m, λ = 0.95)
--------------------------------------------------------------------------------------
Built by ``sosdesign offline run offline/elisa3.toml`` (task ``torque_d040_l095``) and
checked by ``sosdesign verify certificates/elisa3/torque_d040_l095.json``:

* **Proved**: ``W(x⁺) <= 0.95 W(x)`` on ``Ξ`` for the true step of the torque
  ODE (the core is the equilibrium: look-ahead point on ``ξ``, at rest);
  ``|v|, |v_ss| <= 0.02 m/s``, ``|ω|, |ω⁺| <= 0.5 rad/s`` on ``Ξ``, hence
  ``|T_L|, |T_R| <= 7.6e-5 N m`` (limit 2e-3: the torque limit is far from
  active at these speeds; the state limits ``|ṽ|, |ω̃| <= 1`` are the active
  ones, Gram margins 0.0045 against 0.2 for the targets).  Contraction Gram
  margin 1.6e-4 (rounding bound 3e-16).
* **Size** (at rest, every heading, exact S-lemma): look-ahead disc
  ``|p_h − ξ| <= 0.0807 m``, robot-centre disc ``|p − ξ| <= 0.0416 m``.  The
  kinematic member with the same ``d``, ``λ`` (``leader_d040_l095``) holds
  0.31 m / 0.27 m: the torque region is ~4x (look-ahead) / ~6x (centre)
  smaller.  The speed memory makes ``Ξ`` thick in ``ṽ, ω̃`` (every state of
  ``Ξ`` may carry any speed / turn rate up to the limits), and the first
  step only controls half of the heading change.
* **Feedback** (scaled): ``Kv = −0.592 a − 0.082 ṽ``, ``Kw = −0.584 b − 0.111 ω̃``.
* **SDP**: 15 indeterminates; PSD blocks 25 (contraction), 5x5 (eight limits),
  4x4 (``σ0``), 1x1 (``τ``, ``s``); 29 blocks, 474 variables, 879 rows;
  ~0.05 s per Clarabel solve (single thread).
* **Seconds**: 32-39 s (two builds) for the whole certificate (linear designs, bisections,
  V-steps, the K-step pattern search -- which finds no improving move and
  takes ~28 s of it -- certification and the 10,000-sample falsification);
  ``verify`` of the certificate: ~1.2 s.
* **Falsification** (10,000 states of ``Ξ``, half on the boundary, all
  headings, RK4 of the torque ODE): max ``W(x⁺)`` = 0.923, max
  ``W(x⁺)/(λW(x))`` = 0.972, max torque 3.4e-5 N m.
* With ``λ = 0.97`` (same pipeline, not committed) the discs at rest are 0.108 m
  (look-ahead) and 0.069 m (centre), in 48 s.
* Not done: a non-quadratic ``W`` or a nonlinear ``K`` (the quadratic / linear
  pair is at a local optimum of the alternation); the runtime does not use
  this kind (it commands velocities).

Entry points: :func:`synthesize_torque_region`, :func:`remainder_check`, offline
task kind ``torque_region`` (:data:`TASK`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from sosdesign.certificates.kinds.torque_region import (
    LIMITS,
    REQUIRED_CONSTRAINTS,
    STATE,
    VARS,
    TorqueModel,
    limit_name,
    quadratic_form,
)
from sosdesign.certificates.kinds.torque_region import torque_plant_step as _plant_step
from sosdesign.errors import CheckFailedError, InfeasibleError, InputError
from sosdesign.hashing import log_json
from sosdesign.models.parameters import ELISA3, Elisa3Params
from sosdesign.poly.basis import monomials_up_to
from sosdesign.poly.polynomial import Polynomial

__all__ = ["TorqueRegionSpec", "TorqueRegionResult", "synthesize_torque_region",
           "torque_model", "torque_plant_step", "remainder_check", "TASK"]


@dataclass(frozen=True)
class TorqueRegionSpec:
    """What to synthesise (lengths in metres).

    ``rates``: contraction rates ``λ_lin < λ`` of the linear design tried (each gives one
    candidate ``(K, W)``; the gap is left for the nonlinear terms); ``vw_weight``: the
    weight ``c`` of the linear design's objective (:func:`_candidate`).
    """

    d: float = 0.04
    contraction: float = 0.95
    Ts: float = 0.4
    v_max: float = 0.02
    omega_max: float = 0.5
    length_unit: float = 0.1
    rates: tuple = (0.90, 0.91, 0.92)
    vw_weight: float = 1.0
    vsteps: int = 12
    kstep: bool = True
    max_rounds: int = 30
    rel_tol: float = 0.005
    time_budget: float = 90.0
    backoff: float = 0.02
    max_backoffs: int = 3
    bisect_iterations: int = 12
    falsify_samples: int = 10_000
    seed: int = 0
    params: Elisa3Params = field(default=ELISA3, repr=False)
    solver: str = "clarabel"
    name: str = "torque_region"

    def __post_init__(self):
        for k in ("d", "Ts", "v_max", "omega_max", "length_unit"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v <= 0:
                raise InputError(f"TorqueRegionSpec.{k}: must be a positive number, got {v!r}")
        if not 0.0 < self.contraction < 1.0:
            raise InputError(f"TorqueRegionSpec.contraction: must be in (0, 1), got "
                             f"{self.contraction!r}")
        if not 0.0 < self.backoff < 0.2:
            raise InputError("TorqueRegionSpec.backoff: must be in (0, 0.2)")
        if not self.Ts * self.omega_max < 1.0:
            raise InputError("TorqueRegionSpec.omega_max: Ts*omega_max must be < 1 rad")
        if not self.rates or not all(isinstance(r, (int, float)) and 0.0 < r < self.contraction
                                     for r in self.rates):
            raise InputError("TorqueRegionSpec.rates: each entry must be in (0, contraction)")
        if not self.vw_weight > 0:
            raise InputError("TorqueRegionSpec.vw_weight: must be > 0")


def torque_model(spec: TorqueRegionSpec) -> TorqueModel:
    p = spec.params
    return TorqueModel(Ts=spec.Ts, d=spec.d, v_max=spec.v_max, omega_max=spec.omega_max,
                       length_unit=spec.length_unit, friction=float(p.friction),
                       wheel_radius=p.wheel_radius, wheel_distance=p.wheel_distance,
                       effective_mass=p.effective_mass, effective_inertia=p.effective_inertia,
                       torque_max=p.torque_max)


def torque_plant_step(x, T, Ts: float = 0.4, p: Elisa3Params = ELISA3, substeps: int = 400):
    """True plant: RK4 of the flat-arena torque model over ``Ts`` with torques held."""
    m = torque_model(TorqueRegionSpec(Ts=Ts, params=p))
    return _plant_step(x, T, m, substeps)


def remainder_check(n: int = 500, d: float = 0.04, Ts: float = 0.4, v_max: float = 0.02,
                    omega_max: float = 0.5, L: float = 0.1, p: Elisa3Params = ELISA3,
                    seed: int = 0) -> dict:
    """The certified map against RK4 of the torque ODE (admissible unknowns reproduce the
    step; every bound holds): :func:`sosdesign.certificates.kinds.torque_region.step_witness`.
    ``max_identity`` is 0: the model has no equality identities."""
    from sosdesign.certificates.kinds.torque_region import step_witness

    spec = TorqueRegionSpec(d=d, Ts=Ts, v_max=v_max, omega_max=omega_max, length_unit=L,
                            params=p)
    return step_witness(torque_model(spec), n, seed)


@dataclass(frozen=True)
class TorqueRegionResult:
    spec: TorqueRegionSpec
    W: Polynomial  # over STATE, Xi = {W <= 1}
    Kv: Polynomial  # v_ss / v_max
    Kw: Polynomial  # omega+ / omega_max
    lookahead_radius: float  # at rest, any heading
    centre_radius: float
    proved: bool
    status: str
    rows: tuple
    sdp: Mapping
    log: tuple
    solve_seconds: float
    certify_seconds: float
    certificate: object = field(default=None, repr=False)

    def summary(self) -> dict:
        return {"name": self.spec.name, "d": self.spec.d, "contraction": self.spec.contraction,
                "lookahead_radius_at_rest_m": self.lookahead_radius,
                "centre_radius_at_rest_m": self.centre_radius, "proved": self.proved,
                "status": self.status, "sdp": dict(self.sdp),
                "solve_seconds": round(self.solve_seconds, 2),
                "certify_seconds": round(self.certify_seconds, 2)}


# ----------------------------------------------------------------------------------
# linear design
# ----------------------------------------------------------------------------------


def _linear(model: TorqueModel):
    """``z⁺ = A z + B u`` of the nominal map's linear part (scaled units)."""
    vm, L, b, Ts, wm = model.v_max, model.length_unit, model.friction, model.Ts, model.omega_max
    dt = model.d / L
    kap = Ts * wm / 2
    A = np.array([[1, 0, vm / (b * L), 0],
                  [0, 1, 0, dt * kap],
                  [0, 0, 0, 0],
                  [0, 0, 0, 0]], float)
    B = np.array([[vm * (Ts - 1 / b) / L, 0],
                  [0, dt * kap],
                  [1, 0],
                  [0, 1]], float)
    return A, B


def _candidate(model: TorqueModel, lam_lin: float, vw_weight: float):
    """Linear design (LMI, cvxpy + Clarabel) on the nominal map's linear part: ``Y = P^{-1}``,
    ``Z = K Y`` with ``A_cl^T P A_cl ⪯ λ_lin P`` (Schur), ``|Kv|, |Kw|, |ṽ|, |ω̃| <= 1`` on
    ``{z^T P z <= 1}``, maximise ``t`` with ``Y ⪰ t diag(1, 1, c, c)`` (the slice at rest
    then contains the disc of radius ``√t``).  Returns ``(K, P)`` with the reflection
    ``b -> −b`` imposed exactly (block structure), or ``None``."""
    import cvxpy as cp

    A, B = _linear(model)
    Y = cp.Variable((4, 4), symmetric=True)
    Z = cp.Variable((2, 4))
    t = cp.Variable()
    M = A @ Y + B @ Z
    cons = [cp.bmat([[lam_lin * Y, M], [M.T, Y]]) >> 0, t >= 0, Y[2, 2] <= 1, Y[3, 3] <= 1,
            Y - t * np.diag([1.0, 1.0, vw_weight, vw_weight]) >> 0]
    for i in range(2):
        cons.append(cp.bmat([[np.ones((1, 1)), Z[i:i + 1, :]], [Z[i:i + 1, :].T, Y]]) >> 0)
    prob = cp.Problem(cp.Maximize(t), cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        return None
    if prob.status != "optimal":
        return None
    Yv = 0.5 * (Y.value + Y.value.T)
    K = Z.value @ np.linalg.inv(Yv)
    P = np.linalg.inv(Yv)
    P = 0.5 * (P + P.T)
    K[0, [1, 3]] = 0.0
    K[1, [0, 2]] = 0.0
    for i, j in ((0, 1), (0, 3), (2, 1), (2, 3)):
        P[i, j] = P[j, i] = 0.0
    K = np.array([[float(f"{x:.6g}") for x in row] for row in K])
    P = np.array([[float(f"{x:.8g}") for x in row] for row in P])
    return K, P


def _poly_of_P(P: np.ndarray, scale: float = 1.0) -> Polynomial:
    zs = Polynomial.variables(*STATE)
    W = Polynomial.zero(STATE)
    for i in range(4):
        for j in range(i, 4):
            c = P[i, j] * (1 if i == j else 2) * scale
            if c != 0.0:
                W = W + float(c) * zs[i] * zs[j]
    return W


def _poly_of_K(row) -> Polynomial:
    zs = Polynomial.variables(*STATE)
    out = Polynomial.zero(STATE)
    for i in range(4):
        if row[i] != 0.0:
            out = out + float(row[i]) * zs[i]
    return out


# ----------------------------------------------------------------------------------
# the SOS program
# ----------------------------------------------------------------------------------


@dataclass
class _Handles:
    gamma: object = None
    margin: object = None
    mults: dict = field(default_factory=dict)  # (constraint, role) -> (gram name, basis)
    mains: dict = field(default_factory=dict)  # constraint -> SOSConstraint


def contraction_basis() -> np.ndarray:
    """``{z_i} ∪ {z_i z_j} ∪ {r_k}`` over :data:`VARS` (4 + 10 + 11 = 25 monomials)."""
    n = len(VARS)
    lin = monomials_up_to(4, 1, 1)
    quad = monomials_up_to(4, 2, 2)
    st = np.vstack([lin, quad])
    nr = len(VARS) - 4
    rows = np.zeros((st.shape[0] + nr, n), np.int64)
    rows[:st.shape[0], :4] = st
    for k in range(nr):
        rows[st.shape[0] + k, 4 + k] = 1
    return rows


def _program(model: TorqueModel, W: Polynomial, Kv: Polynomial, Kw: Polynomial, lam: float,
             with_margin: bool):
    from sosdesign.certificates.kinds.leader_region import FPoly
    from sosdesign.sos.program import SOSProgram

    Kvf = FPoly.from_polynomial(Kv, STATE)
    Kwf = FPoly.from_polynomial(Kw, STATE)
    ap, bp, vp, wp = (p.to_polynomial() for p in model.closed_loop_map(Kvf, Kwf))
    bounds = {k: g.to_polynomial() for k, g in model.bounds(Kvf, Kwf).items()}
    prog = SOSProgram(VARS, name="torque.analysis", eliminate=False)
    h = _Handles()
    h.gamma = prog.parameter("gamma", 1.0)
    if with_margin:
        h.margin = prog.new_variable("margin")
        prog.add_inequality(h.margin, 0.0, ">=")
        prog.add_inequality(h.margin, 1e-2, "<=")
        prog.maximize(h.margin)

    def mult(owner, role, basis, vars):
        gname = f"{owner}.{role}.S"
        s = prog.new_gram(basis, vars, name=gname).poly()
        if h.margin is not None:
            s = s + h.margin * Polynomial(vars, 2 * basis, np.ones(basis.shape[0]))
        h.mults[(owner, role)] = (gname, np.array(basis, np.int64))
        return s

    def main(name, expr, vars, basis):
        if h.margin is not None:
            expr = expr - h.margin * Polynomial(vars, 2 * basis, np.ones(basis.shape[0]))
        h.mains[name] = prog.add_sos(expr, name=name, basis=basis)

    Wv = W.with_vars(VARS)
    Wp = Wv.compose({"a": ap, "b": bp, "v": vp, "w": wp})
    lin = np.zeros((4, len(VARS)), np.int64)
    lin[:, :4] = np.eye(4, dtype=np.int64)
    s0 = mult("contraction", "sigma0", lin, VARS)
    E = lam * Wv - Wp - h.gamma * s0 + s0 * Wv
    for nm, g in bounds.items():
        t = mult("contraction", f"tau.{nm}", np.zeros((1, len(VARS)), np.int64), VARS)
        E = E - t * g
    main("contraction", E, VARS, contraction_basis())
    zs = dict(zip(STATE, Polynomial.variables(*STATE)))
    funcs = {"v": zs["v"], "w": zs["w"], "Kv": Kv.with_vars(STATE), "Kw": Kw.with_vars(STATE)}
    Ws = W.with_vars(STATE)
    for which in LIMITS:
        for sg in (1, -1):
            nm = limit_name(which, sg)
            s = mult(nm, "s", np.zeros((1, 4), np.int64), STATE)
            main(nm, 1.0 - sg * funcs[which] - h.gamma * s + s * Ws, STATE,
                 monomials_up_to(4, 1))
    return prog, h


def _sdp_size(prog) -> dict:
    st = prog.stats()
    return {"psd_blocks": len(st["psd_blocks"]), "largest_psd": st["largest_psd"],
            "psd_sizes": sorted(set(st["psd_blocks"]), reverse=True)[:4],
            "variables": st["variables"], "rows": st["rows"], "indeterminates": len(VARS)}


def _solve(prog, solver):
    """One solve; any failure (including a solver crash, which the engine reports as an
    ``error`` status) counts as *not certified*."""
    r = prog.solve(solver=solver, raise_on_failure=False)
    return (r if r.success else None), r.solver_status


def _level(model, W, Kv, Kw, lam, g_lo, g_hi, iterations, solver):
    """Bisection on the level ``γ`` (failures and crashes count as not certified)."""
    prog, h = _program(model, W, Kv, Kw, lam, with_margin=False)
    lo, hi = g_lo, g_hi
    statuses = []
    prog.set_parameter(h.gamma, lo)
    r, st = _solve(prog, solver)
    statuses.append(st)
    if r is None:
        return None, statuses, prog, None
    best = (lo, r)
    for _ in range(iterations - 1):
        mid = math.sqrt(lo * hi) if hi / lo > 4 else 0.5 * (lo + hi)
        prog.set_parameter(h.gamma, mid)
        r, st = _solve(prog, solver)
        statuses.append(st)
        if r is not None:
            lo = mid
            best = (mid, r)
        else:
            hi = mid
    level, r = best
    # the multipliers of the analysis, for the V-step (normalised to W/level, module doc)
    sigma0 = r.value(prog.grams[h.mults[("contraction", "sigma0")][0]].poly())
    s_lim = {nm: float(r.value(prog.grams[h.mults[(nm, "s")][0]].poly()).constant_term())
             * level for nm in (limit_name(w, sg) for w in LIMITS for sg in (1, -1))}
    return level, statuses, prog, (sigma0, s_lim)


def _vstep(model, Kv, Kw, lam, sigma0, s_lim, solver):
    """``K`` and the multipliers ``σ0``, ``s`` fixed, ``W`` (a PSD form) free, ``τ`` free:
    minimise ``μ`` with ``W(a, b, 0, 0) <= μ (a² + b²)`` (maximise the disc at rest)."""
    from sosdesign.certificates.kinds.leader_region import FPoly
    from sosdesign.sos.program import SOSProgram

    Kvf = FPoly.from_polynomial(Kv, STATE)
    Kwf = FPoly.from_polynomial(Kw, STATE)
    ap, bp, vp, wp = (p.to_polynomial() for p in model.closed_loop_map(Kvf, Kwf))
    bounds = {k: g.to_polynomial() for k, g in model.bounds(Kvf, Kwf).items()}
    prog = SOSProgram(VARS, name="torque.vstep", eliminate=False)
    G = prog.new_gram(np.eye(4, dtype=np.int64), STATE, name="W")
    Wd = G.poly()
    Wv = Wd.with_vars(VARS)
    Wp = Wv.compose({"a": ap, "b": bp, "v": vp, "w": wp})
    E = lam * Wv - Wp - (1.0 - Wv) * sigma0.with_vars(VARS)
    for nm, g in bounds.items():
        t = prog.new_gram(np.zeros((1, len(VARS)), np.int64), VARS, name=f"tau.{nm}").poly()
        E = E - t * g
    prog.add_sos(E, name="contraction", basis=contraction_basis())
    zs = dict(zip(STATE, Polynomial.variables(*STATE)))
    funcs = {"v": zs["v"], "w": zs["w"], "Kv": Kv.with_vars(STATE), "Kw": Kw.with_vars(STATE)}
    for which in LIMITS:
        for sg in (1, -1):
            nm = limit_name(which, sg)
            prog.add_sos(1.0 - sg * funcs[which] - s_lim[nm] * (1.0 - Wd), name=nm,
                         basis=monomials_up_to(4, 1))
    mu = prog.new_variable("mu")
    rest = Wd.compose({"v": 0.0, "w": 0.0})
    prog.add_sos(mu * (zs["a"] * zs["a"] + zs["b"] * zs["b"]) - rest, name="disc",
                 basis=np.array([[1, 0, 0, 0], [0, 1, 0, 0]], np.int64))
    prog.minimize(mu)
    r, status = _solve(prog, solver)
    if r is None:
        return None, status
    P = _sym(G.matrix(r.x))
    P = 0.5 * (P + P.T)
    for i, j in ((0, 1), (0, 3), (2, 1), (2, 3)):  # reflection b -> -b: solver dust only
        P[i, j] = P[j, i] = 0.0
    return P, status


def _input_level(P, K) -> float:
    """Largest ``γ`` with ``|v|, |w|, |Kv|, |Kw| <= 1`` on ``{z^T P z <= γ}`` (linear)."""
    Pinv = np.linalg.inv(P)
    rows = [np.eye(4)[2], np.eye(4)[3], K[0], K[1]]
    return min(1.0 / float(r @ Pinv @ r) for r in rows)


def _radius_lookahead(P, L) -> tuple[float, float]:
    """Look-ahead disc at rest ``(radius [m], S-lemma multiplier)``, backed off slightly."""
    lmax = float(np.linalg.eigvalsh(P[:2, :2]).max())
    r = 0.999 / math.sqrt(lmax)
    return float(f"{r * L:.6g}") * (1 - 1e-6), lmax * 1.0005


def _radius_centre(P, L, dt) -> tuple[float, float]:
    """Largest disc about the robot centre (``(a, b) = (d̃, 0)``) at rest, with its S-lemma
    multiplier (numerical search; the verifier proves it exactly)."""
    P2 = P[:2, :2]
    if P2[0, 0] * dt * dt >= 1.0:
        return 0.0, 0.0

    def lam_min(r, s):
        M = np.array([[s - P2[0, 0], -P2[0, 1], -s * dt], [-P2[1, 0], s - P2[1, 1], 0.0],
                      [-s * dt, 0.0, 1 - s * r * r + s * dt * dt]])
        return float(np.linalg.eigvalsh(M).min())

    lmax = float(np.linalg.eigvalsh(P2).max())
    ss = lmax * np.logspace(0.0, 3.0, 400)

    def best_s(r):
        vals = [lam_min(r, s) for s in ss]
        i = int(np.argmax(vals))
        return vals[i], float(ss[i])

    lo, hi = 0.0, 1.0 / math.sqrt(lmax) + dt
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if best_s(mid)[0] > 0:
            lo = mid
        else:
            hi = mid
    r = 0.995 * lo
    val, s = best_s(r)
    if not val > 0 or r <= 0:
        return 0.0, 0.0
    return float(f"{r * L:.6g}") * (1 - 1e-6), s


# ----------------------------------------------------------------------------------
# synthesis
# ----------------------------------------------------------------------------------


def synthesize_torque_region(spec: TorqueRegionSpec | None = None, **overrides
                             ) -> TorqueRegionResult:
    """Design, certify (rigorous check) and falsify one torque-model leader region."""
    spec = replace(spec or TorqueRegionSpec(), **overrides)
    model = torque_model(spec)
    lam = spec.contraction
    L = spec.length_unit
    t0 = time.perf_counter()
    log: list[dict] = []
    best = None
    size = {}
    for rate in spec.rates:
        t1 = time.perf_counter()
        cand = _candidate(model, rate, spec.vw_weight)
        if cand is None:
            log.append({"step": "linear", "rate": rate, "note": "linear design infeasible"})
            continue
        K, P = cand
        W = _poly_of_P(P)
        Kv, Kw = _poly_of_K(K[0]), _poly_of_K(K[1])
        level, statuses, prog, mults = _level(model, W, Kv, Kw, lam, 1e-3, 1.02,
                                              spec.bisect_iterations, spec.solver)
        size = _sdp_size(prog)
        entry = {"step": "analysis", "rate": rate, "level": level,
                 "linear_radius": L / math.sqrt(float(np.linalg.eigvalsh(P[:2, :2]).max())),
                 "statuses": statuses, "time": time.perf_counter() - t1}
        if level is not None:
            r_h = L / math.sqrt(float(np.linalg.eigvalsh(P[:2, :2] / level).max()))
            entry["lookahead_radius"] = r_h
            if best is None or r_h > best[0]:
                best = (r_h, P / level, K, level, mults)
        log.append(entry)
    if best is not None:
        r_h, P, K, _, mults = best
        best = _refine(spec, model, P, K, mults, r_h, log, t0)
    solve_seconds = time.perf_counter() - t0
    if best is None:
        raise InfeasibleError(f"torque region {spec.name!r}: no LQR candidate certified at any "
                              f"level (contraction {lam})")
    _, Pn, K, _, _ = best
    t1 = time.perf_counter()
    out = None
    factor = 1.0 - spec.backoff
    for _attempt in range(spec.max_backoffs + 1):
        out = _certify(spec, model, Pn / factor, K, log, solve_seconds, size)
        if out.proved:
            break
        log.append({"step": "certify", "backoff": factor, "status": out.status})
        factor *= 1.0 - spec.backoff
    return replace(out, certify_seconds=time.perf_counter() - t1)


def _rest_radius(P, level, L) -> float:
    return L / math.sqrt(float(np.linalg.eigvalsh(P[:2, :2] / level).max()))


def _score_k(spec, model, P, K):
    """A K-step trial: analysis of ``(W, K)`` (its multipliers), one V-step for this ``K``, and
    the analysis of the new ``W``; returns ``(radius, P normalised, multipliers)`` or None."""
    lam, L = spec.contraction, spec.length_unit
    Kv, Kw = _poly_of_K(K[0]), _poly_of_K(K[1])
    lv, _, _, mn = _level(model, _poly_of_P(P), Kv, Kw, lam, 0.5, 2.0, 6, spec.solver)
    if lv is None:
        return None
    best = (_rest_radius(P, lv, L), P / lv, mn)
    Pn, _ = _vstep(model, Kv, Kw, lam, mn[0], mn[1], spec.solver)
    if Pn is None:
        return best
    Pn = np.array([[float(f"{x:.8g}") for x in row] for row in Pn])
    lv2, _, _, mn2 = _level(model, _poly_of_P(Pn), Kv, Kw, lam, 0.9, 1.1, 5, spec.solver)
    if lv2 is not None and _rest_radius(Pn, lv2, L) > best[0]:
        best = (_rest_radius(Pn, lv2, L), Pn / lv2, mn2)
    return best


def _refine(spec, model, P, K, mults, r_h, log, t0):
    """Alternation from a certified ``(W, K)`` (``W`` normalised to level 1):

    * **V-step** (:func:`_vstep`, ``K`` and the multipliers fixed, ``W`` free) followed by
      an analysis (bisection on the level of the new ``W``), repeated while the look-ahead
      disc at rest grows by more than ``rel_tol``;
    * **K-step**: ``W`` fixed, a pattern search on the four gains (``Kv = k_a a + k_v ṽ``,
      ``Kw = k_b b + k_w ω̃``; steps ``±h·|main gain|``, ``h`` halved when no move
      helps), each trial scored by the analysis level it certifies.

    Every accepted iterate is certified by an analysis solve, so the disc never shrinks.
    Stops on the time budget, on ``max_rounds``, or when neither step improves.
    """
    lam, L = spec.contraction, spec.length_unit
    h = 0.2
    for rnd in range(1, spec.max_rounds + 1):
        improved = False
        Kv, Kw = _poly_of_K(K[0]), _poly_of_K(K[1])
        for it in range(1, spec.vsteps + 1):
            if time.perf_counter() - t0 > spec.time_budget:
                break
            t1 = time.perf_counter()
            Pn, st = _vstep(model, Kv, Kw, lam, mults[0], mults[1], spec.solver)
            entry = {"step": "vstep", "round": rnd, "iteration": it, "status": st}
            if Pn is None:
                log.append(entry)
                break
            Pn = np.array([[float(f"{x:.8g}") for x in row] for row in Pn])
            level, _, _, mn = _level(model, _poly_of_P(Pn), Kv, Kw, lam, 0.9, 1.1, 6,
                                     spec.solver)
            entry.update(level=level, time=time.perf_counter() - t1)
            if level is None:
                log.append(entry)
                break
            rn = _rest_radius(Pn, level, L)
            entry["lookahead_radius"] = rn
            log.append(entry)
            if rn > r_h:
                gain = rn / r_h - 1
                r_h, P, mults = rn, Pn / level, mn
                improved = improved or gain > spec.rel_tol
                if gain <= spec.rel_tol:
                    break
            else:
                break
        # K-step: pattern search, W fixed
        coords = [(0, 0), (0, 2), (1, 1), (1, 3)]
        while spec.kstep and time.perf_counter() - t0 <= spec.time_budget and h >= 0.02:
            t1 = time.perf_counter()
            trial_best = None
            for i, j in coords:
                main = abs(K[i, i])
                for sg in (1, -1):
                    Kt = K.copy()
                    Kt[i, j] = float(f"{Kt[i, j] + sg * h * main:.6g}")
                    sc = _score_k(spec, model, P, Kt)
                    if sc is not None and sc[0] > r_h * (1 + spec.rel_tol) and (
                            trial_best is None or sc[0] > trial_best[0]):
                        trial_best = (sc[0], Kt, sc[1], sc[2])
            entry = {"step": "kstep", "round": rnd, "h": h, "time": time.perf_counter() - t1}
            if trial_best is None:
                h *= 0.5
                entry["note"] = "no move improves; step halved"
                log.append(entry)
                continue
            r_h, K, P, mults = trial_best
            entry.update(lookahead_radius=r_h, K=K.tolist())
            log.append(entry)
            improved = True
            break
        if not improved or time.perf_counter() - t0 > spec.time_budget:
            break
    return (r_h, P, K, 1.0, mults)


def _sym(G) -> np.ndarray:
    G = np.array(G, dtype=np.float64)
    iu = np.triu_indices(G.shape[0], 1)
    G[(iu[1], iu[0])] = G[iu]
    return G


def _certify(spec, model, P, K, log, solve_seconds, size) -> TorqueRegionResult:
    from sosdesign.certificates.kinds import get_kind

    W = _poly_of_P(P)
    Kv, Kw = _poly_of_K(K[0]), _poly_of_K(K[1])
    prog, h = _program(model, W, Kv, Kw, spec.contraction, with_margin=True)
    r, status = _solve(prog, spec.solver)
    if r is None:
        return TorqueRegionResult(spec, W, Kv, Kw, 0.0, 0.0, False,
                                  f"margin re-solve failed ({status})", (), size,
                                  tuple(log), solve_seconds, 0.0)
    t = float(r.value(h.margin))
    parts = {}
    for name, c in h.mains.items():
        B = np.array(c.gram.basis, dtype=np.int64)
        parts[name] = {"basis": B, "gram": _sym(c.gram.matrix(r.x) + t * np.eye(B.shape[0])),
                       "sos": {}}
    for (owner, role), (gname, basis) in h.mults.items():
        S = _sym(prog.grams[gname].matrix(r.x) + t * np.eye(basis.shape[0]))
        parts[owner]["sos"][role] = (basis, S)
    # W in the stored (exact) form is the solver's W: re-derive P from it
    from sosdesign.certificates.kinds.leader_region import FPoly

    Pq = np.array([[float(x) for x in row] for row in quadratic_form(FPoly.from_polynomial(
        W, STATE))])
    rho_h, s_h = _radius_lookahead(Pq, spec.length_unit)
    rho_c, s_c = _radius_centre(Pq, spec.length_unit, spec.d / spec.length_unit)
    cert = torque_certificate(spec, model, W, Kv, Kw, parts, t, status,
                              (rho_h, s_h, rho_c, s_c), log, solve_seconds, size)
    kind = get_kind("torque_region")
    rows = list(kind.verify(cert))
    if spec.falsify_samples:
        rows += list(kind.falsify(cert, spec.falsify_samples, np.random.default_rng(spec.seed)))
    bad = [x for x in rows if x.passed is False]
    status = "proved" if not bad else f"NOT PROVED: {bad[0].check}: {bad[0].detail}"
    return TorqueRegionResult(spec, W, Kv, Kw, rho_h, rho_c, not bad, status, tuple(rows), size,
                              tuple(log), solve_seconds, 0.0, cert)


def torque_certificate(spec, model, W, Kv, Kw, parts, margin, status, discs, log,
                       solve_seconds, size, provenance=None):
    """Assemble a ``torque_region`` :class:`~sosdesign.certificates.Certificate`."""
    from sosdesign import __version__
    from sosdesign.certificates import Certificate
    from sosdesign.certificates.format import sos_constraint_arrays

    arrays: dict = {}
    for key, p in (("W", W), ("Kv", Kv), ("Kw", Kw)):
        q = p.with_vars(STATE)
        arrays[f"{key}.exps"] = np.array(q.exps, dtype=np.int64).reshape(-1, 4)
        arrays[f"{key}.coefs"] = np.array(q.coefs, dtype=np.float64)
    constraints = []
    for name, typ, recipe in REQUIRED_CONSTRAINTS:
        part_arrays, refs = sos_constraint_arrays(name, parts[name])
        arrays.update(part_arrays)
        params = {}
        if recipe == "torque.limit":
            _, which, side = name.split(".")
            params = {"which": which, "sign": 1 if side == "upper" else -1}
        constraints.append({"name": name, "type": typ, "recipe": recipe, "arrays": refs,
                            "params": params})
    rho_h, s_h, rho_c, s_c = discs
    claim = {
        "set": "Xi = {x = (px, py, v, theta, omega) : W(a, b, v/v_max, omega/omega_max) <= 1}, "
               "(a, b) = R(theta)^T (p + d (cos, sin) - xi)/L",
        "feedback": "v_ss = v_max Kv(z), omega+ = omega_max Kw(z); torques T_L, T_R from "
                    "(T_L + T_R) = b v_ss R M_v, (T_R - T_L) = (omega+ - omega)/Ts 2 R J_v / D",
        "centre": "certified at xi = 0; translation and rotation invariant",
        "contraction": float(spec.contraction),
        "core_level": 0.0,
        "invariance": "W(x+) <= lambda W(x) on Xi, x+ the true step of the torque ODE "
                      "(torques held over Ts)",
        "limits": {"v_max": float(spec.v_max), "omega_max": float(spec.omega_max),
                   "torque_max": float(model.torque_max)},
        "lookahead": float(spec.d),
        "scale": float(spec.length_unit),
        "level": 1.0,
        "inscribed": {"lookahead_radius": float(rho_h), "lookahead_multiplier": float(s_h),
                      "centre_radius": float(rho_c), "centre_multiplier": float(s_c),
                      "meaning": "at rest (v = omega = 0), any heading: |p_h - xi| <= "
                                 "lookahead_radius, or |p - xi| <= centre_radius => x in Xi"},
    }
    model_doc = {
        "name": "elisa3_torque",
        "Ts": float(spec.Ts),
        "state": ["px", "py", "v", "theta", "omega"],
        "input": ["T_L", "T_R"],
        "parameters": {"look_ahead": float(spec.d)},
        "recasting": "look-ahead body frame; true ZOH step = polynomial nominal map + three "
                     "bounded unknowns (ra, rb, rv) with degree-4 bounds (see the kind)",
        "prediction": "true zero-order-hold step of the torque ODE (not Euler)",
        "torque_model": model.to_dict(),
        "variables": list(VARS),
    }
    lite = [{k: v for k, v in e.items() if k in ("step", "rate", "linear_radius", "level",
                                                 "lookahead_radius", "time", "note",
                                                 "backoff", "status")}
            for e in log]
    sp = {k: v for k, v in asdict(spec).items() if k != "params"}
    return Certificate(
        kind="torque_region", name=spec.name, model=model_doc, claim=claim, arrays=arrays,
        constraints=tuple(constraints),
        solver={"name": spec.solver, "status": status, "gram_margin": float(margin)},
        provenance={"package_version": __version__, "solve_seconds": round(solve_seconds, 3),
                    "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                    "sdp": _jsonable(size), "spec": _jsonable(sp), "log": _jsonable(lite),
                    **dict(provenance or {})})


def _jsonable(x):
    return log_json(x)


# ----------------------------------------------------------------------------------
# offline task kind
# ----------------------------------------------------------------------------------

from sosdesign.offline.registry import Field, TaskKind, in_range, positive  # noqa: E402


class TorqueRegionTask(TaskKind):
    """``[[task]] kind = "torque_region"``: one torque-model leader region certificate.

    Uses the job's ``[model] Ts`` and ``[limits]`` (``v_max``, ``omega_max``) and the
    Elisa-3 parameters of :mod:`sosdesign.models.parameters` (friction, inertias, torque
    limit).  Keys::

        look_ahead = 0.04          # d [m]
        contraction = 0.95         # lambda
        rates = [0.90, 0.91, 0.92] # linear design rates tried (< contraction)
        vw_weight = 1.0            # weight of (v, omega) in the linear design objective
        backoff = 0.02             # level back-off before the rigorous check
        length_unit = 0.1          # error unit L [m]
    """

    kind = "torque_region"
    version = "1"
    output = "certificate"
    fields = {
        "look_ahead": Field(float, 0.04, positive, "[m]"),
        "contraction": Field(float, 0.95, in_range(0.0, 1.0, lo_open=True, hi_open=True)),
        "rates": Field(list, [0.90, 0.91, 0.92],
                       in_range(0.0, 1.0, lo_open=True, hi_open=True), item=float),
        "vw_weight": Field(float, 1.0, positive),
        "backoff": Field(float, 0.02, in_range(0.0, 0.2, lo_open=True, hi_open=True)),
        "length_unit": Field(float, 0.1, positive, "[m]"),
        "falsify_samples": Field(int, 10_000, in_range(0, 10**7)),
    }

    def validate(self, params, job, where):
        bad = [r for r in params["rates"] if not r < params["contraction"]]
        if bad:
            raise InputError(f"{where}: rates: each rate must be < contraction "
                             f"({params['contraction']:g}), got {bad[0]:g}")
        if not float(job.model["Ts"]) * float(job.limits["omega_max"]) < 1.0:
            raise InputError(f"{where}: Ts * omega_max must be < 1 rad per step")

    def build(self, spec, job, deps):
        p = spec.params
        s = TorqueRegionSpec(
            d=p["look_ahead"], contraction=p["contraction"], Ts=float(job.model["Ts"]),
            v_max=float(job.limits["v_max"]), omega_max=float(job.limits["omega_max"]),
            length_unit=p["length_unit"], rates=tuple(p["rates"]), vw_weight=p["vw_weight"],
            backoff=p["backoff"], falsify_samples=p["falsify_samples"], name=spec.name)
        res = synthesize_torque_region(s)
        if not res.proved:
            raise CheckFailedError(f"{spec.source}: torque region {spec.name!r}: {res.status}")
        cert = res.certificate
        return cert.replace(provenance={**dict(cert.provenance), "job": job.file,
                                        "job_sha256": job.sha256, "task": spec.group})


TASK = TorqueRegionTask()
