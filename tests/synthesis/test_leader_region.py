"""Leader PI regions (issue #4): synthesis, the ``leader_region`` kind's verifier and falsifier.

Fast tests use one quick certificate (LQR start, no alternation: ~5 s); the
alternation and the family extremes are ``slow``.
"""

from __future__ import annotations

import math
import subprocess
import sys
from fractions import Fraction

import numpy as np
import pytest

from sosdesign.certificates import load_certificate, save_certificate
from sosdesign.certificates.kinds import get_kind
from sosdesign.certificates.kinds.leader_region import (
    STATE_VARS,
    FPoly,
    LeaderModel,
    exact_sos_check,
    model_check,
    polygon_contains_disc,
    region_evaluator,
    region_parameters,
    true_unknowns,
)
from sosdesign.errors import InputError
from sosdesign.models.unicycle_step import unicycle_zoh_step
from sosdesign.synthesis.leader import LeaderRegionSpec, leader_family, synthesize_leader_region
from sosdesign.synthesis.leader_sos import analysis_program

KIND = get_kind("leader_region")


@pytest.fixture(scope="module")
def quick():
    """LQR start, one analysis, certification (no K/V alternation)."""
    return synthesize_leader_region(LeaderRegionSpec(d=0.02, max_iterations=0, name="quick"))


def _fails(rows):
    return [r for r in rows if r.passed is False]


# ---------------------------------------------------------------- the model


def test_exact_body_frame_map_is_the_zoh_step():
    for d in (0.0, 0.02, 0.05):
        ok, _, why = model_check(LeaderModel(0.4, d if d else 1e-3, 0.02, 0.5), n=512, seed=3)
        assert ok, why


def test_euler_recast_is_not_the_robot_map():
    """With cos = 1, sin = delta, S = 1, C = 0 (the recast Euler map) the step is wrong."""
    m = LeaderModel(0.4, 0.02, 0.02, 0.5)
    rng = np.random.default_rng(0)
    x = np.column_stack([rng.uniform(-0.2, 0.2, 64), rng.uniform(-0.2, 0.2, 64),
                         rng.uniform(-3, 3, 64)])
    u = np.column_stack([np.full(64, 0.02), np.full(64, 0.5)])
    q, qp = m.body_of_world(x), m.body_of_world(unicycle_zoh_step(x, u, 0.4))
    one = FPoly.const(1, STATE_VARS)
    ap, bp = m.closed_loop_map(one, one)
    wrong = np.column_stack([q, np.zeros(64), np.full(64, m.Ts * m.omega_max / m.ss),
                             np.zeros(64), np.zeros(64)])
    right = np.column_stack([q, true_unknowns(m, u[:, 1])])
    assert np.abs(ap(right) - qp[:, 0]).max() < 1e-12
    assert np.abs(bp(right) - qp[:, 1]).max() < 1e-12
    assert np.abs(ap(wrong) - qp[:, 0]).max() > 1e-4


def test_exact_sos_check_accounts_for_rounding():
    a, b = FPoly.variables(STATE_VARS)
    third = Fraction(1, 3)
    E = (a * a + b * b) * third  # 1/3 is not a float: rounding must be absorbed
    basis = np.array([[1, 0], [0, 1]])
    ok, margin, why = exact_sos_check(E, basis, np.eye(2) / 3)
    assert ok and margin > 0.3, why
    ok, _, why = exact_sos_check(E - a * b, basis, np.eye(2) / 3)  # wrong identity
    assert not ok


def test_polygon_contains_disc_exact():
    sq = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], float)
    assert polygon_contains_disc(sq, 1.0)
    assert not polygon_contains_disc(sq, 1.0 + 1e-15)
    assert polygon_contains_disc(sq[::-1], 0.5)


# ---------------------------------------------------------------- one certificate


def test_quick_certificate_proves(quick):
    assert quick.proved and quick.status == "proved"
    rows = KIND.verify(quick.certificate)
    assert not _fails(rows), _fails(rows)
    names = {r.check for r in rows}
    for c in ("contraction", "input.v.upper", "input.v.lower", "input.omega.upper",
              "input.omega.lower", "footprint", "inscribed.centre", "inscribed.lookahead"):
        assert f"sos {c}" in names
    assert all(r.margin > 0 for r in rows if r.check.startswith("sos "))


def test_quick_certificate_falsification_passes(quick):
    rows = KIND.falsify(quick.certificate, 10_000, np.random.default_rng(7))
    assert rows and not _fails(rows), _fails(rows)
    assert "10000 states" in rows[0].detail


def test_radius_facts(quick):
    r, d, lam = quick, quick.spec.d, quick.spec.contraction
    assert 0 < r.inscribed_radius < r.lookahead_radius < r.footprint["radius"]
    # centre disc vs look-ahead disc: |p - xi| <= |p_h - xi| + d
    assert r.inscribed_radius >= r.lookahead_radius - d - 1e-3
    assert r.footprint["radius"] >= r.lookahead_radius + d * 0.99
    # LQR start (k = 0.095 1/s): the omega limit caps the region at d omega_max / k
    assert 0.08 <= r.lookahead_radius <= d * 0.5 / 0.09
    # no region beats 2 d sin(delta_max) / (1 - lambda) for a round V (cross-track bound)
    assert r.lookahead_radius <= 2 * d * math.sin(0.2) / (1 - lam)
    assert r.speed["sustained"] == pytest.approx((1 - math.sqrt(lam)) * r.lookahead_radius / 0.4)
    assert r.speed["commanded_max"] <= 0.02 + 1e-12
    # sampled: robot centres stay in the footprint, the look-ahead disc is inside
    p = region_parameters(r.certificate)
    assert p["footprint"].shape[1] == 2 and p["level"] == 1.0
    ev = region_evaluator(r.certificate)
    th = np.linspace(-np.pi, np.pi, 400)
    for rad in (r.lookahead_radius, 0.999 * r.lookahead_radius):
        x = np.column_stack([rad - d * np.cos(th), np.zeros_like(th) - d * np.sin(th), th])
        assert ev.value(x, np.zeros(2)).max() <= 1.0


def test_certificate_file_roundtrip(quick, tmp_path):
    save_certificate(quick.certificate, tmp_path)
    cert = load_certificate(tmp_path / "quick.json", verify=True)
    assert cert.content_sha256 == quick.certificate.content_sha256


def _tampered(cert, key, idx, factor):
    arrays = {k: np.array(v) for k, v in cert.arrays.items()}
    arrays[key][idx] *= factor
    return cert.replace(arrays=arrays)


def test_tampered_V_coefficient_is_rejected(quick):
    cert = quick.certificate
    # the stored world-frame V (what the runtime evaluates)
    bad = _tampered(cert, "V.coefs", 0, 1.0 + 1e-6)
    rows = KIND.verify(bad)
    assert any(r.check == "world polynomials" for r in _fails(rows))
    # the body-frame W itself, 1 % smaller (a larger claimed region): the SOS identities break
    # (a change far below the Gram margins would still be a valid proof of the changed claim)
    bad = _tampered(cert, "W.coefs", 0, 0.99)
    failed = {r.check for r in _fails(KIND.verify(bad))}
    assert "sos contraction" in failed and "world polynomials" in failed


def test_tampered_gain_and_gram_are_rejected(quick):
    cert = quick.certificate
    failed = {r.check for r in _fails(KIND.verify(_tampered(cert, "Kw.coefs", 0, 1.5)))}
    assert "sos input.omega.upper" in failed or "sos contraction" in failed
    failed = {r.check for r in _fails(KIND.verify(_tampered(cert, "contraction.gram",
                                                            (0, 0), 0.5)))}
    assert "sos contraction" in failed


def test_claimed_radius_too_large_is_rejected(quick):
    c = quick.certificate
    claim = dict(c.claim)
    claim["inscribed_radius"] = quick.lookahead_radius * 1.05
    failed = {r.check for r in _fails(KIND.verify(c.replace(claim=claim)))}
    assert "sos inscribed.lookahead" in failed
    claim = dict(c.claim)
    claim["footprint"] = {**dict(c.claim["footprint"]), "radius": quick.footprint["radius"] * 0.9}
    failed = {r.check for r in _fails(KIND.verify(c.replace(claim=claim)))}
    assert "sos footprint" in failed


def test_level_too_large_is_not_certified(quick):
    """The certified W scaled to a 10 % larger level: the SOS program is infeasible and the
    old multipliers no longer prove the enlarged claim."""
    spec, model = quick.spec, quick.model
    Kv = FPoly.from_polynomial(quick.Kv, STATE_VARS)
    Kw = FPoly.from_polynomial(quick.Kw, STATE_VARS)
    big = quick.W * (1 / 1.10)
    prog, h = analysis_program(model, big, Kv, Kw, spec.contraction)
    res = prog.solve(raise_on_failure=False)
    assert not res.success  # reported as not certified (infeasible or a solver failure)
    # and the verifier refuses the stored certificate with the enlarged W
    arrays = {k: np.array(v) for k, v in quick.certificate.arrays.items()}
    arrays["W.coefs"] = arrays["W.coefs"] / 1.10
    bad = quick.certificate.replace(arrays=arrays)
    assert "sos contraction" in {r.check for r in _fails(KIND.verify(bad))}


def test_wrong_model_data_is_rejected(quick):
    c = quick.certificate
    model = {**dict(c.model), "leader_model": {**dict(c.model["leader_model"]), "Ts": 0.5}}
    failed = {r.check for r in _fails(KIND.verify(c.replace(model=model)))}
    assert "claim consistency" in failed
    claim = {**dict(c.claim), "limits": {"v_max": 0.03, "omega_max": 0.5}}
    failed = {r.check for r in _fails(KIND.verify(c.replace(claim=claim)))}
    assert "claim consistency" in failed
    cons = [dict(x) for x in c.constraints if x["name"] != "footprint"]
    rows = KIND.verify(c.replace(constraints=cons))
    assert "constraint set" in {r.check for r in _fails(rows)}


def test_falsifier_catches_a_wrong_claim(quick):
    """A claim that is false for the true plant (contraction 0.5) is refuted by sampling."""
    claim = {**dict(quick.certificate.claim), "contraction": 0.5}
    rows = KIND.falsify(quick.certificate.replace(claim=claim), 2000, np.random.default_rng(1))
    assert "falsify contraction (zoh)" in {r.check for r in _fails(rows)}
    # and the rigorous check refuses it too
    assert "sos contraction" in {r.check for r in _fails(KIND.verify(
        quick.certificate.replace(claim=claim)))}


def test_kind_imports_stay_light():
    code = ("import sys, sosdesign.certificates.kinds.leader_region; "
            "bad = [m for m in ('cvxpy', 'sympy', 'clarabel', 'sosdesign.sos', "
            "'sosdesign.synthesis') if m in sys.modules]; assert not bad, bad")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_spec_validation():
    with pytest.raises(InputError):
        LeaderRegionSpec(contraction=1.0)
    with pytest.raises(InputError):
        LeaderRegionSpec(d=-0.01)
    with pytest.raises(InputError):
        LeaderRegionSpec(kw_degree=5)


def test_task_kind_parses():
    from sosdesign.offline.registry import register_task_kind, task_kind

    register_task_kind("leader_region", "sosdesign.synthesis.leader:TASK")
    t = task_kind("leader_region")
    p = t.parse({"kind": "leader_region", "look_ahead": 0.04, "contraction": 0.9}, "job.toml")
    assert p["look_ahead"] == 0.04 and p["radius_cap"] is None
    with pytest.raises(InputError):
        t.parse({"kind": "leader_region", "look_ahed": 0.04}, "job.toml")


def test_torque_model_exact_step_and_remainder_bounds():
    """The 5-state torque model's exact-step polynomial model (attempt) matches an RK4
    integration of the ODE, and the true remainders satisfy every stated bound."""
    from sosdesign.synthesis.leader_torque import remainder_check

    out = remainder_check(60, seed=5)
    assert out["max_map_error"] < 1e-10
    assert out["max_identity"] < 1e-10
    assert out["min_bound"] >= -1e-12


# ---------------------------------------------------------------- alternation (slow)


@pytest.mark.slow
def test_alternation_d004_largest_region():
    """d = 0.04 m, lambda = 0.95: K/V alternation from the LQR start; the region contains a
    disc of radius >= 0.10 m of robot centres for every heading (measured ~0.27 m)."""
    r = synthesize_leader_region(LeaderRegionSpec(d=0.04, contraction=0.95, name="xl"))
    assert r.proved, r.status
    assert r.inscribed_radius >= 0.10
    steps = [e["step"] for e in r.log]
    assert steps[:2] == ["lqr", "analysis"] and "kstep" in steps
    k = [e for e in r.log if e["step"] == "kstep"]
    assert all("sdp" in e and e["sdp"]["largest_psd"] <= 60 for e in k)
    assert "converged" in r.stop_reason or "max_iterations" in r.stop_reason
    assert r.speed["sustained"] >= 0.015  # d >= 0.04: fast enough for the thesis arena
    assert not _fails(r.falsification)


@pytest.mark.slow
def test_family_smallest_member():
    (r,) = leader_family([("s", 0.01, 0.90)])
    assert r.proved and r.inscribed_radius <= 0.03
    assert not _fails(r.falsification)
