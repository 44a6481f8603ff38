"""Follower agents: offline initialisation (4.40), planner, final layout, helpers (SPEC 9-11)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sosdesign.runtime.comms import BallPacket, Network, TrajectoryPacket
from sosdesign.runtime.follower import (
    FollowerAgent,
    FollowerConfig,
    _project,
    _rollout,
    final_slot_angles,
    in_arc,
    plan_team,
    ring_start_angle,
    rk4_reference,
)
from sosdesign.runtime.follower_chain import ChainLink
from sosdesign.runtime.follower_qp import unicycle_euler
from sosdesign.runtime.scenario import load_scenario
from sosdesign.runtime.swarm import entry_time_bound, swarm_velocity

ROOT = Path(__file__).resolve().parents[2]
ARENA = load_scenario(ROOT / "scenarios" / "thesis_arena.toml")
TEN = load_scenario(ROOT / "scenarios" / "ten_robots.toml")


@pytest.mark.parametrize("sc", [ARENA, TEN], ids=["thesis", "ten"])
def test_radii_are_nested_and_keep_beta_min(sc):
    team = plan_team(sc)
    levels = sorted(team.swarms)
    radii = [team.swarms[j].radius for j in levels]
    assert all(a >= b - 1e-15 for a, b in zip(radii, radii[1:]))  # (4.40): m_r <= ... <= m_2
    for j in levels:
        p = team.swarms[j]
        assert p.spacing >= sc.beta_min  # the settled reference keeps the neighbour bound
        assert p.fit_radius < p.radius
        assert FollowerConfig().horizon_min <= p.horizon <= FollowerConfig().horizon_max
        assert p.t_bar0 >= 0
    assert team.ring_radius >= 0.075


def test_horizon_override_and_clamp():
    assert {p.horizon for p in plan_team(ARENA, FollowerConfig(horizon=5)).swarms.values()} == {5}


@pytest.mark.parametrize("seed", range(5))
def test_planner_respects_the_corrected_entry_time_bound(seed):
    """Swarm bound (4.15) on simulated swarms: every agent of the planner's swarm is in
    B(G, m) from t_bar^i on."""
    rng = np.random.default_rng(seed)
    l = int(rng.integers(2, 5))
    m, eps = 0.072, 0.002
    Z0 = rng.uniform(-0.4, 0.4, (l, 2))
    G = rng.uniform(-0.1, 0.1, 2)
    tb = entry_time_bound(Z0, G, m, l)
    T = 1.2 * max(tb.max(), 1.0)
    n = 400
    Z = rk4_reference(Z0, G, m, eps, T, n)
    t = np.linspace(0, T, n + 1)
    for i in range(l):
        after = t >= tb[i] + 1e-9
        d = np.linalg.norm(Z[after, i] - G, axis=1)
        assert np.all(d <= m * (1 + 1e-6)), (i, d.max(), m)
    # and the reference settles (Prop. 4.3)
    assert np.abs(swarm_velocity(Z[-1], G, m, eps)).max() < 1e-2


def test_final_slots_put_the_first_swarm_far_from_the_approach():
    s = final_slot_angles({2: 3, 3: 2})
    assert sum(len(v) for v in s.values()) == 5
    assert min(abs(a) for a in s[2]) > max(abs(a) for a in s[3])
    allang = sorted(a for v in s.values() for a in v)
    gaps = np.diff(allang + [allang[0] + 2 * math.pi])
    np.testing.assert_allclose(gaps, 2 * math.pi / 5)


def test_an_agent_pushed_past_the_far_side_goes_back_the_short_way():
    free = (-math.pi, math.pi)
    slot = math.radians(175)  # a first-swarm slot near the far side
    pushed = math.radians(-170)  # 15 degrees past it, across the cut at +-180
    start = ring_start_angle(pushed, slot, free)
    assert math.isclose(start - slot, math.radians(15), abs_tol=1e-12)  # not 345 degrees
    # before the cut nothing changes
    assert math.isclose(ring_start_angle(math.radians(100), slot, free), math.radians(100))
    # on a partly blocked ring the path stays in the free arc, whatever is shorter
    arc = (math.radians(-120), math.radians(120))
    assert math.isclose(ring_start_angle(math.radians(-100), math.radians(110), arc),
                        math.radians(-100))
    assert in_arc(math.radians(-100), arc) == ring_start_angle(math.radians(-100), 0.0, arc)


def test_rollout_and_projection_helpers():
    x0 = np.array([0.1, 0.2, 0.3])
    u = np.array([[0.02, 0.1], [0.01, -0.4], [0.0, 0.5], [0.015, 0.0]])
    xs = [x0]
    for j in range(len(u)):
        xs.append(unicycle_euler(xs[-1], u[j], 0.4))
    np.testing.assert_allclose(_rollout(x0, u, 0.4), np.array(xs), atol=1e-15)
    H = np.array([[1.0, 0.0], [0.0, 1.0]])
    g = np.array([1.0, 1.0])
    np.testing.assert_allclose(_project(H, g, [2.0, 0.5]), [1.0, 0.5])
    np.testing.assert_allclose(_project(H, g, [0.2, 0.5]), [0.2, 0.5])


def test_agent_waits_without_a_father_ball_then_follows_the_chain():
    team = plan_team(ARENA)
    ag = FollowerAgent("S2_3", ARENA, team)
    net = Network()
    x = np.array(ARENA.agents[3].pose)
    out = ag.step(0, x, net)
    assert out.status == "idle" and np.allclose(out.u, 0)
    pkts = {p.kind for p, _ in out.packets}
    assert pkts == {"trajectory"}  # it announces itself even at rest
    traj = out.packets[0][0]
    assert traj.drift > 0 and traj.radius > 0 and traj.swarm == 2
    assert set(out.packets[0][1]) == {"S2_1", "S2_2", "S3_1", "S3_2"}
    # a ball from the leader with a chain link that overlaps the agent's initial set
    S = ag.chain.current.polygon.intersect(np.array([[1.0, 0.0]]), np.array([0.45]))
    S = S.intersect(np.array([[-1.0, 0.0]]), np.array([-0.06]))
    link = ChainLink(5, S)
    net.send(BallPacket("S1_1", (0.35, 0.5), 0.08, 0, set_id=5, chain=(link.as_wire(),)),
             ["S2_3"], now=0)
    net.send(TrajectoryPacket("S1_1", np.tile([0.302, 0.518], (14, 1)), 0, radius=0.002,
                              reach=0.008, swarm=1), ["S2_3"], now=0)
    net.deliver(0)
    for k in range(1, 12):
        out = ag.step(k, x, net)
        assert out.status.startswith("qp"), out.status
        x = unicycle_euler(x, out.u, 0.4)
        net.send(TrajectoryPacket("S1_1", np.tile([0.302, 0.518], (14, 1)), k, radius=0.002,
                                  reach=0.008, swarm=1), ["S2_3"], now=k)  # fresh every step
        net.deliver(k)
    assert ag.chain.current.id == 5  # moved into the leader's set from inside the overlap
    assert x[0] > ARENA.agents[3].pose[0] + 0.01  # towards the ball
    # it keeps its distance to the leader's announced position
    assert np.linalg.norm(x[:2] - [0.302, 0.518]) >= 0.05 + 0.008
