"""``sosdesign offline run``: execute a job's tasks into a certificate store.

* **Skipping** -- every task has an *input hash* (:func:`input_hash`: kind,
  builder version, name, parameters after defaults, model, limits, and the
  content hashes of the outputs it depends on).  A task whose manifest entry
  has the same input hash and whose output file still carries the recorded
  content hash is skipped (``--force`` rebuilds everything).
* **Scheduling** -- tasks are submitted as soon as their dependencies are
  available, to a local process pool (``workers``, default all cores;
  ``forkserver`` processes with the builders preloaded) or to Dask
  (``dask="local"`` starts a ``LocalCluster``; ``dask="tcp://host:port"``
  connects to a scheduler).  Workers return file contents, the main process
  writes them, so the results are the same either way (same payload hash).
* **Safety** -- each result is checked (content hash, and for certificates the
  kind's rigorous verifier against the store) *before* it is written; files are
  written under temporary names and renamed; the manifest is rewritten
  atomically after every result.  A failed, infeasible or crashed task writes
  nothing, leaves the previous version of its output (if any) in place, lets
  the other tasks finish, and makes the run's exit status non-zero.  Tasks
  that depend on a failed task are reported as ``blocked``.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import sys
import time
from concurrent.futures.process import BrokenProcessPool
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path

from sosdesign import __version__
from sosdesign.certificates.format import SCHEMA_VERSION, sha256_json, write_certificate_files
from sosdesign.certificates.store import read_manifest, stored_hash, write_manifest
from sosdesign.errors import CertificateError, InputError

from .job import Job, load_job
from .registry import TaskSpec, task_kind, task_kind_path
from .worker import execute_task, load_artifact, single_threaded_workers

__all__ = ["TaskResult", "RunReport", "run_job", "input_hash", "OK_STATUSES"]

OK_STATUSES = ("built", "skipped")


@dataclass
class TaskResult:
    """Outcome of one task: ``built``, ``skipped``, ``infeasible``, ``solver``,
    ``check_failed``, ``input``, ``error``, ``crashed`` or ``blocked``."""

    name: str
    kind: str
    status: str
    message: str = ""
    seconds: float = 0.0
    content_sha256: str = ""
    payload_sha256: str = ""
    input_sha256: str = ""

    @property
    def ok(self) -> bool:
        return self.status in OK_STATUSES


@dataclass
class RunReport:
    out: Path
    results: list = field(default_factory=list)
    seconds: float = 0.0
    executor: str = ""

    @property
    def ok(self) -> bool:
        return all(r.ok for r in self.results)

    def by_status(self, status: str) -> list[TaskResult]:
        return [r for r in self.results if r.status == status]

    def table(self) -> str:
        head = ("task", "kind", "status", "seconds", "message")
        body = [(r.name, r.kind, r.status, f"{r.seconds:.2f}", r.message) for r in self.results]
        w = [max([len(h)] + [len(b[i]) for b in body]) for i, h in enumerate(head[:-1])]
        lines = ["  ".join(h.ljust(x) for h, x in zip(head[:-1], w, strict=True)) + "  message",
                 "  ".join("-" * x for x in w) + "  -------"]
        lines += ["  ".join(c.ljust(x) for c, x in zip(b[:-1], w, strict=True)) + "  " + b[-1]
                  for b in body]
        n = {s: len(self.by_status(s)) for s in ("built", "skipped")}
        bad = len(self.results) - n["built"] - n["skipped"]
        lines.append("")
        lines.append(f"{len(self.results)} task(s): {n['built']} built, {n['skipped']} skipped, "
                     f"{bad} failed -> {self.out} [{self.seconds:.1f} s, {self.executor}]")
        return "\n".join(lines)


def input_hash(spec: TaskSpec, job: Job, dep_hashes: dict) -> str:
    """Hash of everything the task's output depends on (see the module docstring)."""
    kind = task_kind(spec.kind)
    return sha256_json({
        "kind": spec.kind,
        "builder_version": kind.version,
        "schema_version": SCHEMA_VERSION,
        "name": spec.name,
        "params": dict(spec.params),
        "model": dict(job.context.model),
        "limits": dict(job.context.limits),
        "deps": {d: dep_hashes[d] for d in spec.deps},
    })


def _up_to_date(entry, out: Path, ih: str) -> bool:
    if not entry or entry.get("input_sha256") != ih:
        return False
    files = entry.get("files") or []
    if not files or not all((out / f).exists() for f in files):
        return False
    return stored_hash(out / files[0]) == entry.get("content_sha256")


def _payload(spec: TaskSpec, job: Job, out: Path, manifest: dict) -> dict:
    deps = {}
    for d in spec.deps:
        e = manifest["entries"][d]
        deps[d] = {"type": e["type"], "json": (out / e["files"][0]).read_text(encoding="ascii"),
                   "npz": (out / e["files"][1]).read_bytes()}
    c = job.context
    return {
        "target": task_kind_path(spec.kind),
        "spec": {"name": spec.name, "kind": spec.kind, "params": dict(spec.params),
                 "deps": list(spec.deps), "source": spec.source, "group": spec.group},
        "job": {"name": c.name, "file": c.file, "sha256": c.sha256, "model": dict(c.model),
                "limits": dict(c.limits)},
        "deps": deps,
    }


def _check_and_write(res: dict, spec: TaskSpec, out: Path) -> tuple[str, str]:
    """Check a worker's files and write them into the store; returns (content, payload) hashes."""
    name, typ = spec.name, res["type"]
    art = load_artifact(typ, name, res["json"], res["npz"])  # hashes checked
    if typ == "certificate":
        from sosdesign.certificates.kinds import get_kind

        object.__setattr__(art, "origin", out / f"{name}.json")  # references resolve in the store
        bad = [r for r in get_kind(art.kind).verify(art) if r.passed is False]
        if bad:
            raise CertificateError(f"{name}: rigorous check {bad[0].check!r} failed: "
                                   f"{bad[0].detail}")
        content, payload = art.content_sha256, art.payload_sha256
    else:
        from sosdesign.pldi.library import library_hash

        content = payload = library_hash(art)
    write_certificate_files(res["json"], res["npz"], out, name)
    if stored_hash(out / f"{name}.json") != content:  # pragma: no cover - disk trouble
        raise CertificateError(f"{out / name}.json: written file does not carry the expected hash")
    return content, payload


class _Pool:
    """Process pool with crash isolation (a dead worker breaks the pool; rebuild it)."""

    def __init__(self, workers: int):
        self.workers = workers
        self.ctx = multiprocessing.get_context("forkserver")
        try:
            self.ctx.set_forkserver_preload(["sosdesign.offline.worker",
                                             "sosdesign.synthesis.terminal", "sosdesign.sos"])
        except Exception:  # pragma: no cover
            pass
        self.pool = self._new()

    def _new(self):
        return cf.ProcessPoolExecutor(max_workers=self.workers, mp_context=self.ctx)

    def submit(self, payload):
        try:
            return self.pool.submit(execute_task, payload)
        except BrokenProcessPool:
            self.pool.shutdown(wait=False, cancel_futures=True)
            self.pool = self._new()
            return self.pool.submit(execute_task, payload)

    def wait(self, futures):
        done, _ = cf.wait(futures, return_when=cf.FIRST_COMPLETED)
        return done

    @staticmethod
    def result(fut):
        return fut.result()

    def isolated(self, payload) -> dict | None:
        """Run one payload in a fresh single-worker pool; None if it crashes again."""
        with cf.ProcessPoolExecutor(max_workers=1, mp_context=self.ctx) as p:
            try:
                return p.submit(execute_task, payload).result()
            except BrokenProcessPool:
                return None

    def close(self):
        self.pool.shutdown(wait=True, cancel_futures=True)

    broken = (BrokenProcessPool,)


class _Dask:
    def __init__(self, address: str, workers: int):
        try:
            from distributed import Client, LocalCluster
        except ImportError as exc:  # pragma: no cover
            raise InputError(f"--dask: dask.distributed is not installed ({exc})") from None
        self.cluster = None
        if address == "local":
            self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                        dashboard_address=None)
            self.client = Client(self.cluster)
        elif address == "local-threads":  # in-process workers (tests)
            self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=False,
                                        dashboard_address=None)
            self.client = Client(self.cluster)
        else:
            if not address.startswith(("tcp://", "tls://", "inproc://", "ucx://", "ws://")):
                raise InputError(f"--dask: expected 'local' or a scheduler address like "
                                 f"tcp://host:8786, got {address!r}")
            try:
                self.client = Client(address, timeout=10)
            except (OSError, TimeoutError) as exc:
                raise InputError(f"--dask: cannot reach the scheduler at {address} ({exc})") \
                    from None

    def submit(self, payload):
        return self.client.submit(execute_task, payload, pure=False)

    def wait(self, futures):
        from distributed import wait

        done, _ = wait(list(futures), return_when="FIRST_COMPLETED")
        return done

    @staticmethod
    def result(fut):
        return fut.result()

    def isolated(self, payload):
        return None

    def close(self):
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    @property
    def broken(self):
        from distributed.scheduler import KilledWorker

        return (KilledWorker,)


class _Inline:
    """Run in the calling process (``workers=0``; debugging and tests)."""

    def submit(self, payload):
        f = cf.Future()
        f.set_result(execute_task(payload))
        return f

    def wait(self, futures):
        return set(futures)

    @staticmethod
    def result(fut):
        return fut.result()

    def isolated(self, payload):
        return None

    def close(self):
        pass

    broken = ()


def _progress(total: int, desc: str, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="task", file=sys.stderr, leave=True,
                dynamic_ncols=True)


def run_job(job, *, out=None, workers: int | None = None, dask: str | None = None,
            force: bool = False, progress: bool = True) -> RunReport:
    """Run a job (a :class:`~sosdesign.offline.job.Job` or a path) into a store.

    Parameters
    ----------
    job : Job or str or Path
    out : str or Path, optional
        Store directory (default ``[job] out``).
    workers : int, optional
        Worker processes (default ``os.cpu_count()``; ``0`` runs in this process).
    dask : str, optional
        ``"local"`` (LocalCluster of ``workers`` processes), ``"local-threads"``
        (in-process workers) or a scheduler address.
    force : bool
        Rebuild tasks even if their input hash is unchanged.
    progress : bool
        Show a tqdm progress bar on standard error.

    Returns
    -------
    RunReport
        ``report.ok`` is False if any task did not build.

    Raises
    ------
    InputError
        Bad job file or options (nothing is run).
    """
    t_start = time.perf_counter()
    if not isinstance(job, Job):
        job = load_job(job)
    if out is None:
        if job.out is None:
            raise InputError(f"{job.path}: no output directory: give --out DIR or [job] out")
        out = job.out
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out: {out} exists and is not a directory")
    if workers is None:
        workers = os.cpu_count() or 1
    if not isinstance(workers, int) or workers < 0:
        raise InputError(f"--workers: need a non-negative integer, got {workers!r}")
    out.mkdir(parents=True, exist_ok=True)
    manifest = read_manifest(out)
    manifest["job"] = {"name": job.name, "file": str(job.path), "sha256": job.context.sha256}
    report = RunReport(out)
    results: dict[str, TaskResult] = {}
    hashes: dict[str, str] = {}
    pending = list(job.tasks)
    bar = _progress(len(pending), job.name, progress)

    def finish(r: TaskResult):
        results[r.name] = r
        if bar is not None:
            bar.set_postfix_str(f"{r.name}: {r.status}", refresh=False)
            bar.update(1)

    # decide skips first (cheap, no executor needed if everything is up to date)
    executor = None
    running: dict = {}
    suspects: list = []
    threads = ExitStack()
    threads.enter_context(single_threaded_workers())  # workers start inside (see there)
    try:
        while pending or running or suspects:
            progressed = False
            for spec in list(pending):
                failed_dep = next((d for d in spec.deps if d in results and not results[d].ok),
                                  None)
                if failed_dep is not None:
                    pending.remove(spec)
                    finish(TaskResult(spec.name, spec.kind, "blocked",
                                      f"needs {failed_dep!r}, which did not build"))
                    progressed = True
                    continue
                if not all(d in hashes for d in spec.deps):
                    continue
                ih = input_hash(spec, job, hashes)
                entry = manifest["entries"].get(spec.name)
                pending.remove(spec)
                progressed = True
                if not force and _up_to_date(entry, out, ih):
                    hashes[spec.name] = entry["content_sha256"]
                    finish(TaskResult(spec.name, spec.kind, "skipped", "input unchanged", 0.0,
                                      entry["content_sha256"], entry.get("payload_sha256", ""),
                                      ih))
                    continue
                if executor is None:
                    if dask:
                        executor = _Dask(dask, max(workers, 1))
                        report.executor = f"dask {dask}"
                    elif workers == 0:
                        executor = _Inline()
                        report.executor = "inline"
                    else:
                        executor = _Pool(workers)
                        report.executor = f"{workers} process(es)"
                payload = _payload(spec, job, out, manifest)
                running[executor.submit(payload)] = (spec, ih, payload)
            if not running:
                if suspects:
                    spec, ih, payload = suspects.pop(0)
                    res = executor.isolated(payload)
                    _handle(res, spec, ih, out, manifest, hashes, finish)
                    continue
                if pending and not progressed:  # pragma: no cover - cycles are refused earlier
                    for spec in pending:
                        finish(TaskResult(spec.name, spec.kind, "blocked", "unresolvable"))
                    pending.clear()
                continue
            for fut in executor.wait(running):
                spec, ih, payload = running.pop(fut)
                try:
                    res = executor.result(fut)
                except executor.broken:
                    suspects.append((spec, ih, payload))
                    continue
                except Exception as exc:  # a scheduler-side failure of this task
                    res = {"status": "error", "message": f"{type(exc).__name__}: {exc}",
                           "seconds": 0.0}
                _handle(res, spec, ih, out, manifest, hashes, finish)
    finally:
        if executor is not None:
            executor.close()
        threads.close()
        if bar is not None:
            bar.close()
    if not report.executor:
        report.executor = "nothing to run"
    report.results = [results[s.name] for s in job.tasks]
    report.seconds = time.perf_counter() - t_start
    return report


def _handle(res, spec, ih, out, manifest, hashes, finish):
    if res is None:
        finish(TaskResult(spec.name, spec.kind, "crashed",
                          "the worker process died while building this task", 0.0, "", "", ih))
        return
    if res["status"] != "ok":
        finish(TaskResult(spec.name, spec.kind, res["status"], res["message"],
                          res.get("seconds", 0.0), "", "", ih))
        return
    try:
        content, payload = _check_and_write(res, spec, out)
    except (CertificateError, OSError) as exc:
        finish(TaskResult(spec.name, spec.kind, "check_failed", str(exc),
                          res.get("seconds", 0.0), "", "", ih))
        return
    hashes[spec.name] = content
    kind = task_kind(spec.kind)
    manifest["entries"][spec.name] = {
        "type": res["type"],
        "kind": _cert_kind(out, spec.name) or spec.kind,
        "files": [f"{spec.name}.json", f"{spec.name}.npz"],
        "content_sha256": content,
        "payload_sha256": payload,
        "input_sha256": ih,
        "task": spec.group or spec.name,
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "builder_version": kind.version,
        "package_version": __version__,
        "seconds": round(float(res.get("seconds", 0.0)), 3),
    }
    write_manifest(out, manifest)
    finish(TaskResult(spec.name, spec.kind, "built", "", res.get("seconds", 0.0), content,
                      payload, ih))


def _cert_kind(out: Path, name: str) -> str | None:
    import json

    try:
        doc = json.loads((out / f"{name}.json").read_text(encoding="ascii"))
    except (OSError, ValueError):
        return None
    k = doc.get("kind")
    return "pldi_library" if k == "pldi-vertex-library" else k
