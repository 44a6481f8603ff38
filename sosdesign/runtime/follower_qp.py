"""Follower MPC ``P_F^{i,j}`` (4.48)-(4.53) as one small QP per agent step (SPEC section 10).

Model and linearisation
-----------------------
Unicycle state ``x = (px, py, theta)``, input ``u = (v, omega)``, Euler
prediction model ``x+ = x + Ts f(x, u)`` (4.17).  The QP is posed about the
assumed trajectory ``(x_hat, u_hat)`` (the previous optimum shifted by one
step, (4.54)) in deviations ``x~ = x - x_hat``, ``u~ = u - u_hat``.  For every
PLDI vertex ``(Phi_k, G_k)``, ``k = 1..Gamma`` (4.49)::

    x~^k(j+1) = Phi_k x~^k(j) + G_k u~(j) + r(j),   x~^k(0) = x(t) - x_hat(0)

with the defect ``r(j) = f_d(x_hat(j), u_hat(j)) - x_hat(j+1)`` (zero when
``x_hat`` is an exact Euler rollout), so the prediction is right for any
assumed trajectory.  The input deviations are shared by all vertices; there
is one predicted sequence per vertex.

Constraints (on every vertex's prediction, steps ``j = 1..N``)
-------------------------------------------------------------
* heading inside the PLDI window, ``theta_lo <= theta^k(j) <= theta_hi``, and
  speed inside the window, so the inclusion stays valid;
* input limits ``|v| <= v_max``, ``|omega| <= omega_max`` on ``u_hat + u~`` (4.50);
* position inside the safe convex polygon ``H_j p <= g_j`` (per step allowed:
  the transmitted safe sets of (4.41), (4.51));
* terminal position inside a polygon, normally
  :func:`~sosdesign.runtime.cp_polygon.ball_intersection_polygon` of the two
  latest father balls (4.52);
* separation to each neighbour's assumed positions (4.53): the non-convex
  ``||p - p_hat_q|| >= beta_min`` is replaced by the half-plane
  ``n^T (p - p_hat_q) >= beta_min`` with ``n`` the unit vector from
  ``p_hat_q(j)`` to the agent's own assumed ``x_hat(j)`` (a convex inner
  approximation, since ``||d|| >= n^T d``), and ``||p - p_hat_q|| <= beta_max``
  by ``beta_arcs`` chords of the circle's arc beyond that half-plane (the
  polygon is inscribed in the segment ``{n^T d >= beta_min, ||d|| <= beta_max}``).

Cost (why this form)
--------------------
(4.38) is the worst case over the vertices of a quadratic tracking cost plus a
quadratic input cost.  The input term does not depend on the vertex (the
inputs are shared), so it is kept exactly, ``sum_j ||u(j)||^2_{R_u}`` (plus a
small ``rho ||u~||^2`` that keeps the plan near the assumed one).  The worst
case of the vertices' *quadratic* tracking costs ``J_k`` would need a
QCQP/SOCP epigraph.  To stay a QP, with ``e_k(j) = p^k(j) - z(j)``
(``z(N) = x_f``), weights ``w_j`` (``track_quad``, ``terminal_quad`` at ``N``)
and the vertex average ``J_bar = (1/Gamma) sum_k J_k``::

    max_k J_k = J_bar + max_k (J_k - J_bar)
    J_k - J_bar = sum_j 2 w_j e_hat(j) . (p^k(j) - p_bar(j)) + O(spread^2, spread * ||e - e_hat||)

where ``e_hat`` is the error of the assumed trajectory and ``p_bar`` the mean
vertex prediction.  ``worst_case="linearised"`` (default) therefore minimises
the *vertex-averaged quadratic cost plus a linear worst-case bound*: an
epigraph variable ``t`` above every vertex's first-order excess ``J_k - J_bar``
(``Gamma`` rows, no extra variables).  It is exact to first order in the
vertex spread, which is small (the vertices differ by ``Ts`` times the window
width), convex, and keeps the interior-point iterations at about 12.

``worst_case="l1"`` is the exact min-max alternative for a 1-norm cost:
``t >= w1 sum_{j<N} ||e_k(j)||_1 + w1T ||e_k(N)||_1`` for every ``k`` through
``2 Gamma N`` auxiliary variables (the 1-norm is within ``sqrt(2)`` of the
2-norm), on top of the averaged quadratic term; it is exact but about 1.5-2x
slower (LP-like degeneracy: ~21 instead of ~13 iterations).

Solver
------
One QP per agent and step, built once with a fixed sparsity pattern (every
vertex block is stored dense, explicit zeros included; polygons with fewer
edges and absent neighbours are padded with inactive rows), then updated in
place.  Two backends, each through its own API:

* ``"clarabel"`` (default): interior point; ``DefaultSolver`` once, then
  ``update(q=, A=, b=)`` (presolve off, structural zeros kept).  About 15
  iterations whatever the data.
* ``"osqp"``: ADMM; ``OSQP().setup`` once, then ``update(q=, l=, u=, Ax=)``,
  warm-started and polished.  On this problem family it needs thousands of
  iterations (the vertex predictions are nearly identical, so their
  constraints are nearly parallel, and the heading moves the positions only
  through ``Ts v``), hence 10-100x slower; kept for comparison and imported
  only when chosen, so the runtime loads one solver (Clarabel).

A returned solution is re-checked against every constraint by rolling the
vertex models out from the returned inputs (:func:`check_solution`);
``success`` is true only if that check passes.  On failure the caller falls
back to the shifted assumed trajectory, :func:`shift_assumed`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import clarabel
import numpy as np
import scipy.sparse as sp

# Forward-Euler unicycle step (4.17) on (..., 3) states and (..., 2) inputs: the prediction model.
from sosdesign.models.unicycle_step import unicycle_euler_step as unicycle_euler

__all__ = [
    "FollowerProblem",
    "FollowerQP",
    "FollowerSolution",
    "FollowerWeights",
    "check_solution",
    "rollout_vertices",
    "shift_assumed",
    "unicycle_euler",
    "unicycle_window_vertices",
]

NX, NU = 3, 2
INF = np.inf


# --------------------------------------------------------------------------- model helpers


def unicycle_window_vertices(theta_interval, v_interval, Ts: float
                             ) -> tuple[np.ndarray, np.ndarray]:
    """Six Euler-discretised PLDI vertices covering a heading/speed window (SPEC 8).

    The Jacobians ``A = [[0, 0, -v s], [0, 0, v c], [0, 0, 0]]``,
    ``B = [[c, 0], [s, 0], [0, 1]]`` depend on ``(c, s) = (cos th, sin th)``;
    the arc of ``(c, s)`` over the heading interval is enclosed by the triangle
    of its end points and the intersection of the end-point tangents, and the
    product with the two speed end points gives 6 vertices whose hull contains
    every Jacobian of the window.  ``Phi_k = I + Ts A_k``, ``G_k = Ts B_k`` (4.4).

    Parameters
    ----------
    theta_interval : (lo, hi)
        Heading window, ``hi - lo < pi``.
    v_interval : (lo, hi)
        Speed window.
    Ts : float

    Returns
    -------
    Phi : (6, 3, 3) array
    G : (6, 3, 2) array
    """
    lo, hi = (float(a) for a in theta_interval)
    half = 0.5 * (hi - lo)
    if not 0.0 <= half < 0.5 * np.pi:
        raise ValueError(f"heading window must satisfy 0 <= hi - lo < pi, got {theta_interval}")
    mid = 0.5 * (lo + hi)
    cs = [(math.cos(lo), math.sin(lo)), (math.cos(hi), math.sin(hi)),
          (math.cos(mid) / math.cos(half), math.sin(mid) / math.cos(half))]
    Phi, G = [], []
    for v in (float(v_interval[0]), float(v_interval[1])):
        for c, s in cs:
            A = np.array([[0, 0, -v * s], [0, 0, v * c], [0, 0, 0]])
            B = np.array([[c, 0], [s, 0], [0, 1]])
            Phi.append(np.eye(3) + Ts * A)
            G.append(Ts * B)
    return np.array(Phi), np.array(G)


def shift_assumed(x_hat, u_hat, terminal_feedback: Callable, Ts: float,
                  u_limits: tuple[float, float] | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Assumed trajectory for the next step (4.54): shift and append the terminal step.

    ``x_new(k) = x*(k+1)``, ``k = 0..N-1``; ``x_new(N) = f_d(x*(N), K(x*(N)))``;
    ``u_new(k) = u*(k+1)``, ``k = 0..N-2``; ``u_new(N-1) = K(x*(N))``.

    It is also the fallback when the QP fails: apply ``u_new(0)`` (the old
    ``u*(1)``) and keep the shifted trajectory as the plan.

    Parameters
    ----------
    x_hat : (N + 1, 3) array
        Optimal (or previous assumed) states ``x*(t+k|t)``, ``k = 0..N``.
    u_hat : (N, 2) array
        Matching inputs.
    terminal_feedback : callable
        ``K(x) -> (v, omega)``, the terminal feedback ``K_j`` of (4.37).
    Ts : float
    u_limits : (v_max, omega_max), optional
        Clip the appended input to these limits.

    Returns
    -------
    x_new : (N + 1, 3) array
    u_new : (N, 2) array
    """
    x_hat = np.asarray(x_hat, dtype=float)
    u_hat = np.asarray(u_hat, dtype=float)
    uN = np.asarray(terminal_feedback(x_hat[-1]), dtype=float).reshape(NU)
    if u_limits is not None:
        uN = np.clip(uN, -np.asarray(u_limits, float), np.asarray(u_limits, float))
    x_new = np.vstack([x_hat[1:], unicycle_euler(x_hat[-1], uN, Ts)[None]])
    u_new = np.vstack([u_hat[1:], uN[None]])
    return x_new, u_new


# --------------------------------------------------------------------------- values


def _ro(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class FollowerWeights:
    """Cost weights of the follower QP (see the module docstring).

    Attributes
    ----------
    input : (float, float)
        ``R_u = diag(input)`` on ``(v, omega)``.
    input_dev : float
        ``rho`` on ``||u~||^2`` (keeps the plan close to the assumed one).
    track_l1, terminal_l1 : float
        Weights of the worst-case 1-norm tracking / terminal errors
        (``worst_case="l1"`` only).
    track_quad, terminal_quad : float
        Weights ``w_j`` of the squared tracking / terminal errors (vertex
        average, and the linearised worst-case excess).
    epigraph : float
        Weight of the worst-case epigraph variable ``t``.
    """

    input: tuple[float, float] = (1.0, 0.01)
    input_dev: float = 1e-3
    track_l1: float = 1.0
    terminal_l1: float = 5.0
    track_quad: float = 10.0
    terminal_quad: float = 50.0
    epigraph: float = 1.0


@dataclass(frozen=True, eq=False)
class FollowerProblem:
    """Data of one follower QP instance (one agent, one step).

    Parameters
    ----------
    x0 : (3,) array
        Measured state ``x(t)``; its heading is unwrapped next to ``x_hat[0]``.
    x_hat : (N + 1, 3) array
        Assumed states, ``k = 0..N``.
    u_hat : (N, 2) array
        Assumed inputs, ``k = 0..N-1``.
    Phi : (Gamma, 3, 3) array
    G : (Gamma, 3, 2) array
        PLDI vertices (4.18)-(4.20).
    reference : (N, 2) array
        Path-planner reference ``z^i(t+k)``, ``k = 0..N-1`` (row 0 enters no
        cost: ``x(t)`` is fixed).
    terminal_target : (2,) array
        ``x_f^i`` of the terminal cost.
    safe_H, safe_g : (m, 2), (m,) or (N, m, 2), (N, m)
        Safe polygon(s) for the predicted positions ``j = 1..N``; rows with
        ``g = +inf`` are inactive (padding).
    terminal_H, terminal_g : (mT, 2), (mT,)
        Terminal polygon for ``p(N)``.
    neighbors : (n_nb, N + 1, 2) array
        Neighbours' assumed positions ``p_hat_q(t+k)``, ``k = 0..N``.
    theta_window : (2,) or (N, 2)
        Heading interval of the PLDI window, for ``j = 1..N``.
    speed_window : (2,) or (N, 2)
        Speed interval of the PLDI window, for ``j = 0..N-1``.
    v_max, omega_max, Ts : float
        Limits and sampling time.
    beta_min, beta_max : float or array
        Separation bounds of (4.53): a scalar for every neighbour and step, or
        per neighbour ``(n_nb,)``, or per neighbour and step ``(n_nb, N + 1)``
        (row ``k`` for ``p_hat_q(t+k)``; column 0 is unused).  ``beta_max =
        inf`` disables the upper bound (for that neighbour / step);
        ``beta_min = 0`` with ``beta_max = inf`` disables the pair.
    """

    x0: np.ndarray
    x_hat: np.ndarray
    u_hat: np.ndarray
    Phi: np.ndarray
    G: np.ndarray
    reference: np.ndarray
    terminal_target: np.ndarray
    safe_H: np.ndarray
    safe_g: np.ndarray
    terminal_H: np.ndarray
    terminal_g: np.ndarray
    neighbors: np.ndarray
    theta_window: np.ndarray
    speed_window: np.ndarray
    v_max: float
    omega_max: float
    beta_min: float | np.ndarray
    beta_max: float | np.ndarray
    Ts: float

    def __post_init__(self):
        x_hat = np.asarray(self.x_hat, dtype=float)
        N = x_hat.shape[0] - 1
        if x_hat.ndim != 2 or x_hat.shape[1] != NX or N < 1:
            raise ValueError(f"x_hat must be (N+1, 3) with N >= 1, got {x_hat.shape}")

        def arr(name, shape):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != shape:
                raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
            return a

        def per_step(name, tail):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape == tail:
                a = np.broadcast_to(a, (N,) + tail)
            if a.shape[0] != N or a.shape[1:] != tail:
                raise ValueError(f"{name} must have shape {tail} or {(N,) + tail}, got {a.shape}")
            return a

        Phi = np.asarray(self.Phi, dtype=float)
        if Phi.ndim != 3 or Phi.shape[1:] != (NX, NX):
            raise ValueError(f"Phi must be (Gamma, 3, 3), got {Phi.shape}")
        vals = {
            "x_hat": x_hat,
            "x0": arr("x0", (NX,)),
            "u_hat": arr("u_hat", (N, NU)),
            "Phi": Phi,
            "G": arr("G", (Phi.shape[0], NX, NU)),
            "reference": arr("reference", (N, 2)),
            "terminal_target": arr("terminal_target", (2,)),
            "terminal_H": np.atleast_2d(np.asarray(self.terminal_H, dtype=float)),
            "terminal_g": np.atleast_1d(np.asarray(self.terminal_g, dtype=float)),
            "theta_window": per_step("theta_window", (2,)),
            "speed_window": per_step("speed_window", (2,)),
        }
        sH = np.asarray(self.safe_H, dtype=float)
        sH = np.broadcast_to(sH, (N,) + sH.shape) if sH.ndim == 2 else sH
        sg = np.asarray(self.safe_g, dtype=float)
        sg = np.broadcast_to(sg, (N,) + sg.shape) if sg.ndim == 1 else sg
        if sH.ndim != 3 or sH.shape[0] != N or sH.shape[2] != 2 or sg.shape != sH.shape[:2]:
            raise ValueError(f"safe_H/safe_g must be (m,2)/(m,) or (N,m,2)/(N,m), got "
                             f"{np.shape(self.safe_H)} and {np.shape(self.safe_g)}")
        vals["safe_H"], vals["safe_g"] = sH, sg
        if vals["terminal_H"].shape != (len(vals["terminal_g"]), 2):
            raise ValueError("terminal_H must be (mT, 2) and terminal_g (mT,)")
        nb = np.asarray(self.neighbors, dtype=float).reshape(-1, N + 1, 2)
        vals["neighbors"] = nb
        for k, v in vals.items():
            object.__setattr__(self, k, _ro(v))
        for k in ("v_max", "omega_max", "Ts"):
            object.__setattr__(self, k, float(getattr(self, k)))
        for k in ("beta_min", "beta_max"):
            b = np.asarray(getattr(self, k), dtype=float)
            if b.ndim == 0:
                object.__setattr__(self, k, float(b))
                continue
            if b.shape == (len(nb),):
                b = np.repeat(b[:, None], N + 1, axis=1)
            if b.shape != (len(nb), N + 1):
                raise ValueError(f"{k} must be a scalar, (n_nb,) or (n_nb, N+1), got {b.shape}")
            object.__setattr__(self, k, _ro(b))
        lo, hi = self.beta_bounds()
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo < 0) or np.any(
                np.isfinite(hi) & (hi <= lo)):
            raise ValueError("need 0 <= beta_min < beta_max (beta_max may be inf)")

    @property
    def horizon(self) -> int:
        """``N``."""
        return self.x_hat.shape[0] - 1

    @property
    def n_vertices(self) -> int:
        """``Gamma``."""
        return self.Phi.shape[0]

    def x_tilde0(self) -> np.ndarray:
        """Initial deviation ``x(t) - x_hat(0)`` with the heading wrapped to (-pi, pi]."""
        d = self.x0 - self.x_hat[0]
        d[2] = math.remainder(d[2], 2 * math.pi)
        return d

    def defects(self) -> np.ndarray:
        """``r(j) = f_d(x_hat(j), u_hat(j)) - x_hat(j+1)``, shape (N, 3)."""
        return unicycle_euler(self.x_hat[:-1], self.u_hat, self.Ts) - self.x_hat[1:]

    def input_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds (N, 2) on ``u = u_hat + u~``: limits (4.50) intersected with the window."""
        lo = np.column_stack([np.maximum(-self.v_max, self.speed_window[:, 0]),
                              np.full(self.horizon, -self.omega_max)])
        hi = np.column_stack([np.minimum(self.v_max, self.speed_window[:, 1]),
                              np.full(self.horizon, self.omega_max)])
        return lo, hi

    def beta_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Separation bounds ``(beta_min, beta_max)`` as (n_nb, N) arrays for ``j = 1..N``."""
        n, N = self.neighbors.shape[0], self.horizon
        out = []
        for b in (self.beta_min, self.beta_max):
            a = np.asarray(b, dtype=float)
            out.append(np.full((n, N), float(a)) if a.ndim == 0 else np.array(a[:, 1:]))
        return out[0], out[1]

    def separation_normals(self) -> np.ndarray:
        """Unit normals (n_nb, N+1, 2) from each neighbour's to the agent's assumed position."""
        d = self.x_hat[None, :, :2] - self.neighbors
        nrm = np.linalg.norm(d, axis=2, keepdims=True)
        fallback = np.array([1.0, 0.0])
        return np.where(nrm > 1e-12, d / np.maximum(nrm, 1e-300), fallback)


@dataclass(frozen=True, eq=False)
class FollowerSolution:
    """Result of one follower QP.

    Attributes
    ----------
    success : bool
        OSQP reported ``solved`` and the independent constraint check passed.
    status : str
        OSQP's status string (with a note when the check failed).
    u0 : (2,) array
        First input to apply, ``u_hat(0) + u~(0)``.
    predicted_positions : (N + 1, 2) array
        Positions of ``predicted_states``.
    inputs : (N, 2) array
        The optimal input sequence ``u_hat + u~``.
    cost : float
        Value of the QP's cost (see the module docstring), ``nan`` on failure.
    solve_time : float
        Wall time (s) of assembling, updating and solving.
    predicted_states : (N + 1, 3) array
        Vertex-averaged predicted states: a convex combination of the vertex
        predictions (constant ``alpha = 1/Gamma``), so it satisfies every
        (convex) constraint too.
    vertex_states : (Gamma, N + 1, 3) array
        Prediction of each PLDI vertex.
    iterations : int
    max_violation : float
        Largest constraint violation found by the independent check.
    """

    success: bool
    status: str
    u0: np.ndarray
    predicted_positions: np.ndarray
    inputs: np.ndarray
    cost: float
    solve_time: float
    predicted_states: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    vertex_states: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3)))
    iterations: int = 0
    max_violation: float = float("nan")


# --------------------------------------------------------------------------- checking


def rollout_vertices(problem: FollowerProblem, inputs) -> np.ndarray:
    """Vertex predictions (Gamma, N+1, 3) of the inputs ``u = u_hat + u~`` (4.49)."""
    p = problem
    du = np.asarray(inputs, dtype=float) - p.u_hat
    r = p.defects()
    X = np.empty((p.n_vertices, p.horizon + 1, NX))
    xt = np.broadcast_to(p.x_tilde0(), (p.n_vertices, NX)).copy()
    X[:, 0] = xt
    Gu = np.einsum("kab,jb->jka", p.G, du) + r[:, None, :]  # (N, Gamma, 3)
    PhiT = np.swapaxes(p.Phi, 1, 2)
    for j in range(p.horizon):
        xt = (xt[:, None, :] @ PhiT)[:, 0] + Gu[j]
        X[:, j + 1] = xt
    return X + p.x_hat[None]


def check_solution(problem: FollowerProblem, inputs, vertex_states=None) -> float:
    """Largest violation of the QP's constraints by the input sequence ``inputs``.

    Rolls every vertex model out from ``inputs`` and evaluates heading window,
    input limits, safe polygons, terminal polygon and the separation
    constraints; returns the maximum violation (0 when all hold).
    """
    p = problem
    u = np.asarray(inputs, dtype=float)
    X = rollout_vertices(p, u)
    pos = X[:, 1:, :2]  # (Gamma, N, 2)
    lo, hi = p.input_bounds()
    v = [np.max(lo - u, initial=0.0), np.max(u - hi, initial=0.0)]
    th = X[:, 1:, 2]
    v += [np.max(p.theta_window[:, 0] - th, initial=0.0),
          np.max(th - p.theta_window[:, 1], initial=0.0)]
    act = np.isfinite(p.safe_g)
    s = np.einsum("jmc,kjc->kjm", p.safe_H, pos) - np.where(act, p.safe_g, 0.0)
    v.append(np.max(np.where(act[None], s, 0.0), initial=0.0))
    actT = np.isfinite(p.terminal_g)
    sT = pos[:, -1] @ p.terminal_H.T - np.where(actT, p.terminal_g, 0.0)
    v.append(np.max(np.where(actT[None], sT, 0.0), initial=0.0))
    if len(p.neighbors):
        n = p.separation_normals()[:, 1:]  # (n_nb, N, 2)
        d = pos[:, None] - p.neighbors[None, :, 1:]  # (Gamma, n_nb, N, 2)
        bmin, bmax = p.beta_bounds()  # (n_nb, N)
        low = bmin[None] - np.einsum("qjc,kqjc->kqj", n, d)
        v.append(np.max(np.where(bmin[None] > 0.0, low, 0.0), initial=0.0))
        fin = np.isfinite(bmax)
        if fin.any():
            excess = np.linalg.norm(d, axis=-1) - np.where(fin, bmax, 0.0)[None]
            v.append(np.max(np.where(fin[None], excess, 0.0), initial=0.0))
    return float(max(v))


# --------------------------------------------------------------------------- the QP


class FollowerQP:
    """The follower MPC QP of one agent, set up once and updated in place.

    Parameters
    ----------
    horizon : int
        ``N``.
    n_vertices : int
        ``Gamma``.
    n_safe : int
        Rows of the safe polygon (smaller polygons are padded with inactive rows).
    n_terminal : int
        Rows of the terminal polygon (padded).
    n_neighbors : int
        Maximum number of neighbours (fewer are padded).
    weights : FollowerWeights
    backend : {"clarabel", "osqp"}
        QP solver, each through its own API with in-place data updates:
        Clarabel (interior point: ``DefaultSolver`` once, then ``update(P, q, A,
        b)``) or OSQP (ADMM: ``setup`` once, then ``update(q, l, u, Ax)``,
        warm-started, polished).  Clarabel is the default: on this problem
        family ADMM needs thousands of iterations (the vertex predictions are
        nearly identical, so their constraints are nearly parallel, and the
        heading enters the positions only through ``Ts v``), while the
        interior-point method converges in about 15.
    worst_case : {"linearised", "l1"}
        How the worst case over the vertices enters the cost (module docstring).
    n_upper : int, optional
        Neighbour slots (the first ones) that may carry an upper bound
        ``beta_max`` (default: all); fewer slots mean fewer rows.
    beta_arcs : int
        Chords approximating the arc of ``||p - p_hat_q|| <= beta_max`` beyond
        the linearised lower bound (the polygon is inscribed in the circular
        segment ``{n^T d >= beta_min, ||d|| <= beta_max}``).
    tol : float
        Solver tolerance (Clarabel gap/feasibility; OSQP eps_abs = eps_rel).
    check_tol : float
        Tolerance of the independent constraint check behind ``success``.
    time_limit : float, optional
        Solver time limit (s) per solve.
    accept_inaccurate : bool
        Clarabel only: also use the iterate of an inaccurate stop
        (``AlmostSolved``, ``InsufficientProgress``, ``MaxIterations``,
        ``MaxTime``) when it passes the independent constraint check (it is
        then feasible, though perhaps not optimal).
    **solver_settings
        Extra settings passed to the backend.
    """

    #: Clarabel statuses whose iterate may still be used when it passes :func:`check_solution`
    _INACCURATE = ("AlmostSolved", "InsufficientProgress", "MaxIterations", "MaxTime")

    #: row groups: name -> "eq", "two" (l <= a z <= u), "up" (a z <= u), "lo" (a z >= l)
    _KINDS = {"dyn": "eq", "head": "two", "inp": "two", "safe": "up", "term": "up",
              "sepL": "lo", "sepU": "up", "epi": "lo", "aux": "lo"}

    def __init__(self, horizon: int, n_vertices: int, n_safe: int, n_terminal: int,
                 n_neighbors: int = 0, weights: FollowerWeights | None = None, *,
                 backend: str = "clarabel", worst_case: str = "linearised",
                 beta_arcs: int = 3, tol: float = 1e-7,
                 check_tol: float = 1e-6, time_limit: float | None = None,
                 accept_inaccurate: bool = False, n_upper: int | None = None,
                 **solver_settings):
        if backend not in ("clarabel", "osqp"):
            raise ValueError(f"backend must be 'clarabel' or 'osqp', got {backend!r}")
        if worst_case not in ("linearised", "l1"):
            raise ValueError(f"worst_case must be 'linearised' or 'l1', got {worst_case!r}")
        self.worst_case = worst_case
        if horizon < 1 or n_vertices < 1 or n_safe < 0 or n_terminal < 0 or n_neighbors < 0:
            raise ValueError("need horizon >= 1, n_vertices >= 1 and non-negative row counts")
        self.N, self.nv = int(horizon), int(n_vertices)
        self.mS, self.mT, self.nq = int(n_safe), int(n_terminal), int(n_neighbors)
        self.w = weights or FollowerWeights()
        self.ns = int(beta_arcs)
        self.nqU = self.nq if n_upper is None else int(n_upper)
        if not 0 <= self.nqU <= self.nq:
            raise ValueError("n_upper must be between 0 and n_neighbors")
        if self.ns < 1:
            raise ValueError("beta_arcs must be >= 1")
        self.backend = backend
        self.check_tol = float(check_tol)
        self.accept_inaccurate = bool(accept_inaccurate)
        if backend == "osqp":
            self.settings = dict(eps_abs=tol, eps_rel=tol, polishing=True, verbose=False,
                                 max_iter=20000, warm_starting=True, polish_refine_iter=5)
            if time_limit is not None:
                self.settings["time_limit"] = float(time_limit)
        else:
            # one thread (a robot computer runs one agent per core); no iterative
            # refinement: measured 40 % faster with violations still ~1e-10
            self.settings = dict(verbose=False, presolve_enable=False,
                                 input_sparse_dropzeros=False, tol_gap_abs=tol, tol_gap_rel=tol,
                                 tol_feas=tol, max_iter=100, max_threads=1,
                                 iterative_refinement_enable=False)
            if time_limit is not None:
                self.settings["time_limit"] = float(time_limit)
        self.settings.update(solver_settings)
        self._solver = None
        self._layout()

    # ---- index layout
    def _layout(self):
        N, nv, mS, mT, nq, ns = self.N, self.nv, self.mS, self.mT, self.nq, self.ns
        self.nU = N * NU
        self.nX = nv * N * NX
        self.it = self.nU + self.nX
        self.nS = nv * N * 2 if self.worst_case == "l1" else 0
        self.n = self.it + 1 + self.nS
        iu = np.arange(self.nU).reshape(N, NU)
        ix = self.nU + np.arange(self.nX).reshape(nv, N, NX)  # ix[k, j-1, c] is x~^k(j)
        isx = self.it + 1 + np.arange(self.nS).reshape(nv, N, 2) if self.nS else None
        sizes = [("dyn", nv * N * NX), ("head", nv * N), ("inp", N * NU), ("safe", nv * N * mS),
                 ("term", nv * mT), ("sepL", nv * N * nq), ("sepU", nv * N * self.nqU * ns),
                 ("epi", nv), ("aux", nv * N * 2 * 2 if self.nS else 0)]
        off, self.rows = 0, {}
        for name, size in sizes:
            self.rows[name] = (off, off + size)
            off += size
        self.m = off
        R = {k: np.arange(a, b) for k, (a, b) in self.rows.items()}
        r_dyn = R["dyn"].reshape(nv, N, NX)
        r_head = R["head"].reshape(nv, N)
        r_inp = R["inp"].reshape(N, NU)
        r_safe = R["safe"].reshape(nv, N, mS)
        r_term = R["term"].reshape(nv, mT)
        r_sepL = R["sepL"].reshape(nv, N, nq)
        r_sepU = R["sepU"].reshape(nv, N, self.nqU, ns)
        r_epi = R["epi"]
        r_aux = R["aux"].reshape(nv, N, 2, 2) if self.nS else None
        rows, cols = [], []

        def add(r, c):
            r, c = np.broadcast_arrays(r, c)
            rows.append(r.ravel())
            cols.append(c.ravel())

        # the order of these blocks is the order of the values in _values()
        add(r_dyn, ix)  # x~(j+1): identity [k, j, c]
        add(r_dyn[:, 1:, :, None], ix[:, :-1, None, :])  # -Phi_k [k, j, c, c'], j >= 1
        add(r_dyn[:, :, :, None], iu[None, :, None, :])  # -G_k [k, j, c, c']
        add(r_head, ix[:, :, 2])
        add(r_inp, iu)
        add(r_safe[..., None], ix[:, :, None, :2])  # [k, j, i, c]
        add(r_term[..., None], ix[:, -1, None, :2])  # [k, i, c]
        add(r_sepL[..., None], ix[:, :, None, :2])  # [k, j, q, c]
        add(r_sepU[..., None], ix[:, :, None, None, :2])  # [k, j, q, s, c]
        add(r_epi[:, None], np.full((nv, 1), self.it))
        if self.nS:  # t >= weighted 1-norm tracking cost of vertex k
            add(r_epi[:, None, None], isx)  # [k, j, c]
            add(r_aux, isx[..., None])  # s: [k, j, c, sign]
            add(r_aux, ix[:, :, :2, None])  # x~: [k, j, c, sign]
        else:  # t >= linearised excess of vertex k's cost over the average, all vertices
            add(r_epi[:, None, None, None], ix[None, :, :, :2])  # [k, m, j, c]
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        nnz = len(rows)
        tag = sp.coo_matrix((np.arange(1, nnz + 1, dtype=float), (rows, cols)),
                            shape=(self.m, self.n)).tocsc()
        if tag.nnz != nnz:  # pragma: no cover - a layout bug
            raise RuntimeError("duplicate entries in the QP sparsity pattern")
        self._perm = tag.data.astype(np.int64) - 1  # csc position -> entry index
        self._A_indices, self._A_indptr = tag.indices.copy(), tag.indptr.copy()
        if self.backend == "clarabel":
            # Clarabel: A z + s = b, s in {0}^meq x R_+^mineq; two-sided rows are split
            kind = np.empty(self.m, dtype=object)
            for name, (a, b) in self.rows.items():
                kind[a:b] = self._KINDS[name]
            eq = np.flatnonzero(kind == "eq")
            up = np.flatnonzero((kind == "two") | (kind == "up"))
            lo = np.flatnonzero((kind == "two") | (kind == "lo"))
            sel = np.concatenate([eq, up, lo])
            sign = np.concatenate([np.ones(len(eq) + len(up)), -np.ones(len(lo))])
            S = sp.csr_matrix((sign, (np.arange(len(sel)), sel)), shape=(len(sel), self.m))
            ctag = (S @ tag).tocsc()
            ctag.sort_indices()
            self._c_map = np.abs(ctag.data).astype(np.int64) - 1  # entry index per position
            self._c_sign = np.sign(ctag.data)
            self._c_indices, self._c_indptr = ctag.indices.copy(), ctag.indptr.copy()
            self._c_eq, self._c_up, self._c_lo = eq, up, lo
            self._c_shape = ctag.shape

    @property
    def shape(self) -> tuple[int, int]:
        """(variables, constraints) of the QP in the ``l <= A z <= u`` form."""
        return self.n, self.m

    # ---- data
    def _values(self, p: FollowerProblem):
        """Entry values (layout order), bounds ``l, u`` and linear cost ``q``."""
        N, nv, mS, mT, nq, ns = self.N, self.nv, self.mS, self.mT, self.nq, self.ns
        w = self.w
        vals = [np.ones(nv * N * NX),
                -np.broadcast_to(p.Phi[:, None], (nv, N - 1, NX, NX)).ravel(),
                -np.broadcast_to(p.G[:, None], (nv, N, NX, NU)).ravel(),
                np.ones(nv * N), np.ones(N * NU)]
        sH, sg = _pad_rows(p.safe_H, p.safe_g, mS, "safe polygon")
        vals.append(np.broadcast_to(sH[None], (nv, N, mS, 2)).ravel())
        tH, tg = _pad_rows(p.terminal_H[None], p.terminal_g[None], mT, "terminal polygon")
        vals.append(np.broadcast_to(tH, (nv, mT, 2)).ravel())
        nb = p.neighbors
        if len(nb) > nq:
            raise ValueError(f"{len(nb)} neighbours, the QP was built for at most {nq}")
        nrm = np.zeros((nq, N, 2))  # (4.53) linearised: n^T (p - p_hat_q) >= beta_min
        dq = np.zeros((nq, N, 2))
        pos = p.x_hat[1:, :2]
        if len(nb):
            nrm[: len(nb)] = p.separation_normals()[:, 1:]
            dq[: len(nb)] = pos[None] - nb[:, 1:]
        vals.append(np.broadcast_to(nrm.transpose(1, 0, 2)[None], (nv, N, nq, 2)).ravel())
        # ||p - p_hat_q|| <= beta_max: chords of the arc beyond the lower bound
        bmin = np.zeros((nq, N))
        bmax = np.full((nq, N), INF)
        bmin[: len(nb)], bmax[: len(nb)] = p.beta_bounds()
        upper_on = np.isfinite(bmax)  # (nq, N)
        ratio = np.where(upper_on, bmin / np.where(upper_on, bmax, 1.0), 1.0)
        phi = np.arccos(np.clip(ratio, 0.0, 1.0))  # (nq, N)
        mid = -phi[..., None] + (2 * np.arange(ns) + 1) * phi[..., None] / ns  # (nq, N, ns)
        off_u = np.where(upper_on, np.where(upper_on, bmax, 0.0) * np.cos(phi / ns), 0.0)
        c, s = np.cos(mid), np.sin(mid)
        n0, n1 = nrm[..., 0][..., None], nrm[..., 1][..., None]  # (nq, N, 1)
        aU = np.stack([c * n0 - s * n1, s * n0 + c * n1], axis=-1)
        aU = np.where(upper_on[..., None, None], aU, 0.0)  # (nq, N, ns, 2)
        nU = self.nqU
        if upper_on[nU:].any():
            raise ValueError(f"an upper separation bound on neighbour slot >= {nU}: the QP was "
                             f"built with n_upper={nU} (put those neighbours first)")
        vals.append(np.broadcast_to(aU[:nU].transpose(1, 0, 2, 3)[None],
                                    (nv, N, nU, ns, 2)).ravel())
        ref = np.vstack([p.reference[1:], p.terminal_target[None]])  # targets of j = 1..N
        e = pos - ref  # assumed-trajectory tracking errors (N, 2)
        vals.append(np.ones(nv))
        if self.nS:
            wj = np.full(N, w.track_l1)
            wj[-1] = w.terminal_l1
            vals += [np.broadcast_to(-wj[None, :, None], (nv, N, 2)).ravel(),
                     np.ones(nv * N * 4),
                     np.broadcast_to(np.array([-1.0, 1.0]), (nv, N, 2, 2)).ravel()]
        else:
            # excess_k = sum_j 2 w_j e_j . (p^k(j) - mean_m p^m(j)), coefficient of x~^m
            wq = np.full(N, w.track_quad)
            wq[-1] = w.terminal_quad
            g = 2 * wq[:, None] * e  # (N, 2)
            dkm = np.eye(nv) - 1.0 / nv
            vals.append((-dkm[:, :, None, None] * g[None, None]).ravel())
        entries = np.concatenate(vals)

        l = np.empty(self.m)
        u = np.empty(self.m)

        def put(name, lo, hi):
            a, b = self.rows[name]
            l[a:b] = np.ravel(lo)
            u[a:b] = np.ravel(hi)

        rhs = np.broadcast_to(p.defects()[None], (nv, N, NX)).copy()
        rhs[:, 0] += np.einsum("kab,b->ka", p.Phi, p.x_tilde0())
        put("dyn", rhs, rhs)
        th = p.x_hat[1:, 2]
        put("head", np.broadcast_to(p.theta_window[:, 0] - th, (nv, N)),
            np.broadcast_to(p.theta_window[:, 1] - th, (nv, N)))
        ulo, uhi = p.input_bounds()
        put("inp", ulo - p.u_hat, uhi - p.u_hat)
        sU = sg - np.einsum("jmc,jc->jm", sH, pos)
        put("safe", np.full((nv, N, mS), -INF), np.broadcast_to(sU[None], (nv, N, mS)))
        tU = tg[0] - tH[0] @ p.x_hat[-1, :2]
        put("term", np.full((nv, mT), -INF), np.broadcast_to(tU[None], (nv, mT)))
        lo_q = np.full((nq, N), -INF)
        lo_q[: len(nb)] = bmin[: len(nb)] - np.einsum("qjc,qjc->qj", nrm[: len(nb)],
                                                      dq[: len(nb)])
        lo_q[bmin <= 0.0] = -INF  # beta_min = 0: no lower bound for that pair / step
        put("sepL", np.broadcast_to(lo_q.T[None], (nv, N, nq)), np.full((nv, N, nq), INF))
        bU = off_u.T[:, :nU, None] - np.einsum("qjsc,qjc->jqs", aU[:nU], dq[:nU])
        bU = np.where(upper_on[:nU].T[:, :, None], bU, INF)
        put("sepU", np.full((nv, N, nU, ns), -INF), np.broadcast_to(bU[None], (nv, N, nU, ns)))
        put("epi", np.zeros(nv), np.full(nv, INF))
        if self.nS:
            lo_aux = np.stack([e, -e], axis=-1)  # [j, c, sign]: s - x~ >= e ; s + x~ >= -e
            put("aux", np.broadcast_to(lo_aux[None], (nv, N, 2, 2)),
                np.full((nv, N, 2, 2), INF))

        q = np.zeros(self.n)
        Ru = np.asarray(w.input, dtype=float)
        q[: self.nU] = (2 * Ru * p.u_hat).ravel()
        wq = np.full(N, w.track_quad)
        wq[-1] = w.terminal_quad
        qx = np.zeros((nv, N, NX))
        qx[:, :, :2] = (2 * wq[:, None] * e / nv)[None]
        q[self.nU: self.it] = qx.ravel()
        q[self.it] = w.epigraph
        return entries, l, u, q

    def _P(self) -> sp.csc_matrix:
        N, nv, w = self.N, self.nv, self.w
        d = np.zeros(self.n)
        d[: self.nU] = np.tile(2 * (np.asarray(w.input, float) + w.input_dev), N)
        wq = np.full(N, w.track_quad)
        wq[-1] = w.terminal_quad
        dx = np.zeros((nv, N, NX))
        dx[:, :, :2] = (2 * wq / nv)[None, :, None]
        d[self.nU: self.it] = dx.ravel()
        return sp.diags(d, format="csc")

    # ---- solve
    def solve(self, problem: FollowerProblem) -> FollowerSolution:
        """Solve the QP for ``problem`` (setup on the first call, in-place updates after).

        Returns
        -------
        FollowerSolution
            ``success`` is true only if the solver reports an optimal solution
            and :func:`check_solution` finds no violation above ``check_tol``.
        """
        t0 = time.perf_counter()
        p = problem
        if p.horizon != self.N or p.n_vertices != self.nv:
            raise ValueError(f"problem has N={p.horizon}, Gamma={p.n_vertices}; the QP was "
                             f"built for N={self.N}, Gamma={self.nv}")
        entries, l, u, q = self._values(p)
        if self.backend == "osqp":
            x, status, iters, ok = self._solve_osqp(entries, l, u, q)
        else:
            x, status, iters, ok = self._solve_clarabel(entries, l, u, q)
        if not ok or x is None or not np.all(np.isfinite(x)):
            return self._failure(status, t0, iters)
        inputs = p.u_hat + np.asarray(x[: self.nU]).reshape(self.N, NU)
        X = rollout_vertices(p, inputs)
        viol = check_solution(p, inputs, X)
        if viol > self.check_tol:
            return self._failure(f"{status} (constraint check failed: {viol:.2e})", t0, iters,
                                 viol)
        mean = X.mean(axis=0)
        cost = self._cost(p, inputs, X)
        return FollowerSolution(True, status, _ro(inputs[0]), _ro(mean[:, :2]), _ro(inputs),
                                cost, time.perf_counter() - t0, _ro(mean), _ro(X), iters, viol)

    def _solve_osqp(self, entries, l, u, q):
        Ax = entries[self._perm]
        if self._solver is None:
            A = sp.csc_matrix((Ax, self._A_indices, self._A_indptr), shape=(self.m, self.n))
            import osqp  # comparison backend only: imported when chosen

            self._solver = osqp.OSQP()
            self._solver.setup(P=self._P(), q=q, A=A, l=l, u=u, **self.settings)
        else:
            self._solver.update(q=q, l=l, u=u, Ax=Ax)
        res = self._solver.solve(raise_error=False)
        status = str(res.info.status)
        return res.x, status, int(res.info.iter), status == "solved"

    def _solve_clarabel(self, entries, l, u, q):
        Ax = self._c_sign * entries[self._c_map]
        big = 1e4  # a row whose bound is infinite is inactive: give it a large finite slack
        b = np.concatenate([l[self._c_eq], u[self._c_up], -l[self._c_lo]])
        b = np.where(np.isfinite(b), b, big)
        if self._solver is None:
            A = sp.csc_matrix((Ax, self._c_indices, self._c_indptr), shape=self._c_shape)
            st = clarabel.DefaultSettings()
            for k, v in self.settings.items():
                setattr(st, k, v)
            cones = [clarabel.ZeroConeT(len(self._c_eq)),
                     clarabel.NonnegativeConeT(len(self._c_up) + len(self._c_lo))]
            self._solver = clarabel.DefaultSolver(sp.triu(self._P()).tocsc(), q, A, b, cones, st)
        else:
            self._solver.update(q=q, A=Ax, b=b)
        res = self._solver.solve()
        status = str(res.status)
        # an inaccurate stop is accepted only through the independent constraint check
        # of solve() (feasibility is proved there; optimality is then approximate)
        ok = status == "Solved" or (self.accept_inaccurate and status in self._INACCURATE)
        return np.asarray(res.x), status, int(res.iterations), ok

    def _failure(self, status, t0, iters, viol=float("nan")) -> FollowerSolution:
        N = self.N
        nan = np.full((N + 1, NX), np.nan)
        return FollowerSolution(False, status, _ro(np.full(NU, np.nan)), _ro(nan[:, :2]),
                                _ro(np.full((N, NU), np.nan)), float("nan"),
                                time.perf_counter() - t0, _ro(nan),
                                _ro(np.full((self.nv, N + 1, NX), np.nan)), iters, viol)

    def _cost(self, p: FollowerProblem, inputs, X) -> float:
        w = self.w
        ref = np.vstack([p.reference[1:], p.terminal_target[None]])
        err = X[:, 1:, :2] - ref[None]
        wj = np.full(self.N, w.track_l1)
        wj[-1] = w.terminal_l1
        wq = np.full(self.N, w.track_quad)
        wq[-1] = w.terminal_quad
        if self.nS:
            worst = np.einsum("j,kjc->k", wj, np.abs(err)).max()
        else:
            e_hat = p.x_hat[1:, :2] - ref
            spread = X[:, 1:, :2] - X[:, 1:, :2].mean(axis=0)
            worst = max(0.0, np.einsum("j,jc,kjc->k", 2 * wq, e_hat, spread).max())
        quad = np.einsum("j,kjc->", wq, err**2) / self.nv
        du = inputs - p.u_hat
        uin = float(np.sum(np.asarray(w.input) * inputs**2)) + w.input_dev * float(np.sum(du**2))
        return float(uin + w.epigraph * worst + quad)


def _pad_rows(H: np.ndarray, g: np.ndarray, m: int, what: str):
    """Pad (N, r, 2)/(N, r) polygon rows to ``m`` rows with inactive ones (H = 0, g = inf)."""
    Nn, r = g.shape
    if r > m:
        raise ValueError(f"{what} has {r} rows, the QP was built for at most {m}")
    Hp = np.zeros((Nn, m, 2))
    gp = np.full((Nn, m), INF)
    fin = np.isfinite(g)
    Hp[:, :r] = np.where(fin[..., None], H, 0.0)
    gp[:, :r] = np.where(fin, g, INF)
    return Hp, gp
