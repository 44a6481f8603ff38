"""SOS engine benchmark: build vs solver time on a fixed suite (prints a table).

    .venv/bin/python benchmarks/sos_bench.py [--solver clarabel] [--quick]

Columns: ``build`` is everything but the solver (polynomial algebra, Gram
bases, sparse coefficient matching, conic data, result mapping); ``solver`` is
the time the solver itself reports; ``overhead`` is ``(total - solver)/solver``.
Status is the solver's own word (``AlmostSolved`` is shown as such).
Each row is run ``--repeat`` times (rows over 5 s once), round robin over the
rows, and the fastest run is shown, as ``timeit`` does: other load on the
machine only ever adds time.
Rows marked ``elim all`` eliminate every private Gram entry
(``SOSProgram(eliminate="all")``, :mod:`sosdesign.sos.eliminate`); the others
use the defaults (``eliminate="singletons"``: only entries fixed to a constant).
"""

from __future__ import annotations

import argparse
import time

from sosdesign.sos import SOSProgram, canonical
from sosdesign.sos.bisect import bisect_parameter


def _tag(eliminate):
    return "" if eliminate is None else f", elim {eliminate}"


def rosenbrock_row(n, basis, solver, eliminate=None):
    t0 = time.perf_counter()
    problem = canonical.rosenbrock_lower_bound(n, basis=basis)
    if eliminate is not None:
        problem.program.eliminate = eliminate
    res = problem.program.solve(solver, raise_on_failure=False)
    total = time.perf_counter() - t0
    return (f"Rosenbrock n={n} ({basis}{_tag(eliminate)})", total, res.solve_time,
            res.objective, res.solver_status, problem.program.stats()["largest_psd"])


def random_row(n, solver, eliminate=None):
    t0 = time.perf_counter()
    p = canonical.random_sos_polynomial(n, squares=5, degree=3, seed=0)
    prog = SOSProgram(p.vars, name=f"random{n}")
    if eliminate is not None:
        prog.eliminate = eliminate
    prog.add_sos(p)
    res = prog.solve(solver, raise_on_failure=False)
    total = time.perf_counter() - t0
    return (f"random SOS n={n} (5 sq, deg 3{_tag(eliminate)})", total, res.solve_time, None,
            res.solver_status, prog.stats()["largest_psd"])


def vdp_row(solver, eliminate=None):
    t0 = time.perf_counter()
    problem = canonical.van_der_pol_roa(multiplier_half_degree=1, reference=False)
    if eliminate is not None:
        problem.program.eliminate = eliminate
    out = bisect_parameter(problem.program, problem.handles["gamma"], 0.0, 5.0, iterations=15,
                           solver=solver)
    total = time.perf_counter() - t0
    statuses = {s.solver_status for s in out.steps}
    return (f"Van der Pol level, 15 SDPs{_tag(eliminate)}", total, out.solve_time, out.level,
            "/".join(sorted(statuses)), problem.program.stats()["largest_psd"])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--solver", default="clarabel")
    ap.add_argument("--quick", action="store_true", help="skip random SOS n=6 (about 60 s)")
    ap.add_argument("--repeat", type=int, default=21, help="runs per row; the fastest is shown")
    args = ap.parse_args()

    specs = [(rosenbrock_row, (n, "newton", args.solver)) for n in (4, 6, 8)]
    specs += [(rosenbrock_row, (n, "newton", args.solver, "all")) for n in (4, 6, 8)]
    specs += [(rosenbrock_row, (n, "full", args.solver)) for n in (4, 6, 8)]
    specs += [(random_row, (4, args.solver, e)) for e in (None, "all")]
    if not args.quick:
        specs += [(random_row, (6, args.solver, e)) for e in (None, "all")]
    specs += [(vdp_row, (args.solver, e)) for e in (None, "all")]

    # Warm-up: first solver call pays for loading the extension.
    canonical.univariate_minimum().program.solve(args.solver)
    # Round robin over the rows (every row sees the same machine state), fastest run kept.
    runs = [[fn(*a)] for fn, a in specs]
    for _ in range(args.repeat - 1):
        for k, (fn, a) in enumerate(specs):
            if runs[k][0][1] < 5.0:
                runs[k].append(fn(*a))
    rows = [min(r, key=lambda row: row[1]) for r in runs]
    head = (f"{'problem':<38} {'psd':>4} {'build s':>9} {'solver s':>9} {'total s':>9} "
            f"{'overhead':>8} {'objective':>12}  status")
    print(head)
    print("-" * len(head))
    for name, total, solve, obj, status, psd in rows:
        total, solve = float(total), float(solve)
        build = total - solve
        ov = build / solve if solve > 0 else float("nan")
        objs = f"{obj:12.3e}" if obj is not None else f"{'-':>12}"
        print(f"{name:<38} {psd:>4} {build:9.4f} {solve:9.4f} {total:9.4f} {ov:8.2f} {objs}  "
              f"{status}")


if __name__ == "__main__":
    main()
