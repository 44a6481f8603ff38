"""The torque-model leader region (issue 4, part 2): the committed certificate is proved,
its region is invariant under the true torque plant, tampering is refused, bad input is
one line."""

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sosdesign.certificates import load_certificate
from sosdesign.certificates.kinds import get_kind
from sosdesign.certificates.kinds.torque_region import (
    STATE,
    TorqueModel,
    model_check,
    quadratic_form,
    sample_ellipsoid,
)
from sosdesign.errors import InputError

ROOT = Path(__file__).resolve().parents[2]
STORE = ROOT / "certificates" / "elisa3"
NAME = "torque_d040_l095"


def run(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "sosdesign.cli", *args], capture_output=True,
                          text=True, timeout=300, cwd=cwd)


@pytest.fixture(scope="module")
def cert():
    return load_certificate(STORE / f"{NAME}.json", verify=False)


def test_the_committed_torque_certificate_is_proved(cert):
    rows = get_kind("torque_region").verify(cert)
    failed = [r for r in rows if r.passed is False]
    assert not failed, failed
    checked = {r.check for r in rows if r.passed}
    assert {"sos contraction", "torque limits", "model: exact step vs RK4",
            "W positive definite", "inscribed lookahead", "inscribed centre"} <= checked
    assert sum(r.check.startswith("sos limit.") for r in rows if r.passed) == 8


def test_the_store_verify_command_passes_the_torque_certificate():
    out = run("verify", str(STORE / f"{NAME}.json"))
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr
    assert " 0 failed" in out.stdout
    assert "falsify invariance (torque ODE)" in out.stdout


def test_the_region_is_a_positive_disc_at_rest_for_every_heading(cert):
    ins = cert.claim["inscribed"]
    assert 0.05 <= ins["lookahead_radius"] <= 0.3  # measured: ~0.08 m (kinematic: ~0.3 m)
    assert 0.02 <= ins["centre_radius"] <= ins["lookahead_radius"] + cert.claim["lookahead"]
    assert cert.claim["contraction"] == 0.95 and cert.claim["core_level"] == 0.0


def test_the_region_is_invariant_under_the_true_torque_plant_on_samples(cert):
    rows = get_kind("torque_region").falsify(cert, 10_000, np.random.default_rng(1))
    assert all(r.passed for r in rows), [r for r in rows if not r.passed]
    assert any("10000 states in Xi" in r.detail for r in rows)


def test_the_closed_loop_converges_from_the_boundary_under_the_true_plant(cert):
    """Twenty steps of the RK4 torque plant from boundary states: W falls by lambda per
    step, inputs and torques stay within their limits, the look-ahead point comes home."""
    mdl = TorqueModel.from_dict(cert.model["torque_model"])
    from sosdesign.certificates.kinds.leader_region import FPoly
    from sosdesign.poly.polynomial import Polynomial

    def poly(key):
        return Polynomial(STATE, np.asarray(cert.array(f"{key}.exps")),
                          np.asarray(cert.array(f"{key}.coefs")))

    W, Kv, Kw = poly("W"), poly("Kv"), poly("Kw")
    P = np.array([[float(x) for x in r] for r in quadratic_form(FPoly.from_polynomial(W))])
    rng = np.random.default_rng(7)
    z = sample_ellipsoid(P, 400, rng)[::2]  # boundary points
    x = mdl.world_state(z, rng.uniform(-np.pi, np.pi, z.shape[0]))
    lam = cert.claim["contraction"]
    V = W(mdl.body_state(x))
    for _ in range(20):
        zb = mdl.body_state(x)
        vss, wpl = mdl.v_max * Kv(zb), mdl.omega_max * Kw(zb)
        assert np.abs(vss).max() <= mdl.v_max and np.abs(wpl).max() <= mdl.omega_max
        T = mdl.torques(x, vss, wpl)
        assert np.abs(T).max() <= mdl.torque_max
        x = mdl.step(x, T, substeps=100)
        V_next = W(mdl.body_state(x))
        assert np.all(V_next <= lam * V + 1e-9)
        V = V_next
    assert V.max() <= lam ** 20 + 1e-9


def test_the_certified_map_is_the_true_step_of_the_torque_ode(cert):
    ok, why = model_check(TorqueModel.from_dict(cert.model["torque_model"]), n=100, seed=3)
    assert ok, why


@pytest.mark.parametrize("which", ["json", "npz"])
def test_a_torque_certificate_with_one_number_changed_is_refused(tmp_path, which):
    for ext in ("json", "npz"):
        shutil.copy(STORE / f"{NAME}.{ext}", tmp_path / f"{NAME}.{ext}")
    if which == "json":
        doc = json.loads((tmp_path / f"{NAME}.json").read_text())
        doc["model"]["torque_model"]["friction"] *= 0.5
        (tmp_path / f"{NAME}.json").write_text(json.dumps(doc))
    else:
        with np.load(tmp_path / f"{NAME}.npz", allow_pickle=False) as z:
            arrays = {k: z[k].copy() for k in z.files}
        arrays["contraction.gram"].flat[0] *= 1.0 + 1e-9
        np.savez(tmp_path / f"{NAME}.npz", **arrays)
    out = run("verify", str(tmp_path / f"{NAME}.json"))
    assert out.returncode != 0
    assert f"{NAME}.{which}" in (out.stdout + out.stderr)
    assert "Traceback" not in out.stderr


def test_a_rehashed_certificate_with_a_larger_claim_fails_the_rigorous_check(cert):
    """The hash protects against accidents; the verifier against a recomputed hash."""
    from sosdesign.certificates.format import thaw

    claim = thaw(cert.claim)
    claim["inscribed"]["lookahead_radius"] *= 1.5
    claim["contraction"] = 0.90
    forged = cert.replace(claim=claim)
    failed = {r.check for r in get_kind("torque_region").verify(forged) if r.passed is False}
    assert {"sos contraction", "inscribed lookahead"} <= failed


def test_a_bad_parameter_gives_a_one_line_error(tmp_path):
    from sosdesign.synthesis.leader_torque import TorqueRegionSpec

    with pytest.raises(InputError, match=r"TorqueRegionSpec\.d: must be a positive number"):
        TorqueRegionSpec(d=-0.04)
    with pytest.raises(InputError, match=r"TorqueRegionSpec\.rates"):
        TorqueRegionSpec(rates=(0.97,))
    job = tmp_path / "job.toml"
    job.write_text('[job]\nname = "bad"\nout = "out"\n[model]\nname = "unicycle"\nTs = 0.4\n'
                   '[limits]\nv_max = 0.02\nomega_max = 0.5\n'
                   '[[task]]\nkind = "torque_region"\nname = "t"\nlook_ahead = -1.0\n')
    out = run("offline", "run", str(job))
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "look_ahead" in lines[0] and str(job) in lines[0]
    assert not (tmp_path / "out").exists()


def test_a_quick_synthesis_is_proved_and_at_most_as_large_as_the_committed_one(cert):
    from sosdesign.synthesis.leader_torque import synthesize_torque_region

    r = synthesize_torque_region(rates=(0.91,), vsteps=1, kstep=False, falsify_samples=500,
                                 name="quick")
    assert r.proved, r.status
    assert r.sdp["largest_psd"] == 25 and r.sdp["indeterminates"] == 11 + 4
    assert 0.04 < r.lookahead_radius <= cert.claim["inscribed"]["lookahead_radius"] * 1.01
    assert math.isfinite(r.certificate.solver["gram_margin"])
