"""What runs in a worker process (process pool or Dask): one task in, file contents out.

:func:`execute_task` takes a plain payload (task spec, job context,
dependency files as bytes) and returns a plain dict: the artifact's two files
(JSON text and npz bytes, exactly as they will be stored) or a failure status
with a one-line message.  Nothing is written by the worker, so a worker that
crashes or is killed cannot leave a half-written store; the main process
checks the hashes again before it writes anything.
"""

from __future__ import annotations

import os
import tempfile
import time
import traceback
from contextlib import contextmanager
from pathlib import Path

from sosdesign.errors import (
    CheckFailedError,
    InfeasibleError,
    InputError,
    SolverError,
    SosdesignError,
)

__all__ = ["execute_task", "artifact_files", "load_artifact", "single_threaded_workers"]

_THREAD_VARS = ("RAYON_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextmanager
def single_threaded_workers():
    """Start worker processes inside this block with one BLAS / OpenMP / Rayon thread each.

    Parallelism comes from the workers.  The variables must be in the
    environment when a worker process starts: numpy's OpenBLAS reads them at
    import, and the forkserver imports numpy before any task runs (measured:
    without this one worker of the Elisa-3 job used 1.9 cores and two workers
    were no faster than one).  Variables the user has set are left alone; the
    previous environment is restored on exit.
    """
    saved = {var: os.environ.get(var) for var in _THREAD_VARS}
    for var in _THREAD_VARS:
        os.environ.setdefault(var, "1")
    try:
        yield
    finally:
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value


def artifact_files(artifact, name: str) -> tuple[str, str, bytes]:
    """``(type, json_text, npz_bytes)`` of a built artifact."""
    from sosdesign.certificates.format import Certificate, certificate_to_bytes

    if isinstance(artifact, Certificate):
        if artifact.name != name:
            raise SosdesignError(f"builder returned certificate {artifact.name!r} for task {name!r}")
        j, n = certificate_to_bytes(artifact)
        return "certificate", j, n
    from sosdesign.pldi.library import VertexLibrary, save_library

    if isinstance(artifact, VertexLibrary):
        with tempfile.TemporaryDirectory(prefix="sosdesign-lib-") as d:
            jp, npth = save_library(artifact, Path(d) / name)
            return "pldi_library", jp.read_text(encoding="ascii"), npth.read_bytes()
    raise SosdesignError(f"task {name!r}: builder returned {type(artifact).__name__}, expected a "
                         "Certificate or a VertexLibrary")


def load_artifact(typ: str, name: str, json_text: str, npz_bytes: bytes):
    """Rebuild an artifact from its files (hash-checked)."""
    if typ == "certificate":
        from sosdesign.certificates.format import certificate_from_bytes

        return certificate_from_bytes(json_text, npz_bytes, name)
    if typ == "pldi_library":
        from sosdesign.pldi.library import load_library

        with tempfile.TemporaryDirectory(prefix="sosdesign-lib-") as d:
            (Path(d) / f"{name}.json").write_text(json_text, encoding="ascii")
            (Path(d) / f"{name}.npz").write_bytes(npz_bytes)
            return load_library(Path(d) / name)
    raise SosdesignError(f"unknown artifact type {typ!r}")


def execute_task(payload: dict) -> dict:
    """Build one task; never raises for a task failure (returns a status instead).

    Payload keys: ``target`` (``"module:attr"`` of the task kind), ``spec``
    (name, kind, params, deps, source, group), ``job`` (JobContext fields),
    ``deps`` (name -> ``{"type", "json", "npz"}``).

    Returns
    -------
    dict
        ``{"name", "status", "message", "seconds", "type", "json", "npz", "pid"}``
        with ``status`` in ``ok``, ``infeasible``, ``solver``, ``check_failed``,
        ``input``, ``error``.
    """
    from .registry import JobContext, TaskSpec, load_task_kind

    # one thread per task: parallelism comes from the workers (Clarabel's faer backend would
    # otherwise start a thread per core in every worker and the workers would fight for cores)
    for var in _THREAD_VARS:
        os.environ.setdefault(var, "1")
    t0 = time.perf_counter()
    spec_d = payload["spec"]
    name = spec_d["name"]
    out = {"name": name, "status": "error", "message": "", "seconds": 0.0, "type": None,
           "json": None, "npz": None, "pid": os.getpid()}
    try:
        kind = load_task_kind(payload["target"])
        spec = TaskSpec(name, spec_d["kind"], spec_d["params"], tuple(spec_d["deps"]),
                        spec_d.get("source", ""), spec_d.get("group", ""))
        job = JobContext(**payload["job"])
        deps = {d: load_artifact(v["type"], d, v["json"], v["npz"])
                for d, v in payload.get("deps", {}).items()}
        artifact = kind.build(spec, job, deps)
        typ, j, n = artifact_files(artifact, name)
        if typ != kind.output:
            raise SosdesignError(f"task kind {kind.kind!r} declares output {kind.output!r} but "
                                 f"built a {typ}")
        out.update(status="ok", type=typ, json=j, npz=n)
    except InfeasibleError as exc:
        out.update(status="infeasible", message=str(exc))
    except SolverError as exc:
        out.update(status="solver", message=str(exc))
    except CheckFailedError as exc:
        out.update(status="check_failed", message=str(exc))
    except InputError as exc:
        out.update(status="input", message=str(exc))
    except Exception as exc:  # a bug or crash inside a builder: report, keep the run going
        tb = traceback.extract_tb(exc.__traceback__)
        loc = f" at {Path(tb[-1].filename).name}:{tb[-1].lineno}" if tb else ""
        out.update(status="error", message=f"{type(exc).__name__}: {exc}{loc}")
    out["seconds"] = time.perf_counter() - t0
    return out
