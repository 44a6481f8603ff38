"""The offline runner: build, skip, force, partial failure, crash isolation, Dask = pool."""

import dataclasses
import json
import os
import subprocess
import sys

import pytest

from sosdesign.certificates import load_certificate, read_manifest, verify_paths
from sosdesign.errors import SosdesignError
from sosdesign.offline import TaskKind, load_job, register_task_kind, run_job
from sosdesign.offline.registry import Field
from sosdesign.synthesis.terminal import TASK as TERMINAL

JOB = """
[job]
name = "small"

[[task]]
kind = "pldi_library"
name = "pldi"
n_sectors = 16
speeds = [0.01]
v_bar = 0.005

[[task]]
kind = "terminal_set"
name = "term"
pldi = "pldi"
windows = [3]
contraction = 0.995

[[task]]
kind = "terminal_set"
name = "pair"
pldi = "pldi"
windows = [10, 11]
contraction = 0.995
"""


# -- task kinds used to test failure handling (importable by worker processes) -------------
class _Boom(TaskKind):
    """Builds like terminal_set, but raises (mode "raise") or kills its process ("exit")."""

    kind = "boom"
    version = "1"
    output = "certificate"
    fields = {**TERMINAL.fields, "mode": Field(str, "raise")}

    def dependencies(self, params):
        return [params["pldi"]]

    def expand(self, name, params, job, where, specs):
        return [dataclasses.replace(t, kind="boom")
                for t in TERMINAL.expand(name, params, job, where, specs)]

    def build(self, spec, job, deps):
        if spec.params["mode"] == "exit":
            os._exit(3)
        raise RuntimeError("builder bug")


BOOM = _Boom()
register_task_kind("boom", f"{__name__}:BOOM")


def write_job(tmp_path, text=JOB, name="job.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def statuses(report):
    return {r.name: r.status for r in report.results}


def test_build_skip_force_and_change(tmp_path):
    job = write_job(tmp_path)
    out = tmp_path / "store"
    r1 = run_job(job, out=out, workers=0, progress=False)
    assert r1.ok and statuses(r1) == {"pldi": "built", "term": "built", "pair": "built"}
    man = read_manifest(out)
    assert set(man["entries"]) == {"pldi", "term", "pair"}
    assert man["entries"]["term"]["kind"] == "terminal_set"
    assert man["entries"]["pldi"]["type"] == "pldi_library"
    assert load_certificate(out / "term.json").kind == "terminal_set"  # verified
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}

    r2 = run_job(job, out=out, workers=0, progress=False)
    assert r2.ok and set(statuses(r2).values()) == {"skipped"}
    assert r2.executor == "nothing to run"
    after = {p.name: p.stat().st_mtime_ns for p in out.iterdir() if p.name != "manifest.json"}
    assert all(after[k] == before[k] for k in after)

    r3 = run_job(job, out=out, workers=0, force=True, progress=False)
    assert set(statuses(r3).values()) == {"built"}
    # same inputs -> same payload (provenance time differs)
    assert {r.name: r.payload_sha256 for r in r3.results} == \
        {r.name: r.payload_sha256 for r in r1.results}

    # change one task's parameter: only that task is rebuilt
    write_job(tmp_path, JOB.replace("windows = [10, 11]\ncontraction = 0.995",
                                    "windows = [10, 11]\ncontraction = 0.99"))
    r4 = run_job(job, out=out, workers=0, progress=False)
    assert statuses(r4) == {"pldi": "skipped", "term": "skipped", "pair": "built"}
    # a changed dependency rebuilds its dependants
    write_job(tmp_path, JOB.replace("v_bar = 0.005", "v_bar = 0.004"))
    r5 = run_job(job, out=out, workers=0, progress=False)
    assert set(statuses(r5).values()) == {"built"}
    # a deleted output is rebuilt
    (out / "term.npz").unlink()
    r6 = run_job(job, out=out, workers=0, progress=False)
    assert statuses(r6)["term"] == "built" and statuses(r6)["pldi"] == "skipped"
    rep = verify_paths([out])
    assert rep.ok, [r for r in rep.failures]


def test_infeasible_task_writes_nothing_and_others_land(tmp_path):
    text = JOB + """
[[task]]
kind = "pldi_library"
name = "slow"
n_sectors = 16
speeds = [0.01]
v_bar = 0.01

[[task]]
kind = "terminal_set"
name = "hopeless"
pldi = "slow"
windows = [0]
contraction = 0.99
"""
    out = tmp_path / "store"
    rep = run_job(write_job(tmp_path, text), out=out, workers=0, progress=False)
    st = statuses(rep)
    assert not rep.ok
    assert st["hopeless"] == "infeasible"
    assert st["term"] == st["pair"] == st["slow"] == "built"
    msg = [r.message for r in rep.results if r.name == "hopeless"][0]
    assert "invariance[" in msg
    assert not (out / "hopeless.json").exists() and not (out / "hopeless.npz").exists()
    assert "hopeless" not in read_manifest(out)["entries"]
    assert verify_paths([out], falsify=False).ok


def test_a_raising_builder_does_not_corrupt_the_store(tmp_path):
    text = JOB + """
[[task]]
kind = "boom"
name = "bug"
pldi = "pldi"
windows = [5]
"""
    out = tmp_path / "store"
    rep = run_job(write_job(tmp_path, text), out=out, workers=0, progress=False)
    st = statuses(rep)
    assert st["bug"] == "error" and "builder bug" in rep.results[-1].message
    assert st["term"] == "built" and st["pair"] == "built"
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["manifest.json", "pldi.json", "pldi.npz", "term.json", "term.npz", "pair.json",
         "pair.npz"])
    assert verify_paths([out], falsify=False).ok


@pytest.mark.slow
def test_a_crashing_worker_process_is_isolated(tmp_path):
    text = JOB + """
[[task]]
kind = "boom"
name = "crash"
pldi = "pldi"
windows = [5]
mode = "exit"
"""
    out = tmp_path / "store"
    rep = run_job(write_job(tmp_path, text), out=out, workers=2, progress=False)
    st = statuses(rep)
    assert st["crash"] == "crashed"
    assert st["pldi"] == st["term"] == st["pair"] == "built"
    assert verify_paths([out], falsify=False).ok
    assert not any(p.name.endswith(".tmp") for p in out.iterdir())


@pytest.mark.slow
def test_dask_local_cluster_and_process_pool_give_identical_certificates(tmp_path):
    job = load_job(write_job(tmp_path))
    a = run_job(job, out=tmp_path / "pool", workers=2, progress=False)
    b = run_job(job, out=tmp_path / "dask", workers=2, dask="local-threads", progress=False)
    assert a.ok and b.ok and b.executor.startswith("dask")
    ha = {r.name: r.payload_sha256 for r in a.results}
    hb = {r.name: r.payload_sha256 for r in b.results}
    assert ha == hb and all(ha.values())
    for name in ("term", "pair"):
        ca = load_certificate(tmp_path / "pool" / f"{name}.json")
        cb = load_certificate(tmp_path / "dask" / f"{name}.json")
        assert all(ca.arrays[k].tobytes() == cb.arrays[k].tobytes() for k in ca.arrays)
    ma = read_manifest(tmp_path / "pool")["entries"]
    mb = read_manifest(tmp_path / "dask")["entries"]
    assert {k: v["input_sha256"] for k, v in ma.items()} == \
        {k: v["input_sha256"] for k, v in mb.items()}


def test_cli_run_exit_codes_and_table(tmp_path):
    job = write_job(tmp_path)
    cmd = [sys.executable, "-m", "sosdesign.cli", "offline", "run", str(job), "--out",
           str(tmp_path / "s"), "--workers", "0"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "3 task(s): 3 built" in out.stdout
    assert "task" in out.stderr or "small" in out.stderr  # tqdm progress on stderr
    out = subprocess.run(cmd + ["--no-progress"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and "3 skipped" in out.stdout
    bad = write_job(tmp_path, JOB.replace("contraction = 0.995", "contraction = 0.995\n"
                                          "position_bound = -1", 1), "bad.toml")
    out = subprocess.run(cmd[:5] + [str(bad), "--no-progress"], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 2 and "position_bound" in out.stderr
    assert "Traceback" not in out.stderr
    # no output directory anywhere
    out = subprocess.run(cmd[:6] + ["--no-progress"], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 2 and "--out" in out.stderr


def test_infeasible_task_exit_status_1(tmp_path):
    text = JOB.replace("v_bar = 0.005", "v_bar = 0.01").replace(
        "contraction = 0.995", "contraction = 0.99")
    job = write_job(tmp_path, text)
    out = subprocess.run([sys.executable, "-m", "sosdesign.cli", "offline", "run", str(job),
                          "--out", str(tmp_path / "s"), "--workers", "0", "--no-progress"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 1
    assert "infeasible" in out.stderr and "invariance[" in out.stderr
    man = json.loads((tmp_path / "s" / "manifest.json").read_text())
    assert set(man["entries"]) == {"pldi"}


def test_bad_options(tmp_path):
    job = write_job(tmp_path)
    with pytest.raises(SosdesignError, match="--workers"):
        run_job(job, out=tmp_path / "s", workers=-1, progress=False)
    with pytest.raises(SosdesignError, match="--dask"):
        run_job(job, out=tmp_path / "s", dask="nonsense", progress=False, force=True)


def _environment() -> dict:
    return dict(os.environ)


def test_worker_processes_start_single_threaded_and_the_callers_environment_is_restored(
        monkeypatch):
    import multiprocessing

    from sosdesign.offline.worker import single_threaded_workers

    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")  # a user's choice is kept
    with single_threaded_workers():
        ctx = multiprocessing.get_context("spawn")
        with ctx.Pool(1) as pool:
            child = pool.apply(_environment)
    assert child["OPENBLAS_NUM_THREADS"] == "1" and child["RAYON_NUM_THREADS"] == "1"
    assert child["OMP_NUM_THREADS"] == "3"
    assert "OPENBLAS_NUM_THREADS" not in os.environ
    assert os.environ["OMP_NUM_THREADS"] == "3"
