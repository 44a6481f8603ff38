"""The committed store certificates/elisa3 re-checks: verify passes; one changed number is refused."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
STORE = ROOT / "certificates" / "elisa3"


def run(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "sosdesign.cli", *args], capture_output=True,
                          text=True, timeout=600, cwd=cwd)


def test_the_committed_store_verifies():
    out = run("verify", str(STORE))
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr
    assert " 0 failed" in out.stdout
    kinds = {json.loads(p.read_text()).get("kind") for p in STORE.glob("*.json")
             if p.name != "manifest.json"}
    assert {"leader_region", "terminal_set"} <= kinds


def test_the_leader_family_meets_the_size_targets():
    radii = []
    for p in STORE.glob("leader_*.json"):
        claim = json.loads(p.read_text())["claim"]
        radii.append(claim["inscribed_radius_centre"])
    assert len(radii) >= 3
    assert max(radii) >= 0.10  # the largest region holds a 0.10 m disc of centres, any heading
    assert min(radii) <= 0.03


@pytest.mark.parametrize("which", ["json", "npz"])
def test_a_certificate_with_one_number_changed_is_refused(tmp_path, which):
    name = "leader_d040_l090"
    for ext in ("json", "npz"):
        shutil.copy(STORE / f"{name}.{ext}", tmp_path / f"{name}.{ext}")
    if which == "json":
        doc = json.loads((tmp_path / f"{name}.json").read_text())
        doc["claim"]["contraction"] = 0.85
        (tmp_path / f"{name}.json").write_text(json.dumps(doc))
    else:
        with np.load(tmp_path / f"{name}.npz", allow_pickle=False) as z:
            arrays = {k: z[k].copy() for k in z.files}
        key = sorted(k for k in arrays if arrays[k].dtype.kind == "f" and arrays[k].size)[0]
        arrays[key].flat[0] *= 1.0 + 1e-9
        np.savez(tmp_path / f"{name}.npz", **arrays)
    out = run("verify", str(tmp_path / f"{name}.json"))
    assert out.returncode != 0
    assert f"{name}.{which}" in (out.stdout + out.stderr)
    assert "Traceback" not in out.stderr


def test_inspect_plots_a_committed_leader_region(tmp_path):
    png = tmp_path / "region.png"
    out = run("inspect", str(STORE / "leader_d040_l090.json"), "--plot", str(png))
    assert out.returncode == 0, out.stderr
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_inspect_plots_the_committed_torque_region_with_its_limits(tmp_path):
    png = tmp_path / "torque.png"
    out = run("inspect", str(STORE / "torque_d040_l095.json"), "--plot", str(png))
    assert out.returncode == 0, out.stderr
    assert png.read_bytes()[:4] == b"\x89PNG"
