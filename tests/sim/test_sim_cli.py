"""``sosdesign simulate`` end to end (SPEC 14): outputs, metrics keys, bad input, light imports."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from simkit import ROOT, SMALL

from sosdesign.sim.metrics import METRIC_KEYS

SPEC_KEYS = {"leader_arrival_time_s", "final_distance_m", "max_final_distance_m",
             "min_pairwise_distance_m", "min_obstacle_clearance_m", "input_violations",
             "state_violations", "collisions", "steps", "step_latency_ms",
             "certificates_verified"}


def _cli(*args, timeout=300):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "sosdesign.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT, env=env)


def test_metric_keys_are_exactly_the_spec_ones():
    assert set(METRIC_KEYS) == SPEC_KEYS and len(METRIC_KEYS) == len(SPEC_KEYS)


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    sc = tmp_path_factory.mktemp("sc") / "short.toml"
    sc.write_text(SMALL.read_text().replace("duration = 60.0", "duration = 14.0"))
    out = tmp_path_factory.mktemp("out") / "run"
    r = _cli("simulate", sc, "--uncertified-leader", "--out", out, "--no-progress")
    return r, out


def test_end_to_end_writes_metrics_log_and_figures(short_run):
    r, out = short_run
    assert r.returncode == 0, r.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert set(m) == SPEC_KEYS
    assert m["steps"] == 35
    assert m["certificates_verified"] is False  # the development leader is not certified
    assert set(m["final_distance_m"]) == {"L", "F2a", "F2b", "F3a"}
    assert m["max_final_distance_m"] == pytest.approx(max(m["final_distance_m"].values()))
    assert set(m["step_latency_ms"]) == {"leader", "follower"}
    for who in ("leader", "follower"):
        assert set(m["step_latency_ms"][who]) == {"median", "p99"}
        assert m["step_latency_ms"][who]["median"] > 0
    assert m["collisions"] == 0 and m["input_violations"] == 0 and m["state_violations"] == 0
    assert m["min_obstacle_clearance_m"] >= 0
    log = np.load(out / "trajectory.npz")
    assert log["states"].shape == (36, 4, 3)
    assert (out / "trajectory.csv").read_text().count("\n") == 1 + 36 * 4
    for f in ("trajectories.png", "trajectories_sw1.png", "trajectories_sw2.png",
              "trajectories_sw3.png", "inputs_sw1.png", "inputs_sw2.png", "inputs_sw3.png",
              "distances.png", "animation.gif"):
        assert (out / f).stat().st_size > 1000, f
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temp files left
    assert "UNCERTIFIED" in r.stderr
    assert str(out / "trajectories.png") in r.stdout


BAD = [
    ("[scenario]\nname = 'x'\n", "missing required key"),
    (SMALL.read_text().replace("v_max = 0.02", "v_max = -1"), "limits.v_max"),
    (SMALL.read_text().replace("[0.16, 0.38, 0.0]", "[0.29, 0.1, 0.0]"), "agents[0].pose"),
    ("not toml = = =", "not valid TOML"),
]


@pytest.mark.parametrize("text,needle", BAD)
def test_bad_scenario_exit_2_one_line_nothing_written(tmp_path, text, needle):
    sc = tmp_path / "bad.toml"
    sc.write_text(text)
    out = tmp_path / "out"
    r = _cli("simulate", sc, "--uncertified-leader", "--out", out, "--no-progress")
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert needle in r.stderr and str(sc) in r.stderr
    assert not out.exists()


def test_bad_certificate_store_exit_2_nothing_written(tmp_path):
    out = tmp_path / "out"
    r = _cli("simulate", SMALL, "--certificates", tmp_path / "nowhere", "--out", out)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.count("\n") == 1 and "nowhere" in r.stderr
    empty = tmp_path / "empty"
    empty.mkdir()
    r = _cli("simulate", SMALL, "--certificates", empty, "--out", out)
    assert r.returncode == 2 and "no leader_region certificate" in r.stderr
    assert not out.exists()


def test_bad_noise_option_exit_2(tmp_path):
    r = _cli("simulate", SMALL, "--uncertified-leader", "--out", tmp_path / "o", "--noise",
             "-1")
    assert r.returncode == 2 and "--noise" in r.stderr and not (tmp_path / "o").exists()


def test_runtime_and_simulator_stay_light():
    """No cvxpy, sympy, offline layer or second solver (only Clarabel), even after running a
    few simulated steps."""
    code = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(ROOT / 'tests' / 'sim')!r})
        import sosdesign.sim.run, sosdesign.sim.simulator, sosdesign.sim.metrics
        import sosdesign.sim.figures, sosdesign.runtime.follower, sosdesign.runtime.follower_link
        import sosdesign.runtime.follower_condensed, sosdesign.runtime.follower_chain
        import simkit
        simkit.run(simkit.small(duration=2.0))
        bad = [m for m in sys.modules if m.split('.')[0] in ('cvxpy', 'sympy', 'osqp', 'scs')
               or m.startswith(('sosdesign.sos', 'sosdesign.synthesis', 'sosdesign.recast',
                                'sosdesign.pldi.jacobians', 'sosdesign.offline'))]
        print(bad)
        assert not bad, bad
        """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300, cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert r.returncode == 0, r.stdout + r.stderr
