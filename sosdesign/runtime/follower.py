"""Follower agents of DMPC-Swarm (thesis 4.4, 4.5; SPEC sections 9-11).

One :class:`FollowerAgent` per robot of a follower swarm ``SW_j`` (``j >= 2``).
Each sampling step, :meth:`FollowerAgent.step` reads the agent's mailbox (the
:class:`~sosdesign.runtime.comms.Network`), plans, solves its MPC QP and
returns the input to apply and the packets to send.  Followers are blind: the
only obstacle information they ever use is the chain of obstacle-free convex
sets that comes down the platoon inside the hyper-ball packets
(:mod:`sosdesign.runtime.follower_chain`).

Per step (agent ``i`` of ``SW_j``)
----------------------------------
1. **Mailbox.** Father-swarm ball packets ``B(c_{j-1}, m_{j-1})`` (with their
   chain links) extend the agent's *trail* of father balls and its chain of
   sets; trajectory packets give the neighbours' assumed trajectories (4.54),
   those of every ancestor swarm (relayed down the chain) and those of the
   child swarm (adjacent swarms see each other).
2. **Trail / update logic.** ``reached`` = the newest trail ball the swarm's
   centroid has come within the ball's radius of; when it advances the swarm
   *has got to where its father was* and the agent sends its own ball
   ``B(c_j, m_j)`` (its swarm's centroid, with the chain up to the set that
   holds it) to ``SW_{j+1}``.  The goal ``G_j`` is the first trail ball at
   least ``lookahead`` beyond the swarm (the father's ball of (4.13) followed
   along the father's path rather than straight across an obstacle).
3. **Path planner.** The swarm kinematics (4.13) with ``G_j`` and the swarm's
   own radius ``m_j`` from the known swarm positions, sampled at ``N_j`` steps
   over ``max(t_bar_j(t), N_j Ts)`` (4.15), (4.21).  When the goal lies beyond
   the set the plan ends in, the agent aims at the *gate* of its chain (the
   point of ``S_a ∩ S_{a+1}`` closest to the goal) instead.  The targets are
   slid off the other agents' linearised discs (a pressed agent turns to the
   tangent and slides round).
4. **Embedding.** The nominal is the shifted plan with an in-place turn towards
   the target where it is slow; the PLDI window covers its headings and speeds
   plus margins (and the bearing to the target), width at most
   ``window_max`` (6 vertices,
   :func:`~sosdesign.runtime.follower_qp.unicycle_window_vertices`; a speed
   window of one sign).
5. **MPC** (:class:`~sosdesign.runtime.follower_condensed.CondensedFollowerQP`
   by default), on every PLDI vertex's prediction: input limits; heading and
   speed windows; positions in the assigned chain set tightened by
   ``margin`` (a step where the assignment moves to the next set lies in
   both: the overlap rule); a consistency box ``|p(t+k|t) - p(t+k|t-1)|_inf
   <= drift`` on the first ``drift_rows`` steps (so a stale packet stays
   informative); separation from same-swarm neighbours (``>= beta_min``,
   cohesion ``<= beta_max`` when near it), ancestors (``>=
   cross_separation``) and children (the bare safety bound: the father has
   priority), each inflated by the sender's stated uncertainty and the
   packet's age, with a ratchet that never asks more than the shifted plan
   keeps; terminal position in the intersection of the two latest father balls
   (4.52) only when the assumed trajectory already ends there (a hard terminal
   set with a moving father ball can deadlock).  Retried without the terminal
   set, then without the consistency box (``qp-recovery``: the plan still
   keeps every other agent's announced bound).
6. **Assumed trajectory** (4.54): the Euler rollout of the optimal inputs
   from the measured state, then shift and append the terminal feedback
   ``K_j = 0`` (stop: the stopped unicycle is its own invariant set, so the
   shifted plan stays feasible).  Sent to the neighbours and both ways along
   the chain.
7. **Fallback and safety filter.** If every QP fails, the agent follows its
   shifted assumed trajectory (``fallback``).  The first input, whatever its
   origin, is checked on the exact arc: in the set(s), and clear of every
   other agent's disc at the next step; otherwise the agent slows or stops
   (backs off only from the leader, which does not plan around followers)
   (``emergency``).

Final phase: once the father's trail ends in a *final* ball (the leader is
parked at the target), the swarms take slots on rings about the parked leader
(:func:`final_layout`: on the free arc of the final set, the first swarm on the
far side, paths in angular order so they do not cross), with per-level radii
clear of the leader's bound.

numpy/scipy (+ Clarabel for the stacked QP) only; never cvxpy, sympy or the offline layer.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from sosdesign.models.unicycle_step import unicycle_zoh_step

from .comms import BallPacket, Network, TrajectoryPacket
from .cp_polygon import ConvexPolygon, ball_intersection_polygon
from .follower_chain import (
    ChainLink,
    SafeSetChain,
    initial_safe_set,
    polygon_rows,
)
from .follower_condensed import CondensedFollowerQP
from .follower_qp import (
    FollowerProblem,
    FollowerQP,
    FollowerWeights,
    unicycle_euler,
    unicycle_window_vertices,
)
from .swarm import entry_time_bound, horizon_steps, swarm_velocity

__all__ = [
    "FollowerAgent",
    "FollowerConfig",
    "FollowerOutput",
    "SwarmPlan",
    "TeamPlan",
    "final_layout",
    "final_slot_angles",
    "plan_team",
    "rk4_reference",
]


# --------------------------------------------------------------------------- configuration


@dataclass(frozen=True)
class FollowerConfig:
    """Knobs of the follower runtime (defaults are the ones the reports use).

    Attributes
    ----------
    horizon : int or None
        Override ``N_j`` for every swarm (default: (4.21) clamped to
        ``[horizon_min, horizon_max]``).
    margin : float
        Tightening (m) of the chain sets for the predictions; covers the
        one-step arc-vs-Euler error (<= ``v_max Ts |omega| Ts / 2`` = 0.8 mm)
        and the command quantisation (~1.2 mm).
    model_error : float
        One-step bound (m) on ``||actual - announced||`` stated in the
        trajectory packets (``radius``).
    drift, drift_rows
        Consistency box half-width (m) and the number of first steps it binds.
    cross_separation : float
        Least planned distance (m) to agents of ancestor swarms (before
        inflation); the same-swarm bound is the scenario's ``beta_min``.
    beta_max_slack : float
        ``beta_max`` is relaxed to the assumed distance plus this slack when
        the assumed trajectories are already further apart (it shapes the
        swarm; it is not a safety constraint).
    window_max, heading_margin, speed_margin
        PLDI window: total heading width (rad), margin about the assumed
        headings (rad) and about the assumed speeds (m/s).
    lookahead : float
        Distance (m) along the father's trail of the goal ball.
    ball_slack : float
        Slack (m) on "the swarm lies in the ball".
    n_set_rows, max_neighbors
        QP sizes: half-planes kept per step (the closest ones; a solution is
        re-checked against all of them) and neighbour slots.
    terminal_ball : bool
        Use (4.52) when the assumed trajectory already ends in it.
    backend : str
        ``"condensed"`` (default: :class:`~sosdesign.runtime.follower_condensed.CondensedFollowerQP`,
        input deviations only, dense interior point), or ``"clarabel"`` /
        ``"osqp"`` for the stacked :class:`~sosdesign.runtime.follower_qp.FollowerQP`.
    reverse : bool
        Allow ``v < 0``.
    noise_margin : float
        Extra tightening and separation (m) for noisy position measurements.
    """

    horizon: int | None = None
    horizon_min: int = 8
    horizon_max: int = 13
    margin: float = 0.003
    model_error: float = 0.002
    drift: float = 0.002
    drift_rows: int = 6
    cross_separation: float = 0.06
    beta_max_slack: float = 0.02
    window_max: float = 1.2
    heading_margin: float = 0.15
    speed_margin: float = 0.01
    lookahead: float = 0.10
    ball_slack: float = 0.01
    n_set_rows: int = 8
    max_neighbors: int = 5
    terminal_ball: bool = True
    reverse: bool = True
    noise_margin: float = 0.0
    chain_window: int = 12
    weights: FollowerWeights = field(default_factory=FollowerWeights)
    backend: str = "condensed"


# --------------------------------------------------------------------------- team plan


@dataclass(frozen=True)
class SwarmPlan:
    """Offline initialisation of one follower swarm ``SW_j`` (section 4.5).

    Attributes
    ----------
    level : int
        ``j``.
    agents : tuple of str
    radius : float
        ``m_j`` (4.40): nested, non-increasing along the chain.
    fit_radius : float
        Radius about the centroid of the swarm's equilibrium formation with
        ``m_j`` (so a ball of this radius can hold the swarm).
    spacing : float
        Least inter-agent distance of that equilibrium.
    t_bar0 : float
        Switching time ``t_bar_j(0)`` (4.21) towards the father's initial
        centroid.
    horizon : int
        ``N_j``.
    """

    level: int
    agents: tuple[str, ...]
    radius: float
    fit_radius: float
    spacing: float
    t_bar0: float
    horizon: int


@dataclass(frozen=True)
class TeamPlan:
    """All follower swarms' :class:`SwarmPlan` plus the team layout.

    Attributes
    ----------
    swarms : dict level -> SwarmPlan
    level_of : dict name -> level
    names_by_level : dict level -> names (scenario order)
    ring_radius : float
        Largest radius of the final rings about the target.
    ring_radii : dict level -> float
        Final ring radius of each follower swarm (nested: a deeper swarm hears
        the parked leader later, through relays, so it keeps further away).
    slot_angles : dict level -> tuple of float
        Final-ring slot angles of each follower swarm on a free circle,
        relative to the approach direction (ascending); see
        :func:`final_layout` for the layout in a set with blocked arcs.
    spacing : float
        Least distance between final slots.
    """

    swarms: dict[int, SwarmPlan]
    level_of: dict[str, int]
    names_by_level: dict[int, tuple[str, ...]]
    ring_radius: float = 0.08
    slot_angles: dict = field(default_factory=dict)
    ring_radii: dict = field(default_factory=dict)
    spacing: float = 0.07

    def swarm_of(self, name: str) -> SwarmPlan | None:
        return self.swarms.get(self.level_of[name])


def final_slot_angles(sizes: dict[int, int]) -> dict[int, tuple[float, ...]]:
    """Final ring slots per follower swarm, as angles relative to the approach direction.

    ``n`` followers in all get ``n`` equally spaced slots on a ring about the
    target (the leader sits at its centre).  The slots farthest from the
    approach direction go to ``SW_2`` (it arrives first and must not block the
    way of the later swarms), the next ones to ``SW_3``, and so on; within a
    swarm the agents take the slots in the angular order they arrive in (see
    :meth:`FollowerAgent._final_reference`), so their paths do not cross.
    """
    n = sum(sizes.values())
    if n == 0:
        return {}
    ang = [math.remainder(math.pi + 2 * math.pi * k / n, 2 * math.pi) for k in range(n)]
    order = sorted(range(n), key=lambda k: (-abs(ang[k]), -ang[k]))
    out, pos = {}, 0
    for lv in sorted(sizes):
        pick = order[pos: pos + sizes[lv]]
        pos += sizes[lv]
        out[lv] = tuple(sorted(ang[k] for k in pick))
    return out


def _equilibrium(l: int, m: float, eps: float, seed: int = 0) -> np.ndarray:
    """Settled formation (4.16) of ``l`` agents with radius ``m`` about the origin."""
    if l == 1:
        return np.zeros((1, 2))
    rng = np.random.default_rng(seed)
    a = 2 * np.pi * np.arange(l) / l + rng.normal(0, 0.05, l)
    Z = 2 * m * np.column_stack([np.cos(a), np.sin(a)])
    h = 0.05
    for _ in range(4000):
        dz = swarm_velocity(Z, np.zeros(2), m, eps)
        Z = Z + h * dz
        if np.max(np.abs(dz)) < 1e-9:
            break
    return Z - Z.mean(axis=0)


def _formation(l: int, m: float, eps: float) -> tuple[float, float]:
    """(least spacing, radius about the centroid) of the settled formation."""
    Z = _equilibrium(l, m, eps)
    if l == 1:
        return math.inf, 0.0
    D = np.linalg.norm(Z[:, None] - Z[None], axis=2)
    return float(D[np.triu_indices(l, 1)].min()), float(np.linalg.norm(Z, axis=1).max())


def plan_team(scenario, config: FollowerConfig | None = None,
              spacing_margin: float = 0.012) -> TeamPlan:
    """Offline initialisation of DMPC-Swarm (section 4.5) for the follower swarms.

    Radii (4.40): the swarm kinematics (4.13) settle ``l`` agents with radius
    ``m`` into a formation whose least spacing is about ``m - eps`` for
    ``l = 2, 3`` (and ``0.85 m`` for a square); ``m_needed(l)`` is the
    smallest ``m`` whose settled formation keeps ``beta_min +
    spacing_margin`` (so the reference itself respects the neighbour bound of
    (4.53) with room for the inflation), and ``m_j = max_{k >= j}
    m_needed(l_k)`` makes the balls nested, ``m_r <= ... <= m_2`` (4.40).
    Bodies: ``beta_min`` exceeds the body diameter, so the spacing keeps the
    bodies apart.  ``t_bar_j(0)`` is (4.21) towards the father's initial
    centroid (the leader's position for ``SW_2``); ``N_j`` splits it into
    ``Ts`` steps (:func:`~sosdesign.runtime.swarm.horizon_steps`), clamped to
    ``[horizon_min, horizon_max]`` (short horizons of far-apart or tight
    swarms would plan too little ahead for the chain gates).
    """
    cfg = config or FollowerConfig()
    sw = scenario.swarms()
    level_of = {a.name: a.swarm for a in scenario.agents}
    names = {j + 1: tuple(a.name for a in s) for j, s in enumerate(sw)}
    need: dict[int, float] = {}
    target = scenario.beta_min + spacing_margin
    for j in range(2, len(sw) + 1):
        l = len(sw[j - 1])
        if l == 1:
            need[j] = max(2 * scenario.epsilon, target * 0.5)
            continue
        m = target + scenario.epsilon
        for _ in range(6):  # spacing ~ linear in m: fixed-point correction
            sp, _ = _formation(l, m, scenario.epsilon)
            m *= target / sp
        need[j] = m
    plans = {}
    for j in range(2, len(sw) + 1):
        m = max(need[k] for k in range(j, len(sw) + 1))  # nested (4.40)
        l = len(sw[j - 1])
        sp, fit = _formation(l, m, scenario.epsilon)
        father = np.array([a.position for a in sw[j - 2]])
        z0 = np.array([a.position for a in sw[j - 1]])
        t_bar = float(np.max(entry_time_bound(z0, father.mean(axis=0), m, l)))
        if cfg.horizon is not None:
            N = int(cfg.horizon)
        else:
            N = min(max(horizon_steps(t_bar, scenario.sampling_time), cfg.horizon_min),
                    cfg.horizon_max)
        plans[j] = SwarmPlan(j, names[j], m, fit, sp, t_bar, N)
    # final rings: clear of the parked leader's (reach-based) bound for the age its
    # packets have at each level (one more step per relay), and wide enough for every
    # follower at the planned spacing
    sizes = {j: len(sw[j - 1]) for j in range(2, len(sw) + 1)}
    n_f = sum(sizes.values())
    spacing = max(scenario.beta_min, cfg.cross_separation) + 0.01
    r_min = spacing / (2 * math.sin(math.pi / n_f)) if n_f > 1 else 0.0
    d_max = scenario.comms.delay_steps[1]
    radii = {}
    for j in sizes:
        age = (j - 1) * (1 + d_max)  # the leader's packets reach SW_j through j - 2 relays
        radii[j] = max(r_min, 2 * scenario.body_radius + FollowerAgent.SEP_MARGIN
                       + 2 * cfg.model_error + scenario.v_max * scenario.sampling_time
                       * age + 0.003)
    r_ring = max(radii.values(), default=0.08)
    return TeamPlan(plans, level_of, names, r_ring, final_slot_angles(sizes), radii, spacing)


def in_arc(psi: float, arc: tuple[float, float]) -> float:
    """The angle ``psi + 2 pi k`` in (or nearest to) the unwrapped arc ``(a, b)``."""
    a, b = arc
    best, dbest = psi, math.inf
    for k in (-1, 0, 1, 2):
        c = float(_wrap(psi)) + 2 * math.pi * k
        d = 0.0 if a <= c <= b else min(abs(c - a), abs(c - b))
        if d < dbest - 1e-12:
            best, dbest = c, d
    return best


def ring_start_angle(psi: float, goal: float, arc: tuple[float, float]) -> float:
    """Where an agent at bearing ``psi`` starts its polar path to the slot at ``goal``.

    Both in the approach frame.  On a partly blocked ring the path stays in the
    free arc (``in_arc``: it never crosses the blocked part).  On a free circle
    the start is taken on the slot's side of the cut, i.e. the short way round:
    an agent pushed past the far side (where the first swarm's slots are) comes
    back instead of going round again (measured: in ``ten_robots`` one agent
    circled the target for 200 s and ended 0.32 m out).
    """
    if arc[1] - arc[0] >= 2 * math.pi - 1e-9:
        return goal + math.remainder(psi - goal, 2 * math.pi)
    return in_arc(psi, arc)


def final_layout(team: TeamPlan, centre, alpha: float, free_set, margin: float
                 ) -> tuple[dict[int, tuple[float, ...]], tuple[float, float]]:
    """Final slots (angles relative to ``alpha``) per swarm, on the free arcs of the rings.

    The ring points (every 1 degree, at each swarm's radius) that are not
    inside ``free_set`` shrunk by ``margin`` are *blocked*; the slots are laid
    out evenly on the free arc that contains the approach direction
    (``psi = 0``, where the followers come from), so no agent has to pass a
    blocked arc, farthest slots (in ``|psi|``) to ``SW_2``, then ``SW_3``, ...
    Without blocked arcs this is :func:`final_slot_angles`.  Every agent
    computes the same layout from the same data (the final ball's centre and
    approach, the final set of the chain).

    Returns ``(slots, (a, b))`` with ``(a, b)`` the free arc (unwrapped, ``a <= 0
    <= b``; ``(-pi, pi)`` on a free circle).
    """
    T = np.asarray(centre, dtype=float)
    sizes = {j: len(team.names_by_level[j]) for j in team.swarms}
    n = sum(sizes.values())
    psi = np.deg2rad(np.arange(-180, 180, 1.0))
    H, g = free_set.H, free_set.g - margin
    ok = np.ones_like(psi, dtype=bool)
    for R in set(team.ring_radii.values()) or {team.ring_radius}:
        pts = T[None] + R * np.column_stack([np.cos(alpha + psi), np.sin(alpha + psi)])
        ok &= np.all(pts @ H.T <= g, axis=1)
    if ok.all() or n == 0:
        return final_slot_angles(sizes), (-math.pi, math.pi)
    i0 = int(np.argmin(np.abs(psi)))
    if not ok[i0]:
        return final_slot_angles(sizes), (-math.pi, math.pi)
    m = len(psi)
    lo = hi = i0
    while ok[(lo - 1) % m] and hi - lo < m - 1:
        lo -= 1
    while ok[(hi + 1) % m] and hi - lo < m - 1:
        hi += 1
    a, b = psi[0] + lo * (psi[1] - psi[0]), psi[0] + hi * (psi[1] - psi[0])  # unwrapped
    R = max(team.ring_radii.values(), default=team.ring_radius)
    pad = min(0.5 * (b - a) / max(n, 1), 0.5 * team.spacing / R)
    ang = np.linspace(a + pad, b - pad, n) if n > 1 else np.array([0.5 * (a + b)])
    order = sorted(range(n), key=lambda k: (-abs(ang[k]), -ang[k]))
    out, pos = {}, 0
    for lv in sorted(sizes):
        pick = order[pos: pos + sizes[lv]]
        pos += sizes[lv]
        out[lv] = tuple(sorted(float(ang[k]) for k in pick))
    return out, (float(a), float(b))


def rk4_reference(Z0, goal, m: float, eps: float, t_span: float, n_steps: int) -> np.ndarray:
    """Swarm kinematics (4.13) sampled at ``n_steps + 1`` instants over ``t_span`` (one RK4 step each).

    The path planner of section 4.4.2; the exact flow is smooth at the
    sampling interval used here (<= 0.6 s against a unit time constant).
    """
    z = np.array(Z0, dtype=float)
    out = np.empty((n_steps + 1,) + z.shape)
    out[0] = z
    h = t_span / n_steps
    g = np.asarray(goal, dtype=float)
    for s in range(1, n_steps + 1):
        k1 = swarm_velocity(z, g, m, eps)
        k2 = swarm_velocity(z + 0.5 * h * k1, g, m, eps)
        k3 = swarm_velocity(z + 0.5 * h * k2, g, m, eps)
        k4 = swarm_velocity(z + h * k3, g, m, eps)
        z = z + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        out[s] = z
    return out


# --------------------------------------------------------------------------- agent


@dataclass
class FollowerOutput:
    """What :meth:`FollowerAgent.step` returns.

    Attributes
    ----------
    u : (2,) array
        Input ``(v, omega)`` to apply over the next ``Ts``.
    packets : list of (packet, receivers)
        To send at this step.
    status : str
        ``"idle"`` (no father ball yet), ``"qp"``, ``"qp-noterminal"``,
        ``"fallback"``, ``"emergency"``.
    plan : (N + 1, 3) array
        The announced trajectory (Euler rollout of the planned inputs).
    vertex_positions : (Gamma, N + 1, 2) array or None
        Every PLDI vertex's predicted positions (QP steps only).
    set_ids : (N + 1,) int array
        Chain set assigned to each plan step (row 0: the current set).
    step_polygons : list of ConvexPolygon-like (H, g) per step 1..N
        The (untightened) constraint sets of the plan steps.
    mode : str
        ``"wait"``, ``"trail"``, ``"gate"``, ``"final"``.
    goal : (2,) array or None
    qp_time : float
        Seconds spent in QP solves.
    """

    u: np.ndarray
    packets: list
    status: str
    plan: np.ndarray
    vertex_positions: np.ndarray | None
    set_ids: np.ndarray
    step_sets: list
    mode: str
    goal: np.ndarray | None
    qp_time: float = 0.0
    info: dict = field(default_factory=dict)


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def _project(H, g, p, iters: int = 30) -> np.ndarray:
    """A point of ``{y : H y <= g}`` near ``p`` (cyclic projections on the violated rows).

    Exact when ``p`` is inside or one row is violated; otherwise a point of the
    set close to ``p`` (a cost target, not a constraint).  Returns ``p`` moved
    as far as the iterations got if the set is empty.
    """
    y = np.array(p, dtype=float)
    for _ in range(iters):
        r = H @ y - g
        i = int(np.argmax(r))
        if r[i] <= 1e-12:
            break
        y = y - r[i] * H[i]  # unit normals
    return y


def _rollout(x0, u, Ts) -> np.ndarray:
    """Euler rollout (4.17) of the inputs ``u`` (N, 2) from ``x0``, vectorised: (N + 1, 3)."""
    u = np.asarray(u, dtype=float)
    xs = np.empty((len(u) + 1, 3))
    xs[0] = x0
    th = x0[2] + Ts * np.concatenate([[0.0], np.cumsum(u[:, 1])])
    xs[:, 2] = th
    step = Ts * u[:, 0]
    xs[1:, 0] = x0[0] + np.cumsum(step * np.cos(th[:-1]))
    xs[1:, 1] = x0[1] + np.cumsum(step * np.sin(th[:-1]))
    return xs


class FollowerAgent:
    """Agent ``Sigma_j^i`` of a follower swarm (see the module docstring).

    Planned separation to another agent ``q`` at step ``k``:
    ``max(beta, 2 r_body + SEP_MARGIN + u_q(k) + e)`` with ``beta = beta_min``
    (same swarm) or ``cross_separation`` (ancestor swarms), ``u_q(k)`` the
    bound on ``q``'s deviation from its announcement (its packet's
    ``radius``/``reach``/``drift`` and age) and ``e`` the agent's own one-step
    error.

    Parameters
    ----------
    name : str
    scenario : Scenario
    team : TeamPlan
        :func:`plan_team` of the scenario.
    config : FollowerConfig
    initial_set : ConvexPolygon, optional
        The agent's admissible initial set (default
        :func:`~sosdesign.runtime.follower_chain.initial_safe_set`).
    """

    SEP_MARGIN = 0.005
    N_TERMINAL = 12  # rows of the terminal polygon (two 6-gons intersected)
    MARGIN_FLOOR = 0.0015  # m: least tightening of the sets (one-step arc + quantisation error)

    def __init__(self, name: str, scenario, team: TeamPlan, config: FollowerConfig | None = None,
                 initial_set: ConvexPolygon | None = None):
        self.cfg = cfg = config or FollowerConfig()
        self.name = name
        self.sc = scenario
        self.team = team
        self.level = team.level_of[name]
        if self.level < 2:
            raise ValueError(f"{name} is the leader, not a follower")
        self.plan_j = team.swarms[self.level]
        self.N = self.plan_j.horizon
        self.Ts = scenario.sampling_time
        spec = next(a for a in scenario.agents if a.name == name)
        self.target = np.array(spec.target, dtype=float)
        self.neighbors = tuple(n for n in team.names_by_level[self.level] if n != name)
        self.ancestors = tuple(n for lv in range(1, self.level) for n in team.names_by_level[lv])
        self.children = team.names_by_level.get(self.level + 1, ())
        self.parents = team.names_by_level.get(self.level - 1, ()) if self.level > 2 else ()
        self.separation_warnings = 0
        self.father_level = self.level - 1
        self.father_radius_default = (team.swarms[self.level - 1].radius
                                      if self.level - 1 in team.swarms else self.plan_j.radius)
        self.initial_positions = {a.name: np.array(a.position) for a in scenario.agents}
        x0 = np.array(spec.pose, dtype=float)
        if initial_set is None:
            initial_set = initial_safe_set(x0, scenario.obstacles, scenario.vision_radius,
                                           scenario.body_radius, scenario.arena)
        self.chain = SafeSetChain(ChainLink(-1, initial_set))
        self.trail: list[BallPacket] = []
        self.reached = -1
        self.final = False
        self.slot: float | None = None
        self.slot_alpha = 0.0
        self.slot_arc = (-math.pi, math.pi)
        self.sent_ball_index = -1
        self.margin = cfg.margin + cfg.noise_margin
        # a measured position is off by up to noise_margin: the consistency box and the
        # announced bound grow by it
        self.drift = cfg.drift + cfg.noise_margin
        n_safe = cfg.n_set_rows + 4
        self.n_upper = min(len(self.neighbors), cfg.max_neighbors)
        if cfg.backend == "condensed":
            self.qp = CondensedFollowerQP(self.N, 6, cfg.weights)
        else:
            self.qp = FollowerQP(self.N, 6, n_safe, self.N_TERMINAL, cfg.max_neighbors,
                                 cfg.weights, backend=cfg.backend, accept_inaccurate=True,
                                 n_upper=self.n_upper)
        # plan state
        self.inputs = np.zeros((self.N, 2))
        self.assign: np.ndarray | None = None  # chain set ids per plan step
        self.announced: TrajectoryPacket | None = None
        self.counts: dict[str, int] = {}

    # ------------------------------------------------------------------ mailbox
    def _read_mail(self, t: int, net: Network):
        new_balls = []
        last = self.trail[-1].stamp if self.trail else -10**9
        for pkt in sorted(net.history(self.name, "ball", None, n=16), key=lambda p: p.stamp):
            if pkt.stamp > last:
                new_balls.append(pkt)
                last = pkt.stamp
        for pkt in new_balls:
            if pkt.chain:
                self.chain.merge(pkt.chain)
            self.trail.append(pkt)
        trajs = net.latest_by_sender(self.name, "trajectory")
        return trajs

    # ------------------------------------------------------------------ trail logic
    def _known_positions(self, t: int, x: np.ndarray, trajs: dict) -> np.ndarray:
        P = [x[:2]]
        for n in self.neighbors:
            pk = trajs.get(n)
            P.append(pk.at(t) if pk is not None else self.initial_positions[n])
        return np.array(P)

    def _update_trail(self, P: np.ndarray) -> tuple[np.ndarray | None, int | None, bool]:
        """Progress along the father's trail; return (goal, goal's set id, passed a ball).

        ``reached`` is the newest trail ball the swarm's centroid has come within
        ``max(radius, fit_radius)`` of (the swarm has got to where the father was);
        the goal is the first ball after it at least ``lookahead`` from the
        centroid (else the newest).  Passing a ball is when the swarm sends its own
        ball down the chain.
        """
        if not self.trail:
            return None, None, False
        cfg = self.cfg
        fit = self.plan_j.fit_radius + cfg.ball_slack
        cen = P.mean(axis=0)
        advanced = False
        for k in range(len(self.trail) - 1, self.reached, -1):
            b = self.trail[k]
            if b.final:
                continue
            if np.linalg.norm(cen - np.asarray(b.center)) <= max(b.radius, fit) + cfg.ball_slack:
                self.reached = k
                advanced = True
                break
        g = len(self.trail) - 1
        for k in range(self.reached + 1, len(self.trail)):
            if np.linalg.norm(np.asarray(self.trail[k].center) - cen) >= cfg.lookahead:
                g = k
                break
        fb = next((b for b in reversed(self.trail) if b.final), None)
        if fb is not None and (self.trail[g].final or np.linalg.norm(
                np.asarray(self.trail[g].center) - np.asarray(fb.center)) <= cfg.lookahead):
            # the goal is the final ball, or a father ball at the target (the father's
            # last balls sit where it is parked: the final ring takes over)
            self.final = True
        if self.final:
            finals = [b for b in self.trail if b.final]
            self.trail = finals[-2:]
            self.reached = -1
            fb = self.trail[-1]
            return np.asarray(fb.center), fb.set_id, advanced
        drop = self.reached - 2  # keep a few balls behind the reached one
        if drop > 0:
            del self.trail[:drop]
            self.reached -= drop
            g -= drop
            self.sent_ball_index -= drop
        b = self.trail[g]
        return np.asarray(b.center), b.set_id, advanced

    # ------------------------------------------------------------------ set assignment
    def _link(self, set_id: int) -> ChainLink:
        for ln in self.chain.links:
            if ln.id == set_id:
                return ln
        return self.chain.current

    def _next_link(self, set_id: int) -> ChainLink | None:
        links = self.chain.links
        for k, ln in enumerate(links):
            if ln.id == set_id:
                return links[k + 1] if k + 1 < len(links) else None
        return None

    def _inside(self, poly: ConvexPolygon, p, margin: float) -> bool:
        return bool(np.all(poly.H @ np.asarray(p)[:2] <= poly.g - margin))

    def _assign_sets(self, x: np.ndarray, x_hat: np.ndarray) -> np.ndarray:
        """Chain set of every plan step (the overlap rule), advancing the current set."""
        cur = self.chain.current.id
        A = np.empty(self.N + 1, dtype=int)
        old = self.assign
        if old is None:
            A[:] = cur
        else:
            A[:-1] = old[1:]
            A[-1] = old[-1]
        # the current set: the one of the previous plan's first step, if the actual
        # position is in the overlap (with the chain's order)
        if A[0] != cur:
            nxt = self._next_link(cur)
            if (nxt is not None and nxt.id == A[0]
                    and self._inside(self.chain.current.polygon, x, 0.0)
                    and self._inside(nxt.polygon, x, 0.0)):
                self.chain.advance(1)
                cur = nxt.id
            A[A < cur] = cur
            A[0] = cur
            # steps assigned beyond the next set of cur are clamped back
        ids = [ln.id for ln in self.chain.ahead]
        pos = {sid: k for k, sid in enumerate(ids)}
        Apos = np.array([pos.get(int(a), 0) for a in A])
        Apos[0] = 0
        for j in range(1, self.N + 1):
            Apos[j] = min(max(Apos[j], Apos[j - 1]), Apos[j - 1] + 1)
        m = self.margin
        # greedy earlier transitions where the assumed trajectory is in the overlap
        for j in range(1, self.N + 1):
            k = Apos[j]
            if k != Apos[j - 1] or k + 1 >= len(ids):
                continue
            S_k = self.chain.ahead[k].polygon
            S_n = self.chain.ahead[k + 1].polygon
            if not (self._inside(S_k, x_hat[j], m) and self._inside(S_n, x_hat[j], m)):
                continue
            later = [jj for jj in range(j + 1, self.N + 1) if Apos[jj] == k]
            if all(self._inside(S_n, x_hat[jj], m) for jj in later):
                Apos[j] = k + 1
                for jj in later:
                    Apos[jj] = k + 1
        return np.array([ids[k] for k in Apos]), Apos

    # ------------------------------------------------------------------ QP data
    def _step_rows(self, Apos: np.ndarray, x_hat: np.ndarray, x: np.ndarray,
                   t: int, x_shift: np.ndarray) -> tuple[np.ndarray, np.ndarray, list]:
        cfg, N = self.cfg, self.N
        nr = cfg.n_set_rows
        mS = nr + 4
        H = np.zeros((N, mS, 2))
        g = np.full((N, mS), np.inf)
        full = []
        ahead = self.chain.ahead
        dev0 = float(np.linalg.norm(x[:2] - x_hat[0, :2]))
        step_reach = self.Ts * self.sc.v_max * 2.3
        for j in range(1, N + 1):
            polys = [ahead[Apos[j]].polygon]
            if Apos[j] != Apos[j - 1]:
                polys.append(ahead[Apos[j - 1]].polygon)
            Hj, g0 = polygon_rows(polys, 0.0)
            full.append((Hj, g0))
            # tightening by margin, but not beyond what the shifted plan keeps (so the
            # fallback stays feasible), and never below MARGIN_FLOOR (the one-step
            # model error) unless the state itself is closer (a start near the edge)
            s0 = np.maximum(g0 - Hj @ x[:2], 0.0)
            s_shift = g0 - Hj @ x_shift[j, :2] - 1e-5
            floor = np.minimum(self.MARGIN_FLOOR, s0)
            gj = g0 - np.minimum(self.margin, np.maximum(floor, s_shift))
            slack = gj - Hj @ x_hat[j, :2]
            keep = np.flatnonzero(slack <= dev0 + step_reach * j + 0.01)
            keep = keep[np.argsort(slack[keep])][:nr]
            H[j - 1, : len(keep)] = Hj[keep]
            g[j - 1, : len(keep)] = gj[keep]
            full[-1] = (Hj, gj)
            # consistency box about the previously announced trajectory
            if self.announced is not None and j <= cfg.drift_rows:
                p = self.announced.at(t + j)
                r = self.drift
                H[j - 1, nr:] = [[1, 0], [-1, 0], [0, 1], [0, -1]]
                g[j - 1, nr:] = [p[0] + r, -p[0] + r, p[1] + r, -p[1] + r]
        return H, g, full

    def _neighbors(self, t: int, x: np.ndarray, x_hat: np.ndarray, trajs: dict,
                   x_shift: np.ndarray):
        cfg, N = self.cfg, self.N
        e = self.cfg.model_error + self.cfg.noise_margin
        rows = []
        horizon_reach = 2.5 * N * self.Ts * self.sc.v_max
        for n in self.neighbors + self.ancestors + self.children:
            pk = trajs.get(n)
            if pk is None:
                continue
            same = n in self.neighbors
            child = n in self.children
            base = self.sc.beta_min if same else cfg.cross_separation
            age = t - pk.stamp
            # the bound on q's position at the next step (what safety needs), used for
            # every step of the plan (a larger bound further ahead would make a resting
            # formation infeasible; the plan's later steps are re-planned anyway)
            if pk.reach == 0 and pk.drift > 0 and age > cfg.drift_rows:
                pos = np.repeat(pk.positions[0][None], N + 1, axis=0)
            else:
                pos = pk.window(t, N + 1)
            unc = self._bound_next(t, pk)[1]
            # sound bound for the next step, and the planned one (a ratchet: never more
            # than the shifted plan keeps, so a resting pair pressed together stays
            # feasible).  Children (the next swarm down) are kept at the bare safety
            # bound: the father has priority, the child keeps the margin.
            lo_safe = 2 * self.sc.body_radius + unc + e
            lo_plan = lo_safe + 0.001 if child else max(base, lo_safe + self.SEP_MARGIN)
            d_shift = np.linalg.norm(x_shift[:, :2] - pos, axis=1)
            lo = np.clip(d_shift, lo_safe - 1e-4, lo_plan)  # 0.1 mm of numerical room
            d0 = float(np.linalg.norm(pos[0] - x[:2]))
            if not same and d0 > lo.max() + horizon_reach:
                continue
            hi = np.full(N + 1, np.inf)
            if same and np.isfinite(self.sc.beta_max) and not self.final:
                # cohesion (4.53, upper bound): only where the assumed distance comes near
                # beta_max, and never tighter than the assumed distance plus a slack (it
                # shapes the swarm; it is not what keeps the robots apart).  The chords
                # of the linearised bound lie up to 1 - cos(phi / arcs) inside the
                # circle: the relaxation is scaled so the assumed position stays well
                # inside.  Off in the final phase (the ring shapes the swarm there).
                dist = np.linalg.norm(x_hat[:, :2] - pos, axis=1)
                near = dist > self.sc.beta_max - 2 * cfg.beta_max_slack
                hi = np.where(near, np.maximum(np.maximum(self.sc.beta_max,
                                                          1.15 * dist + cfg.beta_max_slack),
                                               lo + 0.02), np.inf)
            rows.append((d0 - lo[1], n, pos, lo, hi))
        # same-swarm neighbours first (they carry the upper bound), then the nearest others
        same = [r for r in rows if r[1] in self.neighbors]
        other = sorted((r for r in rows if r[1] not in self.neighbors), key=lambda r: r[0])
        rows = (same + other)[: cfg.max_neighbors]
        if not rows:
            return np.zeros((0, N + 1, 2)), 0.0, np.inf, []
        pos = np.array([r[2] for r in rows])
        lo = np.array([r[3] for r in rows])
        hi = np.array([r[4] for r in rows])
        return pos, lo, hi, [r[1] for r in rows]

    def _windows(self, x_hat: np.ndarray, u_hat: np.ndarray, target: np.ndarray):
        """PLDI window: assumed headings (plus the bearing to the target) and speeds, with margins."""
        cfg = self.cfg
        th = x_hat[:, 2]
        b = math.atan2(target[1] - x_hat[0, 1], target[0] - x_hat[0, 0])
        b = th[0] + _wrap(b - th[0])
        lo, hi = float(th.min()), float(th.max())
        room = cfg.window_max - (hi - lo) - 2 * cfg.heading_margin
        if room > 0:  # widen towards the bearing as far as the width allows
            if b > hi:
                hi = min(b, hi + room)
            elif b < lo:
                lo = max(b, lo - room)
        half = max(0.0, 0.5 * (cfg.window_max - (hi - lo)))
        mg = min(cfg.heading_margin, half) if half > 0 else 0.0
        tw = np.array([lo - mg, hi + mg])
        if tw[1] - tw[0] < 1e-3:
            tw = tw + np.array([-5e-4, 5e-4])
        # speed window of one sign (a window across v = 0 lets a turn on the spot move
        # the vertices' positions both ways): forward, or reverse when the assumed
        # plan reverses or is at rest with the target behind
        v = u_hat[:, 0]
        vm = self.sc.v_max
        if cfg.reverse and v.min() < -1e-6:
            sw = np.array([max(-vm, float(v.min()) - cfg.speed_margin), 0.0])
        else:
            sw = np.array([0.0, min(vm, max(float(v.max()), 0.0) + cfg.speed_margin)])
        if v.max() > 1e-6 and v.min() < -1e-6:  # pragma: no cover - plans keep one sign
            sw = np.array([max(-vm, float(v.min())), min(vm, float(v.max()))])
        return tw, sw

    # ------------------------------------------------------------------ step
    def step(self, t: int, x_meas, net: Network) -> FollowerOutput:
        """One sampling step at absolute step ``t`` from the measured state ``x_meas``."""
        N, Ts = self.N, self.Ts
        x = np.array(x_meas, dtype=float)
        trajs = self._read_mail(t, net)
        P = self._known_positions(t, x, trajs)
        goal, goal_set, advanced = self._update_trail(P)

        # assumed trajectory: shifted inputs, stop appended, rolled out from the measurement
        u_hat = np.vstack([self.inputs[1:], np.zeros((1, 2))])
        x_hat = _rollout(x, u_hat, Ts)
        ids, Apos = self._assign_sets(x, x_hat)
        u_shift, x_shift = u_hat, x_hat

        mode = "wait"
        status = "idle"
        vertex = None
        qp_time = 0.0
        info: dict = {}
        u_plan = u_shift
        if goal is not None:
            mode = "final" if self.final else "trail"
            if self.final and not self._beyond(goal_set, Apos, goal):
                ref, term = self._final_reference(x, P, goal, Apos)
            else:
                ref, term = self._reference(t, x, P, goal, goal_set, Apos)
            if ref is None:
                mode = "gate"
                ref, term = self._gate_reference(x, goal, Apos)
            # Embedding: the nominal (linearisation point) turns towards the target where
            # the assumed plan is slow (a turn on the spot leaves every position -- hence
            # every position constraint -- unchanged); linearised about a plan at rest
            # the QP would not see that turning first makes progress
            # targets slid off the other agents' linearised discs: pressed against a
            # neighbour the agent then turns towards the tangent (it slides round it)
            # instead of pushing into the bound
            nbs = self._neighbors(t, x, x_shift, trajs, x_shift)
            S_end = self.chain.ahead[Apos[-1]].polygon
            ref, term = self._slide(ref, term, nbs, x_shift, S_end)
            u_hat = self._nominal(x, u_shift, term)
            x_hat = _rollout(x, u_hat, Ts)
            prob_args = self._problem(t, x, x_hat, u_hat, Apos, ref, term, trajs, x_shift, nbs)
            sol = None
            # attempts: with the terminal set (when it applies), without it, and -- a
            # recovery -- without the consistency box (the plan then still keeps every
            # other agent's announced bound, so each pair stays safe from this side)
            attempts = [(True, True)] if prob_args["terminal_on"] else []
            attempts += [(False, True), (False, False)]
            for use_terminal, use_box in attempts:
                prob = self._make_problem(prob_args, use_terminal, use_box)
                s = self.qp.solve(prob)
                qp_time += s.solve_time
                if s.success and self._full_check(s, prob_args["full"]):
                    sol = s
                    status = ("qp" if use_terminal or not prob_args["terminal_on"] else
                              "qp-noterminal") if use_box else "qp-recovery"
                    break
            if sol is not None:
                # the solver meets the bounds to its tolerance (~1e-7): clip to be exact
                lim = np.array([self.sc.v_max, self.sc.omega_max])
                u_plan = np.clip(np.array(sol.inputs), -lim, lim)
                vertex = np.array(sol.vertex_states[:, :, :2])
            else:
                status = "fallback"
                u_plan = u_shift
            info["neighbors"] = prob_args["nb_names"]
        plan = _rollout(x, u_plan, Ts)
        u0 = u_plan[0].copy()
        safe, alt = self._first_step_safe(t, x, u0, Apos, trajs)
        if not safe:
            if status != "idle":
                status = "emergency"
            # stop (or the safest of stop / back off): the leader does not plan around
            # the followers, so a fallback driving into its reach is abandoned
            u0 = alt
            u_plan = np.zeros_like(u_plan)
            u_plan[0] = alt
            plan = _rollout(x, u_plan, Ts)
            ids = np.full(N + 1, self.chain.current.id)
            Apos = np.zeros(N + 1, dtype=int)
            vertex = None
        self.counts[status] = self.counts.get(status, 0) + 1
        self.inputs = u_plan
        self.assign = ids
        packets = self._packets(t, plan, P, trajs, advanced)
        ahead = self.chain.ahead
        step_sets = [ahead[Apos[j]].id if Apos[j] == Apos[j - 1]
                     else (ahead[Apos[j - 1]].id, ahead[Apos[j]].id) for j in range(1, N + 1)]
        return FollowerOutput(u0, packets, status, plan, vertex, ids.copy(), step_sets, mode,
                              None if goal is None else np.array(goal), qp_time, info)

    # ------------------------------------------------------------------ helpers of step
    def _reference(self, t, x, P, goal, goal_set, Apos):
        """Swarm-kinematics reference, or None when the agent must aim at a chain gate."""
        N = self.N
        ahead = self.chain.ahead
        end = Apos[-1]
        if self._beyond(goal_set, Apos, goal):
            return None, None
        m = self.plan_j.radius
        l = len(P)
        t_bar = float(np.max(entry_time_bound(P, goal, m, l)))
        span = max(t_bar, N * self.Ts)
        Z = rk4_reference(P, goal, m, self.sc.epsilon, span, N)
        ref = Z[:, 0]
        # keep the reference in the set the plan ends in (a goal in it, mostly)
        S = ahead[end].polygon
        term = _project(S.H, S.g - 2 * self.margin, ref[-1])
        return ref, term

    def _beyond(self, goal_set, Apos, goal=None) -> bool:
        """Whether the goal lies beyond the set the plan ends in (then: aim at the gate)."""
        if goal is not None and self._inside(self.chain.ahead[Apos[-1]].polygon, goal,
                                             2 * self.margin):
            return False
        if goal_set is None or goal_set < 0:
            return False
        b = self.chain.index_of_id(goal_set)
        b = 0 if b is None else min(b, len(self.chain.ahead) - 1)
        return b > Apos[-1]

    def _final_reference(self, x, P, centre, Apos):
        """Final phase: polar path about the target to this agent's slot on the ring.

        The slot is fixed when the agent enters the final phase: the swarm's
        slots (:func:`final_slot_angles`, relative to the approach direction
        carried by the final ball) are taken in the angular order of the
        swarm's agents about the target, so no two paths cross; a slot outside
        the set the plan ends in is pulled into it.
        """
        T = np.asarray(centre, dtype=float)
        if self.slot is None:
            fb = self.trail[-1]
            alpha = fb.approach
            if not math.isfinite(alpha):
                d = P.mean(axis=0) - T
                alpha = math.atan2(d[1], d[0])
            final = self._link(fb.set_id) if any(ln.id == fb.set_id
                                                  for ln in self.chain.links) else None
            if final is not None:
                layout, arc = final_layout(self.team, T, alpha, final.polygon, 3 * self.margin)
            else:
                layout, arc = self.team.slot_angles, (-math.pi, math.pi)
            self.slot_arc = arc
            slots = layout[self.level]
            rel = [self._in_arc(math.atan2(p[1] - T[1], p[0] - T[0]) - alpha) for p in P]
            rank = int(np.argsort(np.argsort(rel, kind="stable"), kind="stable")[0])
            self.slot_alpha = alpha
            self.slot = float(slots[min(rank, len(slots) - 1)])
        R = self.team.ring_radii.get(self.level, self.team.ring_radius)
        alpha = self.slot_alpha
        goal_psi = self.slot
        d = x[:2] - T
        rho0 = float(np.hypot(d[0], d[1]))
        if rho0 <= 1e-9:
            psi0 = goal_psi
        else:
            psi0 = ring_start_angle(math.atan2(d[1], d[0]) - alpha, goal_psi, self.slot_arc)
        S = self.chain.ahead[Apos[-1]].polygon
        slot_xy = T + R * np.array([math.cos(alpha + goal_psi), math.sin(alpha + goal_psi)])
        slot_xy = _project(S.H, S.g - 2 * self.margin, slot_xy)
        # path: radius and angle (in the approach frame, no wrap: paths do not cross
        # the far side) interpolated at the robot's speed
        dpsi = goal_psi - psi0
        L = abs(R - rho0) + max(rho0, R) * abs(dpsi) + 1e-9
        k = np.arange(self.N + 1)
        f = np.minimum(1.0, k * 0.9 * self.sc.v_max * self.Ts / L)
        rho = rho0 + f * (R - rho0)
        psi = psi0 + f * dpsi
        ref = T[None] + rho[:, None] * np.column_stack([np.cos(alpha + psi),
                                                        np.sin(alpha + psi)])
        ref[-1] = ref[-1] if f[-1] < 1.0 else slot_xy
        ref = np.array([_project(S.H, S.g - 2 * self.margin, p) for p in ref])
        return ref, ref[-1].copy()

    def _in_arc(self, psi: float) -> float:
        """The angle ``psi + 2 pi k`` in (or nearest to) the final layout's free arc."""
        return in_arc(psi, self.slot_arc)

    def _gate_reference(self, x, goal, Apos):
        ahead = self.chain.ahead
        end = Apos[-1]
        S_a = ahead[end].polygon
        S_n = ahead[min(end + 1, len(ahead) - 1)].polygon
        H, g = polygon_rows([S_a, S_n], 2 * self.margin)
        w = _project(H, g, goal)
        d = w - x[:2]
        L = float(np.linalg.norm(d))
        step = self.sc.v_max * self.Ts
        k = np.arange(self.N + 1)
        frac = np.minimum(1.0, k * step / max(L, 1e-9))
        ref = x[:2][None] + frac[:, None] * d[None]
        return ref, w

    def _problem(self, t, x, x_hat, u_hat, Apos, ref, term, trajs, x_shift, nbs=None):
        H, g, full = self._step_rows(Apos, x_hat, x, t, x_shift)
        nb, lo, hi, names = nbs if nbs is not None else \
            self._neighbors(t, x, x_hat, trajs, x_shift)
        tw, sw = self._windows(x_hat, u_hat, term)
        Phi, G = unicycle_window_vertices(tw, sw, self.Ts)
        # terminal (4.52): intersection of the two latest father balls, if already reached
        nT = self.N_TERMINAL
        tH = np.zeros((nT, 2))
        tg = np.full(nT, np.inf)
        terminal_on = False
        if self.cfg.terminal_ball and not self.final and len(self.trail) >= 2:
            b1, b0 = self.trail[-1], self.trail[-2]
            pN = x_hat[-1, :2]
            inside = (np.hypot(*(pN - np.asarray(b1.center))) < 0.9 * b1.radius
                      and np.hypot(*(pN - np.asarray(b0.center))) < 0.9 * b0.radius)
            if inside:
                try:
                    poly = ball_intersection_polygon(b1.center, b1.radius, b0.center,
                                                     b0.radius, nT // 2)
                    if poly.contains(pN) and poly.n_edges <= nT:
                        tH[: poly.n_edges], tg[: poly.n_edges] = poly.H, poly.g
                        terminal_on = True
                except ValueError:
                    pass
        return dict(x0=x, x_hat=x_hat, u_hat=u_hat, Phi=Phi, G=G, reference=ref[:-1],
                    terminal_target=term, safe_H=H, safe_g=g, tH=tH, tg=tg, neighbors=nb,
                    theta_window=tw, speed_window=sw, beta_min=lo, beta_max=hi,
                    terminal_on=terminal_on, full=full, nb_names=names)

    def _slide(self, ref, term, nbs, x_shift, S_end, extra: float = 0.002):
        """Project the reference points onto ``n_q . (p - q) >= lo_q`` of every other agent.

        The normals are those of the linearised separation (from ``q``'s
        announced position to this agent's shifted plan at the same step); the
        points stay in the set the plan ends in (shrunk by twice the margin).
        """
        pos, lo, _, names = nbs
        if not names:
            return ref, term
        lo = np.atleast_2d(lo)
        d = x_shift[None, :, :2] - pos  # (q, N+1, 2)
        nrm = d / np.maximum(np.linalg.norm(d, axis=2, keepdims=True), 1e-12)
        out = np.array(ref, dtype=float)
        gS = S_end.g - 2 * self.margin

        off = np.einsum("qjc,qjc->qj", nrm, pos) + lo + extra  # n . p >= off

        def proj(j, p):
            if np.all(nrm[:, j] @ p >= off[:, j]) and np.all(S_end.H @ p <= gS):
                return p
            H = np.vstack([-nrm[:, j], S_end.H])
            g = np.concatenate([-off[:, j], gS])
            return _project(H, g, p)

        for j in range(1, len(out)):
            out[j] = proj(j, out[j])
        return out, proj(len(out) - 1, term)

    def _nominal(self, x, u_shift, target) -> np.ndarray:
        """Shifted inputs with an in-place turn towards ``target`` at the slow steps."""
        cfg, Ts = self.cfg, self.Ts
        u = np.array(u_shift, dtype=float)
        slow = 0.25 * self.sc.v_max
        wmax = 0.8 * self.sc.omega_max
        budget = cfg.window_max - 2 * cfg.heading_margin - 0.1
        xs = np.array(x, dtype=float)
        th0 = lo = hi = float(xs[2])
        for j in range(self.N):
            d = np.asarray(target, float) - xs[:2]
            if np.hypot(d[0], d[1]) > 0.01 and abs(u[j, 0]) <= slow:
                err = _wrap(math.atan2(d[1], d[0]) - xs[2])
                w = float(np.clip(err / Ts, -wmax, wmax)) if abs(err) > 0.05 else 0.0
                nxt = xs[2] + Ts * w
                if max(hi, nxt) - min(lo, nxt) > budget:
                    w = 0.0
                u[j, 1] = w
            xs = unicycle_euler(xs, u[j], Ts)
            lo, hi = min(lo, float(xs[2])), max(hi, float(xs[2]))
        del th0
        return u

    def _make_problem(self, a, use_terminal: bool, use_box: bool = True) -> FollowerProblem:
        tg = a["tg"] if use_terminal else np.full_like(a["tg"], np.inf)
        safe_g = a["safe_g"]
        if not use_box:  # drop the consistency-box rows (the last four per step)
            safe_g = safe_g.copy()
            safe_g[:, self.cfg.n_set_rows:] = np.inf
        return FollowerProblem(
            x0=a["x0"], x_hat=a["x_hat"], u_hat=a["u_hat"], Phi=a["Phi"], G=a["G"],
            reference=a["reference"], terminal_target=a["terminal_target"], safe_H=a["safe_H"],
            safe_g=safe_g, terminal_H=a["tH"], terminal_g=tg, neighbors=a["neighbors"],
            theta_window=a["theta_window"], speed_window=a["speed_window"],
            v_max=self.sc.v_max, omega_max=self.sc.omega_max, beta_min=a["beta_min"],
            beta_max=a["beta_max"], Ts=self.Ts)

    def _full_check(self, sol, full) -> bool:
        """Every vertex prediction inside *all* half-planes of its step's sets (tightened)."""
        X = sol.vertex_states[:, 1:, :2]
        for j, (H, g) in enumerate(full):
            if np.any(X[:, j] @ H.T > g + 1e-6):
                return False
        return True

    def _first_step_safe(self, t, x, u0, Apos, trajs) -> tuple[bool, np.ndarray]:
        """Safety filter on the first input; return ``(ok, replacement input)``.

        The exact-arc next position must lie in the agent's set(s) (with the
        one-step margin) and clear every other agent's disc at ``t + 1``
        (:meth:`_bound_next`: the centre and radius its packet guarantees, the
        leader's included).  A QP solution passes by construction; a fallback
        (the shifted plan, decided on older information) may not.  Then the
        first safe one of half speed and stop is taken (within one announced step
        of what the other followers plan around), and back off (half, full)
        only when the disc violated is the leader's (it does not plan around the
        followers) -- or, if none is safe, the one in the set that intrudes least
        into the followers' discs (they are tight: those agents plan around this
        one), then into the leader's (a reach bound).
        """
        ahead = self.chain.ahead
        polys = [ahead[Apos[1]].polygon, ahead[Apos[0]].polygon]
        slack = self.cfg.model_error * 0.5 + self.cfg.noise_margin
        body = 2 * self.sc.body_radius + self.cfg.noise_margin
        names = [n for n in self.neighbors + self.ancestors + self.children if n in trajs]
        discs = [self._bound_next(t, trajs[n]) + (trajs[n].reach > 0,) for n in names]

        def score(u):
            p1 = unicycle_zoh_step(x, u, self.Ts)[:2]
            in_set = np.allclose(u, 0.0) or all(self._inside(P, p1, slack) for P in polys)
            fol = lead = 0.0  # deepest intrusion into a follower's / the leader's disc
            for q, unc, is_lead in discs:
                v = body + unc - float(np.linalg.norm(p1 - q))
                if is_lead:
                    lead = max(lead, v)
                else:
                    fol = max(fol, v)
            return in_set, fol, lead

        in_set, fol, lead = score(u0)
        if in_set and fol <= 0.0 and lead <= 0.0:
            return True, u0
        vm = self.sc.v_max
        # slow down or stop: within one announced step of what the followers expect;
        # backing off (a larger departure from the announcement) only for the leader
        cands = [np.array([0.5 * u0[0], u0[1]]), np.zeros(2)]
        if lead > 0.0:
            cands += [np.array([-0.5 * vm, 0.0]), np.array([-vm, 0.0])]
        best, best_key = np.zeros(2), (math.inf, math.inf)
        for u in cands:
            ok_u, f, l = score(u)
            if not ok_u:
                continue
            if f <= 0.0 and l <= 0.0:
                return False, u
            # a follower's disc is tight (it plans around us), the leader's is a reach
            # bound: keep out of the followers' discs first
            key = (round(max(f, 0.0), 6), max(l, 0.0))
            if key < best_key:
                best, best_key = u, key
        self.separation_warnings += 1
        return False, best

    def _bound_next(self, t, pk) -> tuple[np.ndarray, float]:
        """Centre and radius of a disc that holds the sender at step ``t + 1``."""
        age = t - pk.stamp
        if pk.reach > 0:  # reach-based sender (the leader): exact rows, then its speed
            return pk.at(t + 1), pk.radius + pk.reach * max(age + 1 - pk.exact, 0)
        if pk.drift > 0 and age > self.cfg.drift_rows:
            # too old for the consistency guarantee: its actual position at the stamp
            # (row 0) and its speed limit
            return pk.positions[0], pk.radius + (age + 1) * self.sc.v_max * self.Ts
        return pk.at(t + 1), pk.radius + pk.drift * age

    def _packets(self, t, plan, P, trajs, advanced):
        cfg = self.cfg
        out = []
        pk = TrajectoryPacket(self.name, plan[:, :2], t, radius=cfg.model_error + cfg.noise_margin,
                              drift=self.drift * math.sqrt(2), swarm=self.level)
        self.announced = pk
        out.append((pk, self.neighbors + self.children + self.parents))
        if self.children:
            # relay the ancestors' newest trajectories down the chain
            for n in self.ancestors:
                q = trajs.get(n)
                if q is not None and q.stamp >= t - 2:
                    out.append((q, self.children))
            ball = None
            if self.final:
                fb = next(b for b in reversed(self.trail) if b.final)
                ball = BallPacket(self.name, fb.center, self.plan_j.radius, t,
                                  set_id=fb.set_id, chain=self.chain.wire(None,
                                                                          cfg.chain_window),
                                  final=True, swarm=self.level, approach=fb.approach)
            elif advanced and self.reached > self.sent_ball_index:
                self.sent_ball_index = self.reached
                c = P.mean(axis=0)
                sid = self._set_holding(c)
                ball = BallPacket(self.name, c, self.plan_j.radius, t, set_id=sid,
                                  chain=self.chain.wire(sid, cfg.chain_window),
                                  final=False, swarm=self.level)
            if ball is not None:
                out.append((ball, self.children))
        return out

    def _set_holding(self, c) -> int:
        """Newest chain set (at or before the current one) that holds the point ``c``."""
        best = self.chain.current.id
        for ln in self.chain.links[: self.chain.pos + 1]:
            if ln.polygon.contains(c, -self.margin):
                best = ln.id
        return best


def agents_of(scenario, team: TeamPlan, config: FollowerConfig | None = None
              ) -> dict[str, FollowerAgent]:
    """A :class:`FollowerAgent` for every follower of the scenario."""
    return {a.name: FollowerAgent(a.name, scenario, team, config)
            for a in scenario.agents if a.swarm >= 2}


def _names(seq: Sequence) -> tuple:  # pragma: no cover - tiny helper
    return tuple(seq)
