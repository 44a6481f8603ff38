r"""Leader PI regions: polynomial feedback ``K`` and region ``Ξ = {V <= 1}`` (SPEC §6, (4.23)-(4.36)).

For the sampled Elisa-3 unicycle (velocity commands ``(v, ω)``, ``Ts = 0.4 s``)
this module computes, by SOS programming, a polynomial feedback and a region
around an equilibrium ``ξ`` such that on ``Ξ`` (every heading):

1. **contraction**, hence positive invariance: ``V(x⁺) <= λ V(x)`` with ``x⁺``
   the robot's **real zero-order-hold step** (the arc), so ``V(x⁺) <= λ``
   (the core of the claim is ``{ξ}``: the decrease is strict everywhere on
   ``Ξ`` outside the look-ahead equilibrium);
2. **input limits** ``|v| <= v_max``, ``|ω| <= ω_max``;
3. a certified **footprint**: every robot-centre position of ``Ξ`` (any
   heading) lies in the disc ``|p − ξ| <= R``;
4. a certified **inscribed disc**: every state with ``|p − ξ| <= ρ`` is in
   ``Ξ`` *for every heading* (and the same for the look-ahead point,
   ``|p_h − ξ| <= ρ_h``).

Modelling choices (documented in :mod:`sosdesign.synthesis.leader_model`)
--------------------------------------------------------------------------
* Brockett: the full pose cannot be stabilised by smooth feedback; the
  look-ahead point ``p_h = p + d(cos θ, sin θ)`` is regulated instead, and
  ``V``, ``K`` are polynomials in ``(e = p_h − ξ, s, c)``.  Position-only
  convergence of ``p_h`` is what the leader needs: ``ξ`` moves every step.
* Rotation invariance: ``V = W(a, b)``, ``K = K_b(a, b)`` with the body-frame
  error ``(a, b) = R(θ)^T e`` (along-track / cross-track, so separate gains
  on the two come for free); the SOS programs live in ``(a, b)`` plus four
  bounded unknowns of the exact ZOH step -- an exact reduction, not an
  approximation (SPEC §3.4: discretise first, recast second).
* Reflection symmetry ``b -> −b``: ``W`` even in ``b``, ``K_v`` even, ``K_ω`` odd.

Algorithm (bilinear terms by alternation)
-----------------------------------------
1. **Start**: LQR (``control.dlqr``) on the linearised look-ahead dynamics
   ``q⁺ = q + Ts diag(1, d) u``, weights chosen so that the closed-loop poles are
   ``1 − 1.5 (1 − √λ)`` (faster than the contraction needs);
   ``W0 = q^T P q`` from the Riccati solution.
2. **Analysis** (``W``, ``K`` fixed): bisection on the level (Clarabel
   failures count as *not certified*), ``W ← W/γ*``.
3. Repeat until the look-ahead inscribed radius improves by less than
   ``rel_tol`` (1 %), ``max_iterations`` or the time budget:

   * **K-step** (``W`` fixed, ``K = K0 + ΔK`` in a trust region, the link
     multipliers ``ζ`` fixed): bisection on the level; ``W ← W/γ``;
   * **V-step** (``K`` and the level multipliers fixed, ``W`` free): minimise the
     largest eigenvalue of ``W`` (maximise the look-ahead inscribed radius).

   Every step's solution is itself a valid certificate, so the level never
   goes down.
4. **Certify**: analysis bisection, back the level off by ``backoff`` (2 %),
   re-solve with every Gram matrix kept ``⪰ t I`` (``t`` maximised), round,
   and run the rigorous verifier of the ``leader_region`` kind; on failure
   back off again (at most ``max_backoffs`` times) -- never report unproved
   as proved.  Footprint and inscribed discs get their own small SOS
   certificates.  Finally the falsifier samples the region with the true plant.

Entry points: :func:`synthesize_leader_region`, :func:`leader_family`,
:func:`leader_certificate`; offline task kind ``leader_region`` (:data:`TASK`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from sosdesign.errors import CheckFailedError, InfeasibleError, InputError
from sosdesign.hashing import log_json
from sosdesign.poly.basis import monomials_up_to
from sosdesign.poly.polynomial import Polynomial
from sosdesign.sos.bisect import bisect_parameter
from sosdesign.sos.result import GramCertificate

from .leader_model import (
    BODY_VARS,
    STATE_VARS,
    WORLD_VARS,
    FPoly,
    LeaderModel,
    symmetric_monomials,
)
from .leader_sos import (
    INPUT_CONSTRAINTS,
    _quadratic_form,
    analysis_program,
    input_name,
    kstep_program,
    vstep_program,
)

__all__ = [
    "LeaderRegionSpec",
    "LeaderRegionResult",
    "synthesize_leader_region",
    "leader_family",
    "format_family",
    "leader_certificate",
    "DEFAULT_FAMILY",
    "TASK",
]


@dataclass(frozen=True)
class LeaderRegionSpec:
    """What to synthesise (all lengths in metres).

    Attributes
    ----------
    d : float
        Look-ahead distance [m].
    contraction : float
        ``λ`` in ``V(x⁺) <= λ V(x)``.
    Ts, v_max, omega_max : float
        Sampling period and input limits.
    length_unit : float
        ``L``: the SOS programs work with errors in units of ``L`` (0.1 m).
    kw_degree : int
        Degree of the turn-rate feedback in ``(a, b)`` (1 = linear; 3 = cubic);
        the speed feedback is linear in ``a`` (its degree multiplies that of
        ``V(x⁺)``).
    max_iterations, rel_tol : int, float
        Alternation stops after ``max_iterations`` K/V rounds or when the
        look-ahead inscribed radius improves by less than ``rel_tol``.
    trust : float
        K-step trust region: ``|ΔK_i| <= trust · max|K|``.
    vstep : bool
        Run the V-step (shape of ``W``).
    backoff : float
        Relative level back-off before the rigorous check (SPEC §6: 1-2 %).
    max_backoffs : int
        Further back-offs tried when the rigorous check fails.
    radius_cap : float or None
        Stop growing once the look-ahead inscribed radius reaches this [m] and
        scale the region down to it (smaller family members).
    time_budget : float
        Seconds for the alternation (the final certification comes on top).
    falsify_samples : int
        States sampled by the falsifier (0: skip).
    name : str
        Certificate name.
    """

    d: float = 0.02
    contraction: float = 0.95
    Ts: float = 0.4
    v_max: float = 0.02
    omega_max: float = 0.5
    length_unit: float = 0.1
    kw_degree: int = 1
    max_iterations: int = 8
    rel_tol: float = 0.01
    trust: float = 0.3
    vstep: bool = True
    backoff: float = 0.02
    max_backoffs: int = 3
    radius_cap: float | None = None
    time_budget: float = 100.0
    falsify_samples: int = 10_000
    seed: int = 0
    solver: str = "clarabel"
    name: str = "leader_region"

    def __post_init__(self):
        for k in ("d", "Ts", "v_max", "omega_max", "length_unit", "time_budget"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v <= 0:
                raise InputError(f"LeaderRegionSpec.{k}: must be a positive number, got {v!r}")
        if not 0.0 < self.contraction < 1.0:
            raise InputError("LeaderRegionSpec.contraction: must be in (0, 1)")
        if self.kw_degree not in (1, 2, 3):
            raise InputError("LeaderRegionSpec.kw_degree: must be 1, 2 or 3")
        if not 0.0 < self.backoff < 0.2:
            raise InputError("LeaderRegionSpec.backoff: must be in (0, 0.2)")
        if self.radius_cap is not None and not self.radius_cap > 0:
            raise InputError("LeaderRegionSpec.radius_cap: must be > 0")

    def model(self) -> LeaderModel:
        return LeaderModel(self.Ts, self.d, self.v_max, self.omega_max, self.length_unit)


@dataclass(frozen=True)
class LeaderRegionResult:
    """Outcome of :func:`synthesize_leader_region`.

    ``W``, ``Kv``, ``Kw`` are the body-frame polynomials in scaled units
    (``(a, b)`` = error / ``L``; ``v = v_max Kv``, ``ω = omega_max Kw``); ``V``
    and ``K = (v, ω)`` the same in the world variables
    ``(ex, ey, s, c)`` = (look-ahead error in metres, ``sin θ``, ``cos θ``),
    physical units.  ``Ξ = {V <= 1}``.
    """

    spec: LeaderRegionSpec
    model: LeaderModel
    W: Polynomial
    Kv: Polynomial
    Kw: Polynomial
    V: Polynomial
    K: tuple
    level: float
    footprint: Mapping
    inscribed_radius: float
    lookahead_radius: float
    speed: Mapping
    contraction: float
    core: Mapping
    multipliers: Mapping
    certificates: tuple
    log: tuple
    stop_reason: str
    proved: bool
    status: str
    check_rows: tuple
    falsification: tuple
    solve_seconds: float
    certify_seconds: float
    certificate: object = field(default=None, repr=False)

    def summary(self) -> dict:
        """The numbers a runtime (or a report) needs, as plain data."""
        return {
            "name": self.spec.name,
            "d": self.spec.d,
            "contraction": self.contraction,
            "level": self.level,
            "inscribed_radius_centre_m": self.inscribed_radius,
            "inscribed_radius_lookahead_m": self.lookahead_radius,
            "footprint_radius_m": self.footprint["radius"],
            "speed_sustained_m_s": self.speed["sustained"],
            "speed_commanded_max_m_s": self.speed["commanded_max"],
            "core": dict(self.core),
            "proved": self.proved,
            "status": self.status,
            "solve_seconds": round(self.solve_seconds, 2),
            "certify_seconds": round(self.certify_seconds, 2),
            "iterations": sum(1 for r in self.log if r["step"] == "kstep"),
            "stop_reason": self.stop_reason,
        }


# ----------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------


def _sdp_size(prog) -> dict:
    st = prog.stats()
    blocks = st["psd_blocks"]
    return {"psd_blocks": len(blocks), "largest_psd": st["largest_psd"],
            "psd_sizes": sorted(set(blocks), reverse=True)[:4], "variables": st["variables"],
            "rows": st["rows"]}


def _bisect(prog, par, lo, hi, iterations, solver):
    br = bisect_parameter(prog, par, lo, hi, iterations=iterations, solver=solver)
    statuses = [s.solver_status for s in br.steps]
    return br, statuses


def _lookahead_radius(W: Polynomial, L: float) -> float:
    """``1/sqrt(lambda_max(P))`` in metres (quadratic ``W``), else a sampled estimate."""
    if W.degree == 2 and W.min_degree == 2:
        P = _quadratic_form(W)
        return L / math.sqrt(float(np.linalg.eigvalsh(P).max()))
    return L * _disc_radius(W, 0.0)


def _disc_radius(W: Polynomial, offset: float, n: int = 1440) -> float:
    """Largest ``ρ`` with ``W <= 1`` on the disc of radius ``ρ`` about ``(offset, 0)``
    (scaled units), by bisection on dense circles (an estimate; certified separately)."""
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    Wq = W.with_vars(STATE_VARS)

    def ok(r):
        rr = np.linspace(0.0, r, 16)[1:, None]
        pts = np.stack([offset + rr * np.cos(t), rr * np.sin(t)], axis=-1).reshape(-1, 2)
        return bool(np.all(Wq(pts) <= 1.0))

    lo, hi = 0.0, 1.0
    while ok(hi):
        lo, hi = hi, 2 * hi
        if hi > 1e3:
            return lo
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def _lqr_start(spec: LeaderRegionSpec):
    """Linear gains and ``P`` from ``control.dlqr`` on ``q⁺ = q + Ts diag(1, d) u`` (metres)."""
    import control

    A = np.eye(2)
    B = spec.Ts * np.diag([1.0, spec.d])
    target = 1.0 - 1.5 * (1.0 - math.sqrt(spec.contraction))  # closed-loop pole
    lo = np.full(2, -12.0)
    hi = np.full(2, 12.0)  # log10 of the input weights
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        K, S, E = control.dlqr(A, B, np.eye(2), np.diag(10.0 ** mid))
        poles = 1.0 - np.diag(np.asarray(K) @ B.T)  # diagonal system: 1 - k_i b_i
        # pole grows with the weight: too fast -> raise the weight
        fast = poles < target
        lo = np.where(fast, mid, lo)
        hi = np.where(fast, hi, mid)
    K, S, E = control.dlqr(A, B, np.eye(2), np.diag(10.0 ** (0.5 * (lo + hi))))
    return np.asarray(K, dtype=float), np.asarray(S, dtype=float), np.asarray(E)


def _initial(spec: LeaderRegionSpec, model: LeaderModel):
    K, S, E = _lqr_start(spec)
    L = spec.length_unit
    a, b = FPoly.variables(STATE_VARS)
    # v = -K[0,0] a_m ; omega = -K[1,1] b_m  (a_m = L a)
    Kv = a * (-float(K[0, 0]) * L / spec.v_max)
    Kw = b * (-float(K[1, 1]) * L / spec.omega_max)
    P = S * L * L  # W in scaled units, level to be found
    P = P / P.max()
    A_, B_ = Polynomial.variables(*STATE_VARS)
    W = float(P[0, 0]) * A_ * A_ + float(P[1, 1]) * B_ * B_
    # largest level at which the linear law respects the input limits
    Pinv = np.linalg.inv(P)
    kv = np.array([-float(K[0, 0]) * L / spec.v_max, 0.0])
    kw = np.array([0.0, -float(K[1, 1]) * L / spec.omega_max])
    g_in = min(1.0 / float(kv @ Pinv @ kv), 1.0 / float(kw @ Pinv @ kw))
    info = {"lqr_gains": [float(K[0, 0]), float(K[1, 1])], "lqr_poles": [float(abs(x)) for x in E],
            "input_level": g_in}
    return W, Kv, Kw, g_in, info


def _fpoly(p: Polynomial, rel: float = 1e-9) -> FPoly:
    """Exact copy of a solver polynomial, without the solver's numerical dust (``|c| <=
    rel · max|c|``), which would only raise the degree of the certificate."""
    p = p.with_vars(STATE_VARS)
    if p.nterms:
        p = p.truncate(rel * float(np.abs(p.coefs).max()))
    return FPoly.from_polynomial(p, STATE_VARS)


def _norm(p: Polynomial, gamma: float) -> Polynomial:
    return p * (1.0 / gamma)


# ----------------------------------------------------------------------------------
# the alternation
# ----------------------------------------------------------------------------------


def synthesize_leader_region(spec: LeaderRegionSpec | None = None, **overrides
                             ) -> LeaderRegionResult:
    """Synthesise, certify and falsify one leader region (see the module docstring).

    Parameters
    ----------
    spec : LeaderRegionSpec, optional
        Defaults (``d = 0.02``, ``λ = 0.95``, Elisa-3 limits) if omitted;
        keyword overrides are applied with :func:`dataclasses.replace`.

    Returns
    -------
    LeaderRegionResult
        ``proved`` is True only if every constraint passed the rigorous
        verifier of the ``leader_region`` kind.

    Raises
    ------
    InfeasibleError
        No level could be certified even for the starting feedback.
    """
    spec = replace(spec or LeaderRegionSpec(), **overrides)
    model = spec.model()
    L = spec.length_unit
    lam = spec.contraction
    solver = spec.solver
    t_start = time.perf_counter()
    log: list[dict] = []

    W, Kv, Kw, g_in, info = _initial(spec, model)
    log.append({"iteration": 0, "step": "lqr", **info, "time": 0.0})

    # ---- initial analysis
    t0 = time.perf_counter()
    prog, h = analysis_program(model, W, Kv, Kw, lam)
    size = _sdp_size(prog)
    br, st = _bisect(prog, h.gamma, 1e-3 * g_in, 1.02 * g_in, 16, solver)
    if br.level is None:
        raise InfeasibleError(f"leader region {spec.name!r}: the LQR start is not certified at "
                              f"any level >= {1e-3 * g_in:.3g} (contraction {lam}); "
                              f"solver: {st[-1] if st else 'no solve'}")
    gamma = br.level
    W = _norm(W, gamma)
    res = br.result
    # multipliers of the identities scale with the level: (identity of W)/gamma is the
    # identity of W/gamma with the free multipliers divided by gamma
    zeta = {nm: res.value(h.free[nm]) * (1.0 / gamma) for nm in ("sin_link", "arc_link")}
    rho = _lookahead_radius(W, L)
    log.append({"iteration": 0, "step": "analysis", "level": gamma, "lookahead_radius": rho,
                "sdp": size, "solves": len(st), "statuses": st,
                "time": time.perf_counter() - t0})

    kv_basis = np.array([[1, 0]], dtype=np.int64)  # speed: linear in the along-track error
    kw_basis = symmetric_monomials(spec.kw_degree, 1)  # turn: odd in b
    stop = f"max_iterations ({spec.max_iterations}) reached"
    last_gain = 2.0
    best = (rho, W, Kv, Kw)
    for it in range(1, spec.max_iterations + 1):
        if time.perf_counter() - t_start > spec.time_budget:
            stop = f"time budget ({spec.time_budget:g} s) spent"
            break
        rho_prev = rho
        # ---- K-step: W fixed, K free in a trust region, link multipliers fixed
        t0 = time.perf_counter()
        Kvp, Kwp = Kv.to_polynomial(), Kw.to_polynomial()
        trust = {"v": spec.trust * max(float(np.abs(Kvp.coefs).max(initial=0.0)), 1e-3),
                 "omega": spec.trust * max(float(np.abs(Kwp.coefs).max(initial=0.0)), 1e-3)}
        prog, h = kstep_program(model, W, Kv, Kw, lam, zeta, kv_basis, kw_basis, trust)
        size = _sdp_size(prog)
        upper = min(1.0 + 3.0 * (last_gain - 1.0) + 0.05, 4.0)
        # the analysis level sits on the boundary of feasibility: start slightly below it
        br, st = _bisect(prog, h.gamma, 0.98, upper, 7, solver)
        if br.level is None:
            br2, st2 = _bisect(prog, h.gamma, 0.8, 0.98, 3, solver)
            br, st = br2, st + st2
        entry = {"iteration": it, "step": "kstep", "sdp": size, "solves": len(st),
                 "statuses": st, "time": time.perf_counter() - t0}
        if br.level is None:
            entry.update(level=None, note="not certified at the current level")
            log.append(entry)
            stop = "K-step not certified at the current level (multipliers of the last step)"
            break
        res = br.result
        gk = last_gain = br.level
        Kv = _fpoly(res.value(h.K["v"]))
        Kw = _fpoly(res.value(h.K["omega"]))
        W = _norm(W, gk)
        rho = _lookahead_radius(W, L)
        entry.update(level=gk, lookahead_radius=rho, Kv=str(Kv.to_polynomial()),
                     Kw=str(Kw.to_polynomial()))
        log.append(entry)
        # ---- V-step: K and the level multipliers fixed, W free
        if spec.vstep:
            t0 = time.perf_counter()
            sigma0 = res.value(prog.grams[h.sos["sigma0"][0]].poly())
            sig_in = {nm: res.value(prog.grams[h.sos[f"s.{nm}"][0]].poly()) * gk
                      for nm in (input_name(w, sg) for w, sg in INPUT_CONSTRAINTS)}
            w_basis = np.array([[2, 0], [0, 2]], dtype=np.int64)
            vprog, vh = vstep_program(model, Kv, Kw, lam, w_basis, sigma0, sig_in)
            r = vprog.solve(solver=solver, raise_on_failure=False)
            entry = {"iteration": it, "step": "vstep", "sdp": _sdp_size(vprog), "solves": 1,
                     "statuses": [r.solver_status], "time": time.perf_counter() - t0}
            accepted = False
            if r.success:
                Wn = r.value(vh.W).with_vars(STATE_VARS)
                rn = _lookahead_radius(Wn, L)
                accepted = rn > rho
                if accepted:
                    W, rho = Wn, rn
                entry.update(objective=r.objective, lookahead_radius=rn)
            entry["accepted"] = accepted
            log.append(entry)
        # ---- analysis of (W, K): level and the link multipliers for the next K-step
        t0 = time.perf_counter()
        prog, h = analysis_program(model, W, Kv, Kw, lam)
        br, st = _bisect(prog, h.gamma, 0.995, 1.0 + 2 * max(gk - 1.0, 0.01), 6, solver)
        entry = {"iteration": it, "step": "analysis", "sdp": _sdp_size(prog),
                 "solves": len(st), "statuses": st, "time": time.perf_counter() - t0}
        if br.level is None:
            entry.update(level=None, note="not re-certified; stopping")
            log.append(entry)
            stop = "analysis could not re-certify the iterate"
            break
        W = _norm(W, br.level)
        rho = _lookahead_radius(W, L)
        zeta = {nm: br.result.value(h.free[nm]) * (1.0 / br.level)
                for nm in ("sin_link", "arc_link")}
        improvement = (rho - rho_prev) / rho_prev
        entry.update(level=br.level, lookahead_radius=rho, relative_improvement=improvement)
        log.append(entry)
        if rho > best[0]:
            best = (rho, W, Kv, Kw)
        if spec.radius_cap is not None and rho >= spec.radius_cap:
            stop = f"radius cap {spec.radius_cap:g} m reached"
            break
        if improvement < spec.rel_tol:
            stop = (f"converged: relative improvement {improvement:.2%} of the look-ahead "
                    f"inscribed radius < {spec.rel_tol:.0%}")
            break
    solve_seconds = time.perf_counter() - t_start
    if best[0] > rho:  # the last round made it worse: keep the best iterate
        rho, W, Kv, Kw = best
        log.append({"iteration": len(log), "step": "revert", "lookahead_radius": rho,
                    "time": 0.0})

    if spec.radius_cap is not None and rho > spec.radius_cap:
        W = W * (rho / spec.radius_cap) ** 2
        rho = _lookahead_radius(W, L)
        log.append({"iteration": len(log), "step": "cap", "lookahead_radius": rho, "time": 0.0})

    t1 = time.perf_counter()
    out = _certify(spec, model, W, Kv, Kw, log, stop, solve_seconds)
    return replace(out, certify_seconds=time.perf_counter() - t1)


# ----------------------------------------------------------------------------------
# certification
# ----------------------------------------------------------------------------------


def _sym(G: np.ndarray) -> np.ndarray:
    """Exactly symmetric copy (upper triangle mirrored)."""
    G = np.array(G, dtype=np.float64)
    iu = np.triu_indices(G.shape[0], 1)
    G[(iu[1], iu[0])] = G[iu]
    return G


def _solution_parts(prog, h, r) -> tuple[dict, float]:
    """Per constraint: main ``(basis, gram)`` with ``+ t I`` and every multiplier; and ``t``."""
    t = float(r.value(h.margin)) if h.margin is not None else 0.0
    out = {}
    for name, c in h.constraints.items():
        B = np.array(c.gram.basis, dtype=np.int64)
        Q = c.gram.matrix(r.x) + t * np.eye(B.shape[0])
        out[name] = {"basis": B, "gram": _sym(Q), "sos": {}, "free": {}}
    for mname, (gname, basis) in h.sos.items():
        S = _sym(prog.grams[gname].matrix(r.x) + t * np.eye(basis.shape[0]))
        owner = "contraction" if mname == "sigma0" or mname.startswith("tau.") else \
            mname[len("s."):]
        role = mname if owner == "contraction" else "s"
        out[owner]["sos"][role] = (np.array(basis, dtype=np.int64), S)
    for nm, z in h.free.items():
        p = r.value(z).with_vars(BODY_VARS)
        out["contraction"]["free"][f"eta.{nm}"] = (np.array(p.exps, dtype=np.int64),
                                                  np.array(p.coefs, dtype=np.float64))
    return out, t


def _disc_certificate(W: Polynomial, kind: str, value: float, offset: float, solver: str):
    """SOS certificate of a footprint (``kind="footprint"``, ``value = R̃²``) or an inscribed
    disc (``kind="inscribed"``, ``value = ρ̃²``) in scaled units; Gram margin maximised."""
    from sosdesign.sos.program import SOSProgram

    a, b = Polynomial.variables(*STATE_VARS)
    q2 = (a - offset) * (a - offset) + b * b
    Wq = W.with_vars(STATE_VARS)
    prog = SOSProgram(STATE_VARS, name=f"leader.{kind}")
    t = prog.new_variable("margin")
    prog.add_inequality(t, 0.0, ">=")
    prog.add_inequality(t, 1e-2, "<=")
    one = np.zeros((1, 2), dtype=np.int64)
    s = prog.new_gram(one, STATE_VARS, name="s.S").poly() + t * Polynomial.constant(1.0,
                                                                                   STATE_VARS)
    expr = (value - q2 - s * (1.0 - Wq)) if kind == "footprint" else (1.0 - Wq - s * (value - q2))
    half = max(1, Wq.degree // 2)
    basis = monomials_up_to(2, half)
    zz = Polynomial(STATE_VARS, 2 * basis, np.ones(basis.shape[0]))
    c = prog.add_sos(expr - t * zz, name=kind, basis=basis)
    prog.maximize(t)
    r = prog.solve(solver=solver, raise_on_failure=False)
    if not r.success or r.objective is None or r.objective <= 0:
        return None
    tv = float(r.objective)
    return {"basis": np.array(basis, dtype=np.int64),
            "gram": _sym(c.gram.matrix(r.x) + tv * np.eye(basis.shape[0])), "free": {},
            "sos": {"s": (one, _sym(prog.grams["s.S"].matrix(r.x) + tv * np.eye(1)))}}


def _footprint_min(W: Polynomial, offset: float, solver: str) -> float | None:
    """Smallest ``R̃²`` with ``R̃² − |q − (offset, 0)|² ≥ 0`` on ``{W <= 1}`` (SOS, s constant)."""
    from sosdesign.sos.program import SOSProgram

    a, b = Polynomial.variables(*STATE_VARS)
    q2 = (a - offset) * (a - offset) + b * b
    prog = SOSProgram(STATE_VARS, name="leader.footprint.min")
    R2 = prog.new_variable("R2")
    s = prog.new_sos_poly(np.zeros((1, 2), dtype=np.int64), STATE_VARS, name="s")
    prog.add_sos(R2 - q2 - s * (1.0 - W.with_vars(STATE_VARS)), name="fp",
                 basis=monomials_up_to(2, max(1, W.degree // 2)))
    prog.minimize(R2)
    r = prog.solve(solver=solver, raise_on_failure=False)
    return float(r.objective) if r.success else None


def _polygon(radius: float, n: int = 24) -> list[list[float]]:
    """Regular ``n``-gon (CCW) containing the disc of ``radius`` (slightly enlarged)."""
    a = 2 * np.pi * (np.arange(n) + 0.5) / n
    R = radius / math.cos(math.pi / n) * (1 + 1e-9)
    return [[float(R * math.cos(t)), float(R * math.sin(t))] for t in a]


def _up(x: float, rel: float = 0.0) -> float:
    return math.nextafter(x * (1 + rel), math.inf)


def _down(x: float, rel: float = 0.0) -> float:
    return math.nextafter(x * (1 - rel), -math.inf)


def _certify(spec, model, W, Kv, Kw, log, stop, solve_seconds) -> LeaderRegionResult:
    from sosdesign.certificates.kinds.leader_region import KIND, world_polynomials

    lam, L, solver = spec.contraction, spec.length_unit, spec.solver
    dt = spec.d / L
    t0 = time.perf_counter()
    prog, h = analysis_program(model, W, Kv, Kw, lam)
    br, st = _bisect(prog, h.gamma, 0.8, 1.2, 10, solver)
    if br.level is None:
        br, st = _bisect(prog, h.gamma, 0.05, 0.8, 12, solver)
    if br.level is None:
        raise InfeasibleError(f"leader region {spec.name!r}: final analysis not certified "
                              f"({st[-1] if st else 'no solve'})")
    W = _norm(W, br.level)
    log.append({"iteration": len(log), "step": "final analysis", "level": br.level,
                "lookahead_radius": _lookahead_radius(W, L), "solves": len(st),
                "statuses": st, "time": time.perf_counter() - t0})
    factor = 1.0
    cert = None
    rows: list = []
    status = "not proved"
    for _attempt in range(spec.max_backoffs + 1):
        factor *= 1.0 - spec.backoff
        t0 = time.perf_counter()
        Wc = _norm(W, factor)
        prog, h = analysis_program(model, Wc, Kv, Kw, lam, with_margin=True)
        r = prog.solve(solver=solver, raise_on_failure=False)
        entry = {"iteration": len(log), "step": "certify", "backoff_level": factor,
                 "sdp": _sdp_size(prog), "statuses": [r.solver_status]}
        if not r.success or not r.objective or r.objective <= 0:
            entry.update(note="margin solve failed", time=time.perf_counter() - t0)
            log.append(entry)
            continue
        parts, tmargin = _solution_parts(prog, h, r)
        # footprint and inscribed discs (scaled units)
        R2 = _footprint_min(Wc, dt, solver)
        rho_c = _disc_radius(Wc, dt) * 0.99
        rho_h = _disc_radius(Wc, 0.0) * 0.99
        if R2 is None:
            entry.update(note="footprint SOS failed", time=time.perf_counter() - t0)
            log.append(entry)
            continue
        R = _up(L * math.sqrt(R2), 0.01)
        rho_c_m, rho_h_m = _down(L * rho_c), _down(L * rho_h)
        fp = _disc_certificate(Wc, "footprint", (R / L) ** 2 * (1 - 1e-12), dt, solver)
        ic = _disc_certificate(Wc, "inscribed", (rho_c_m / L) ** 2 * (1 + 1e-12), dt, solver)
        il = _disc_certificate(Wc, "inscribed", (rho_h_m / L) ** 2 * (1 + 1e-12), 0.0, solver)
        if fp is None or ic is None or il is None:
            entry.update(note="footprint / inscribed SOS failed", time=time.perf_counter() - t0)
            log.append(entry)
            continue
        parts["footprint"] = fp
        parts["inscribed.centre"] = ic
        parts["inscribed.lookahead"] = il
        speed = _speed(Wc, Kv, lam, spec, rho_h_m)
        cert = leader_certificate(
            spec, model, Wc.with_vars(STATE_VARS), Kv, Kw, parts, footprint_radius=R,
            inscribed_centre=rho_c_m, inscribed_lookahead=rho_h_m, speed=speed,
            backoff_level=factor, solver_info={"name": solver, "status": r.solver_status,
                                               "gram_margin": tmargin},
            log=log, solve_seconds=solve_seconds)
        rows = KIND.verify(cert)
        bad = [x for x in rows if x.passed is False]
        entry.update(gram_margin=tmargin, verified=not bad, time=time.perf_counter() - t0)
        if bad:
            entry["failed"] = [f"{x.check}: {x.detail}" for x in bad][:3]
        log.append(entry)
        if not bad:
            status = "proved"
            break
        cert = None
    if cert is None:
        raise CheckFailedError(f"leader region {spec.name!r}: no backed-off level passed the "
                               f"rigorous check after {spec.max_backoffs + 1} attempts "
                               f"({log[-1].get('failed') or log[-1].get('note')})")
    fals: list = []
    if spec.falsify_samples:
        t0 = time.perf_counter()
        from sosdesign.certificates.kinds.leader_region import KIND as _K

        fals = _K.falsify(cert, spec.falsify_samples, np.random.default_rng(spec.seed))
        log.append({"iteration": len(log), "step": "falsify", "samples": spec.falsify_samples,
                    "passed": all(x.passed is not False for x in fals),
                    "time": time.perf_counter() - t0})
        if any(x.passed is False for x in fals):
            status = "proved but FALSIFIED (the rigorous check and sampling disagree: a bug)"
    wp = world_polynomials(model, FPoly.from_polynomial(Wc, STATE_VARS), Kv, Kw)
    mults = {c["name"]: dict(c["arrays"]) for c in cert.constraints}
    certs = tuple(GramCertificate(n, BODY_VARS if n == "contraction" else STATE_VARS,
                                  Polynomial.zero(()), p["basis"], p["gram"])
                  for n, p in parts.items())
    return LeaderRegionResult(
        spec=spec, model=model, W=Wc.with_vars(STATE_VARS), Kv=Kv.to_polynomial(),
        Kw=Kw.to_polynomial(), V=wp["V"].to_polynomial(),
        K=(wp["Kv_world"].to_polynomial(), wp["Kw_world"].to_polynomial()),
        level=factor, footprint={"type": "disc", "radius": R,
                                 "polygon": cert.claim["footprint"]["polygon"]},
        inscribed_radius=rho_c_m, lookahead_radius=rho_h_m, speed=speed, contraction=lam,
        core={"level": 0.0, "radius": 0.0,
              "note": "V(x+) <= lambda V(x) on all of Xi (no core)"},
        multipliers=mults, certificates=certs, log=tuple(log), stop_reason=stop,
        proved=status == "proved", status=status, check_rows=tuple(rows),
        falsification=tuple(fals), solve_seconds=solve_seconds, certify_seconds=0.0,
        certificate=cert)


def _speed(W: Polynomial, Kv: FPoly, lam: float, spec: LeaderRegionSpec, rho_h: float) -> dict:
    """Speeds the region allows.

    ``sustained``: a centre moving by ``s`` per step keeps a state of
    ``{V <= λ}`` inside the moved region when ``{W <= λ} ⊕ B(s) ⊂ {W <= 1}``;
    for a quadratic ``W`` that is ``s <= (1 − √λ) ρ_h`` (support functions), so
    a leader that re-centres every step can travel at ``(1 − √λ) ρ_h / Ts``.
    ``commanded_max``: the largest ``|v|`` the feedback commands on ``Ξ``.
    """
    sustained = (1.0 - math.sqrt(lam)) * rho_h / spec.Ts
    Wq = W.with_vars(STATE_VARS)
    if Wq.degree == 2:
        P = _quadratic_form(Wq)
        k = Kv.to_polynomial().with_vars(STATE_VARS)
        g = np.array([k.coefficient([1, 0]), k.coefficient([0, 1])])
        vmax = spec.v_max * math.sqrt(float(g @ np.linalg.solve(P, g)))
    else:  # pragma: no cover - quadratic W only for now
        vmax = spec.v_max
    return {"sustained": sustained, "commanded_max": min(vmax, spec.v_max),
            "definition": "sustained = (1 - sqrt(lambda)) * lookahead inscribed radius / Ts"}


def leader_certificate(spec, model, W, Kv, Kw, parts, *, footprint_radius, inscribed_centre,
                       inscribed_lookahead, speed, backoff_level, solver_info, log,
                       solve_seconds, provenance=None):
    """Assemble a ``leader_region`` :class:`~sosdesign.certificates.Certificate`."""
    from sosdesign import __version__
    from sosdesign.certificates import Certificate
    from sosdesign.certificates.format import sos_constraint_arrays
    from sosdesign.certificates.kinds.leader_region import (
        REQUIRED_CONSTRAINTS,
        world_polynomials,
    )

    arrays: dict = {}

    def put_poly(key, p: FPoly | Polynomial, vars):
        if isinstance(p, FPoly):
            e, f, _ = p.over(vars).float_arrays()
        else:
            q = p.with_vars(vars)
            e, f = np.array(q.exps, dtype=np.int64), np.array(q.coefs, dtype=np.float64)
        arrays[f"{key}.exps"] = np.asarray(e, dtype=np.int64).reshape(-1, len(vars))
        arrays[f"{key}.coefs"] = np.asarray(f, dtype=np.float64)

    Wf = FPoly.from_polynomial(W, STATE_VARS)
    put_poly("W", Wf, STATE_VARS)
    put_poly("Kv", Kv, STATE_VARS)
    put_poly("Kw", Kw, STATE_VARS)
    for key, p in world_polynomials(model, Wf, Kv, Kw).items():
        put_poly(key, p, WORLD_VARS)
    constraints = []
    for name, typ, recipe in REQUIRED_CONSTRAINTS:
        part_arrays, refs = sos_constraint_arrays(name, parts[name])
        arrays.update(part_arrays)
        params: dict = {}
        if recipe == "leader.input":
            which, sign = name.split(".")[1], (1 if name.endswith("upper") else -1)
            params = {"input": which, "sign": sign}
        elif recipe == "leader.inscribed":
            params = {"about": name.split(".")[1]}
        constraints.append({"name": name, "type": typ, "recipe": recipe, "arrays": refs,
                            "params": params})
    claim = {
        "set": "Xi = {x = (px, py, theta) : V(ex, ey, s, c) <= 1}, e = (p + d (cos, sin) - xi)/L",
        "feedback": "v = v_max Kv(a, b), omega = omega_max Kw(a, b); a = c ex + s ey, "
                    "b = c ey - s ex (world: Kv_world, Kw_world over (ex, ey, s, c))",
        "centre": "certified at xi = 0; translation invariant (holds for every xi)",
        "contraction": float(spec.contraction),
        "core_level": 0.0,
        "invariance": "V(x+) <= lambda V(x) <= lambda on Xi, x+ the true zero-order-hold step",
        "limits": {"v_max": float(spec.v_max), "omega_max": float(spec.omega_max)},
        "lookahead": float(spec.d),
        "scale": float(spec.length_unit),
        "level": 1.0,
        "backoff_level": float(backoff_level),
        "footprint": {"type": "disc", "radius": float(footprint_radius),
                      "about": "robot centre positions p - xi, every state of Xi",
                      "polygon": _polygon(footprint_radius)},
        "inscribed_radius": float(inscribed_lookahead),
        "inscribed_radius_centre": float(inscribed_centre),
        "inscribed": "|p_h - xi| <= inscribed_radius, or |p - xi| <= inscribed_radius_centre, "
                     "any heading => x in Xi",
        "speed": {k: (float(v) if isinstance(v, (int, float)) else v) for k, v in speed.items()},
        "arrays": {"W": "W", "Kv": "Kv", "Kw": "Kw", "V": "V", "K": ["Kv_world", "Kw_world"]},
    }
    model_doc = {
        "name": "unicycle",
        "Ts": float(spec.Ts),
        "state": ["px", "py", "theta"],
        "input": ["v", "omega"],
        "parameters": {"look_ahead": float(spec.d)},
        "recasting": "look-ahead body frame (a, b) = R(theta)^T (p_h - xi)/L; exact ZOH step "
                     "q+ = R(-delta)(q - d e1) + d e1 + v Ts (S, -C) with unknowns cos, sin, "
                     "S, C bounded by identities (circle, sin/arc links) and ranges",
        "prediction": "true zero-order-hold step (not Euler)",
        "leader_model": model.to_dict(),
        "body_variables": list(BODY_VARS),
        "world_variables": list(WORLD_VARS),
    }
    lite_log = [{k: v for k, v in e.items() if k in ("iteration", "step", "level", "time",
                                                    "lookahead_radius", "solves")}
                for e in log]
    return Certificate(
        kind="leader_region", name=spec.name, model=model_doc, claim=claim, arrays=arrays,
        constraints=tuple(constraints),
        solver={"name": solver_info["name"], "status": solver_info["status"],
                "gram_margin": float(solver_info["gram_margin"])},
        provenance={"package_version": __version__, "solve_seconds": round(solve_seconds, 3),
                    "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                    "spec": {k: v for k, v in asdict(spec).items() if v is not None},
                    "log": _jsonable(lite_log), **dict(provenance or {})})


def _jsonable(x):
    return log_json(x)


# ----------------------------------------------------------------------------------
# family
# ----------------------------------------------------------------------------------

#: The default family: ``(name, d, λ)``; sizes from ~0.3 m down to ~0.03 m.
DEFAULT_FAMILY = (
    ("leader_d040_l095", 0.04, 0.95),   # largest: look-ahead radius ~0.31 m, ~0.019 m/s
    ("leader_d040_l090", 0.04, 0.90),   # ~0.15 m, fast (~0.019 m/s)
    ("leader_d040_l080", 0.04, 0.80),   # ~0.08 m, fast
    ("leader_d020_l095", 0.02, 0.95),   # the feasibility study's d, K optimised: ~0.15 m
    ("leader_d010_l090", 0.01, 0.90),   # smallest: robot-centre disc ~0.03 m
)


def leader_family(members: Sequence = DEFAULT_FAMILY, base: LeaderRegionSpec | None = None,
                  **overrides) -> list[LeaderRegionResult]:
    """Synthesise several members (``(name, d, contraction)`` tuples or specs).

    The runtime picks the largest member that fits (all are certified at
    ``ξ = 0``, translation invariant).  Returns the results in the given order.
    """
    base = replace(base or LeaderRegionSpec(), **overrides)
    out = []
    for m in members:
        spec = m if isinstance(m, LeaderRegionSpec) else replace(base, name=m[0], d=m[1],
                                                                  contraction=m[2])
        out.append(synthesize_leader_region(spec))
    return out


def format_family(results: Sequence[LeaderRegionResult]) -> str:
    """A plain-text table of family members (what ``python -m sosdesign.synthesis.leader``
    prints)."""
    head = (f"{'name':<20} {'d[m]':>5} {'lam':>5} {'rho_c[m]':>9} {'rho_h[m]':>9} "
            f"{'R_fp[m]':>8} {'v_sus':>7} {'v_cmd':>7} {'iter':>4} {'solve[s]':>8} "
            f"{'cert[s]':>7} status")
    lines = [head, "-" * len(head)]
    for r in results:
        s = r.summary()
        lines.append(f"{s['name']:<20} {s['d']:>5.3f} {s['contraction']:>5.2f} "
                     f"{s['inscribed_radius_centre_m']:>9.4f} "
                     f"{s['inscribed_radius_lookahead_m']:>9.4f} {s['footprint_radius_m']:>8.4f} "
                     f"{s['speed_sustained_m_s']:>7.4f} {s['speed_commanded_max_m_s']:>7.4f} "
                     f"{s['iterations']:>4d} {s['solve_seconds']:>8.1f} "
                     f"{s['certify_seconds']:>7.1f} {s['status']}")
    return "\n".join(lines)


# ----------------------------------------------------------------------------------
# offline task kind
# ----------------------------------------------------------------------------------

from sosdesign.offline.registry import OPTIONAL, Field, TaskKind, in_range, positive  # noqa: E402


class LeaderRegionTask(TaskKind):
    """``[[task]] kind = "leader_region"``: one leader region certificate.

    Keys::

        look_ahead = 0.04      # d [m]
        contraction = 0.95     # lambda
        kw_degree = 1          # degree of the turn-rate feedback in (a, b)
        max_iterations = 8     # alternation rounds
        rel_tol = 0.01         # stop when the radius improves by less
        backoff = 0.02         # level back-off before the rigorous check
        radius_cap = 0.05      # optional: cap on the look-ahead inscribed radius [m]
        length_unit = 0.1      # error unit L [m]
    """

    kind = "leader_region"
    version = "1"
    output = "certificate"
    fields = {
        "look_ahead": Field(float, 0.04, positive, "[m]"),
        "contraction": Field(float, 0.95, in_range(0.0, 1.0, lo_open=True, hi_open=True)),
        "kw_degree": Field(int, 1, in_range(1, 3)),
        "max_iterations": Field(int, 8, in_range(0, 50)),
        "rel_tol": Field(float, 0.01, in_range(0.0, 1.0)),
        "backoff": Field(float, 0.02, in_range(0.0, 0.2, lo_open=True, hi_open=True)),
        "radius_cap": Field(float, OPTIONAL, positive, "[m] (default: none)"),
        "length_unit": Field(float, 0.1, positive, "[m]"),
        "falsify_samples": Field(int, 10_000, in_range(0, 10**7)),
    }

    def validate(self, params, job, where):
        if job.model["name"] != "unicycle":
            raise InputError(f"{where}: leader_region needs [model] name = \"unicycle\", got "
                             f"{job.model['name']!r}")

    def build(self, spec, job, deps):
        p = spec.params
        s = LeaderRegionSpec(
            d=p["look_ahead"], contraction=p["contraction"], Ts=float(job.model["Ts"]),
            v_max=float(job.limits["v_max"]), omega_max=float(job.limits["omega_max"]),
            length_unit=p["length_unit"], kw_degree=p["kw_degree"],
            max_iterations=p["max_iterations"], rel_tol=p["rel_tol"], backoff=p["backoff"],
            radius_cap=p["radius_cap"],
            falsify_samples=p["falsify_samples"], name=spec.name)
        res = synthesize_leader_region(s)
        if not res.proved:
            raise CheckFailedError(f"{spec.source}: leader region {spec.name!r}: {res.status}")
        cert = res.certificate
        return cert.replace(provenance={**dict(cert.provenance), "job": job.file,
                                        "job_sha256": job.sha256, "task": spec.group})


TASK = LeaderRegionTask()


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m sosdesign.synthesis.leader [--quick] [--out DIR] [--log]``: synthesise the
    default family, print the table (and every iteration with ``--log``), save the
    certificates to ``DIR``."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m sosdesign.synthesis.leader")
    ap.add_argument("--quick", action="store_true", help="only the d = 0.02 member")
    ap.add_argument("--out", help="directory for the certificate files")
    ap.add_argument("--log", action="store_true", help="print every alternation step")
    args = ap.parse_args(argv)
    members = [m for m in DEFAULT_FAMILY if m[1] == 0.02] if args.quick else DEFAULT_FAMILY
    results = leader_family(members)
    if args.log:
        for r in results:
            print(f"== {r.spec.name}: {r.stop_reason}")
            for e in r.log:
                sdp = e.get("sdp", {})
                lv = e.get("level")
                rh = e.get("lookahead_radius")
                print(f"  {e['iteration']!s:>3} {e['step']:<15} level="
                      f"{'-' if lv is None else f'{lv:.4f}'} rho_h="
                      f"{'-' if rh is None else f'{rh:.4f}'} psd={sdp.get('psd_sizes', '-')} "
                      f"solves={e.get('solves', '-')} t={e.get('time', 0.0):.1f}s")
    print(format_family(results))
    if args.out:
        from sosdesign.certificates import save_certificate

        for r in results:
            save_certificate(r.certificate, args.out)
        print(f"saved {len(results)} certificates to {args.out}")
    return 0 if all(r.proved for r in results) else 1


if __name__ == "__main__":
    raise SystemExit(main())
