"""Conic solver back-ends: Clarabel (default), SCS, and any solver through cvxpy.

Each back-end takes :class:`~sosdesign.sos.conic.ConicData` and returns a
:class:`RawSolution` whose ``status`` is normalised to one of

``"optimal"``
    the solver reached its tolerances; the only status treated as an answer;
``"infeasible"`` / ``"unbounded"``
    a clean (primal / dual) infeasibility certificate;
``"inaccurate"``
    stopped early or almost solved (``AlmostSolved``, ``AlmostPrimalInfeasible``,
    ``MaxIterations``, ``NumericalError``, ``InsufficientProgress``, SCS's
    ``solved_inaccurate``...): never an answer;
``"error"``
    anything else, including a solver that crashed (Clarabel's Rust panics
    arrive as pyo3's ``PanicException``, a ``BaseException``; they are caught
    and reported as ``SolverError`` / an unsuccessful result).

``solver_status`` keeps the solver's own word for reports.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from .conic import ConicData

SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class RawSolution:
    status: str
    solver_status: str
    x: np.ndarray | None
    solve_time: float
    iterations: int
    s: np.ndarray | None = None  # the cone slacks (Gram matrices as the solver certified them)


class ClarabelBackend:
    """Clarabel called through its own Python API (no modelling layer).

    Default settings for SOS programs (``DEFAULTS``): dynamic regularisation
    off and the ``faer`` factorisation.  With Clarabel 0.11's own defaults the
    Rosenbrock lower bounds (whose optimal Gram matrices are singular) stop as
    ``AlmostSolved``; with these they reach ``Solved`` (measured on the
    canonical problems of :mod:`sosdesign.sos.canonical`).  Any setting can be
    overridden per solve.
    """

    name = "clarabel"
    DEFAULTS = {"dynamic_regularization_enable": False, "direct_solve_method": "faer"}
    _STATUS = {
        "Solved": "optimal",
        "PrimalInfeasible": "infeasible",
        "DualInfeasible": "unbounded",
    }

    def solve(self, data: ConicData, **settings) -> RawSolution:
        import clarabel

        cones = []
        for c in data.cones:
            if c.kind == "zero":
                cones.append(clarabel.ZeroConeT(c.dim))
            elif c.kind == "nonneg":
                cones.append(clarabel.NonnegativeConeT(c.dim))
            elif c.kind == "psd":
                cones.append(clarabel.PSDTriangleConeT(c.size))
        s = clarabel.DefaultSettings()
        s.verbose = False
        for key, value in {**self.DEFAULTS, **settings}.items():
            if not hasattr(s, key):
                raise InputError(f"unknown Clarabel setting {key!r}")
            setattr(s, key, value)
        n = data.n
        P = sp.csc_matrix((n, n))
        try:
            solver = clarabel.DefaultSolver(P, data.c, data.A, data.b, cones, s)
            sol = solver.solve()
        except (KeyboardInterrupt, SystemExit, GeneratorExit):
            raise
        except BaseException as exc:  # noqa: BLE001 - a Rust panic is pyo3's PanicException
            # Clarabel panics on some badly conditioned data: a solver failure ("error"),
            # reported like any other, never an answer and never an uncaught BaseException.
            return RawSolution("error", f"panic: {exc}".splitlines()[0][:200], None, 0.0, 0)
        raw = str(sol.status)
        status = self._STATUS.get(raw, "inaccurate" if raw.startswith("Almost") or raw in (
            "MaxIterations", "MaxTime", "NumericalError", "InsufficientProgress") else "error")
        x = np.asarray(sol.x, dtype=float) if status == "optimal" else None
        slack = np.asarray(sol.s, dtype=float) if status == "optimal" else None
        return RawSolution(status, raw, x, float(sol.solve_time), int(sol.iterations), slack)


class SCSBackend:
    """SCS (first-order; lower accuracy) through its own Python API."""

    name = "scs"

    def solve(self, data: ConicData, **settings) -> RawSolution:
        import scs

        # SCS wants PSD blocks as the lower triangle by column (= our upper triangle by row).
        perm = np.arange(data.A.shape[0])
        row = 0
        zdim = ldim = 0
        psd = []
        for c in data.cones:
            if c.kind == "psd":
                k = c.size
                iu, ju = np.triu_indices(k)  # row-major upper == column-major lower
                # (i, j) sits at j(j+1)/2 + i in Clarabel's upper-by-column order.
                perm[row : row + c.dim] = row + ju * (ju + 1) // 2 + iu
                psd.append(k)
            elif c.kind == "zero":
                zdim += c.dim
            else:
                ldim += c.dim
            row += c.dim
        A = data.A.tocsr()[perm].tocsc()
        b = data.b[perm]
        opts = {"verbose": False, "eps_abs": 1e-8, "eps_rel": 1e-8, "max_iters": 100_000}
        opts.update(settings)
        cone = {"z": zdim, "l": ldim, "s": psd}
        t0 = time.perf_counter()
        solver = scs.SCS({"A": A, "b": b, "c": data.c}, cone, **opts)
        sol = solver.solve()
        info = sol["info"]
        raw = str(info["status"])
        val = int(info["status_val"])
        status = {1: "optimal", -2: "infeasible", -1: "unbounded"}.get(
            val, "inaccurate" if val in (2, -6, -7) else "error"
        )
        x = np.asarray(sol["x"], dtype=float) if status == "optimal" else None
        slack = None
        if status == "optimal":
            slack = np.empty(A.shape[0])
            slack[perm] = np.asarray(sol["s"], dtype=float)
        solve_time = float(info.get("solve_time", (time.perf_counter() - t0) * 1e3)) / 1e3
        return RawSolution(status, raw, x, solve_time, int(info.get("iter", 0)), slack)


class CvxpyBackend:
    """The same conic data posed to cvxpy (one sparse constant matrix per cone; no
    scalar expression trees), for cvxpy's solvers: ``cvxpy`` = cvxpy + Clarabel,
    ``cvxpy:SCS`` etc."""

    def __init__(self, solver: str = "CLARABEL"):
        self.solver = solver
        self.name = f"cvxpy:{solver.lower()}"

    def solve(self, data: ConicData, **settings) -> RawSolution:
        import cvxpy as cp

        x = cp.Variable(data.n)
        cons = []
        row = 0
        A = data.A.tocsr()
        for c in data.cones:
            Ab = A[row : row + c.dim]
            bb = data.b[row : row + c.dim]
            s = bb - Ab @ x
            if c.kind == "zero":
                cons.append(s == 0)
            elif c.kind == "nonneg":
                cons.append(s >= 0)
            else:
                k = c.size
                # svec (upper by column, scaled) -> vec(M) column-major.
                rows_, cols_, vals_ = [], [], []
                p = 0
                for j in range(k):
                    for i in range(j + 1):
                        w = 1.0 if i == j else 1.0 / SQRT2
                        rows_.append(i + j * k)
                        cols_.append(p)
                        vals_.append(w)
                        if i != j:
                            rows_.append(j + i * k)
                            cols_.append(p)
                            vals_.append(w)
                        p += 1
                T = sp.csr_matrix((vals_, (rows_, cols_)), shape=(k * k, c.dim))
                M = cp.reshape(T @ s, (k, k), order="F")
                cons.append(0.5 * (M + M.T) >> 0)
            row += c.dim
        prob = cp.Problem(cp.Minimize(data.c @ x), cons)
        if self.solver == "CLARABEL":
            settings = {**ClarabelBackend.DEFAULTS, **settings}
        t0 = time.perf_counter()
        prob.solve(solver=self.solver, **settings)
        wall = time.perf_counter() - t0
        raw = str(prob.status)
        status = {"optimal": "optimal", "infeasible": "infeasible", "unbounded": "unbounded"}.get(
            raw, "inaccurate" if "inaccurate" in raw else "error"
        )
        xv = np.asarray(x.value, dtype=float) if status == "optimal" else None
        st = prob.solver_stats
        solve_time = float(st.solve_time) if st and st.solve_time is not None else wall
        iters = int(st.num_iters) if st and st.num_iters is not None else 0
        return RawSolution(status, raw, xv, solve_time, iters)


def get_solver(name: str):
    """Back-end by name: ``clarabel`` (default), ``scs``, ``cvxpy`` or ``cvxpy:SOLVER``."""
    key = name.lower()
    if key == "clarabel":
        return ClarabelBackend()
    if key == "scs":
        return SCSBackend()
    if key == "cvxpy":
        return CvxpyBackend("CLARABEL")
    if key.startswith("cvxpy:"):
        return CvxpyBackend(name.split(":", 1)[1].upper())
    raise InputError(f"unknown solver {name!r} (clarabel, scs, cvxpy, cvxpy:NAME)")


SOLVERS = ("clarabel", "scs", "cvxpy")
