"""Known facts about SOS programs, solved by the engine and proved by the rigorous checker."""

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sosdesign.errors import InaccurateError, InfeasibleError, SolverError
from sosdesign.poly import Polynomial, monomials_up_to
from sosdesign.sos import SOSProgram, canonical
from sosdesign.sos.bisect import bisect_parameter


def proved(result) -> bool:
    return all(r.proved for r in result.check().values())


def test_motzkin_is_not_sos():
    with pytest.raises(InfeasibleError) as err:
        canonical.motzkin_is_sos().program.solve()
    assert err.value.status == "PrimalInfeasible"


def test_rosenbrock_4_lower_bound_is_zero():
    problem = canonical.rosenbrock_lower_bound(4)
    result = problem.program.solve()
    assert result.status == "optimal"
    assert abs(result.objective) <= 1e-5


@given(st.integers(1, 3), st.integers(1, 2), st.integers(0, 2), st.integers(0, 10_000))
@settings(max_examples=12, deadline=None)
def test_random_sums_of_squares_are_certified_and_proved(n, degree, extra, seed):
    k = monomials_up_to(n, degree).shape[0]
    p = canonical.random_sos_polynomial(n, k + extra, degree, seed)
    prog = SOSProgram(p.vars)
    prog.add_sos(p)
    result = prog.solve()
    assert result.success
    assert proved(result)


def test_a_gram_matrix_that_no_longer_matches_is_rejected():
    p = canonical.random_sos_polynomial(2, 8, 2, seed=3)
    prog = SOSProgram(p.vars)
    prog.add_sos(p)
    cert = prog.solve().certificates()[0]
    assert cert.check().proved
    # Perturb an off-diagonal entry whose monomial several pairs produce: the
    # checker's correction spreads the mismatch over those pairs and cannot undo it.
    from sosdesign.poly import gram_pairs

    i, j, _, which = gram_pairs(cert.basis)
    counts = np.bincount(which)
    k = next(k for k in range(i.shape[0]) if i[k] != j[k] and counts[which[k]] >= 2)
    big = 100.0 * np.abs(cert.gram).max()
    Q = cert.gram.copy()
    Q[i[k], j[k]] += big
    Q[j[k], i[k]] += big
    tampered = type(cert)(cert.name, cert.vars, cert.polynomial, cert.basis, Q)
    assert not tampered.check().proved


def test_van_der_pol_level_is_below_the_sampled_level_and_within_two_percent():
    problem = canonical.van_der_pol_roa(multiplier_half_degree=1)
    sampled = problem.expected  # min V over sampled points where dV/dt >= 0
    out = bisect_parameter(problem.program, problem.handles["gamma"], 0.0, 5.0, iterations=15)
    assert out.success and len(out.steps) == 15
    assert out.level <= sampled
    assert out.level >= 0.98 * sampled
    assert proved(out.result)


def test_van_der_pol_certificate_holds_on_samples():
    problem = canonical.van_der_pol_roa()
    out = bisect_parameter(problem.program, problem.handles["gamma"], 0.0, 5.0, iterations=12)
    V, Vdot = problem.handles["V"], problem.handles["Vdot"]
    rng = np.random.default_rng(0)
    pts = rng.uniform(-3, 3, size=(200_000, 2))
    inside = pts[(V(pts) <= out.level) & (np.linalg.norm(pts, axis=1) > 1e-3)]
    assert inside.shape[0] > 1000
    assert np.all(Vdot(inside) < 0)


def test_positivstellensatz_on_an_interval():
    (x,) = Polynomial.variables("x")
    prog = SOSProgram(("x",))
    prog.add_nonnegative_on(1.1 - x, ineqs=[1 - x**2])  # 1.1 - x > 0 on [-1, 1]
    assert proved(prog.solve())
    prog = SOSProgram(("x",))
    prog.add_nonnegative_on(0.5 - x, ineqs=[1 - x**2])  # fails at x = 1
    with pytest.raises(SolverError):
        prog.solve()


def test_positivstellensatz_with_an_equality():
    x, y = Polynomial.variables("x", "y")
    circle = x**2 + y**2 - 1  # min of x*y on the unit circle is -1/2
    prog = SOSProgram(("x", "y"))
    m = prog.add_nonnegative_on(x * y + 0.6, eqs=[circle])
    result = prog.solve()
    assert proved(result)
    lam = result.value(m.free[0])
    assert isinstance(lam, Polynomial)
    prog = SOSProgram(("x", "y"))
    prog.add_nonnegative_on(x * y + 0.4, eqs=[circle])
    with pytest.raises(SolverError):
        prog.solve()


def test_sos_matrix():
    (x,) = Polynomial.variables("x")
    prog = SOSProgram(("x",))
    prog.add_sos_matrix([[1 + x**2, x], [x, 1.0]])  # = [1 x; 0 1]^T... det = 1
    assert proved(prog.solve())
    prog = SOSProgram(("x",))
    prog.add_sos_matrix([[1.0, x], [x, 0.5]])  # det = 0.5 - x^2 < 0 for |x| > 0.71
    with pytest.raises(SolverError):
        prog.solve()


def test_lyapunov_lmi_matches_the_lyapunov_equation():
    A = np.array([[-1.0, 2.0], [0.0, -3.0]])
    problem = canonical.lyapunov_lmi(A)
    result = problem.program.solve()
    assert abs(result.objective - problem.expected) <= 1e-6 * abs(problem.expected)


def test_a_failed_solve_has_no_values():
    problem = canonical.rosenbrock_lower_bound(4)
    result = problem.program.solve(raise_on_failure=False, max_iter=2)
    assert not result.success and result.status == "inaccurate"
    assert result.solver_status == "MaxIterations"
    with pytest.raises(SolverError):
        result.value(problem.handles["gamma"])
    with pytest.raises(InaccurateError):
        problem.program.solve(max_iter=2)


def test_parameter_changes_reuse_the_compiled_problem():
    problem = canonical.van_der_pol_roa()
    prog, gamma = problem.program, problem.handles["gamma"]
    compiled = prog.compile()
    prog.set_parameter(gamma, 1.0)
    assert prog.solve().success
    prog.set_parameter(gamma, 50.0)  # far outside the region of attraction
    assert not prog.solve(raise_on_failure=False).success
    assert prog.compile() is compiled


def test_change_of_units_gives_the_same_answer():
    # min of (x - 250)^2 + 3 with x in millimetres equals the metre version
    (x,) = Polynomial.variables("x")
    p_m = (x - 0.25) ** 2 * 1e6 + 3  # in metres, scaled so that values agree
    p_mm = p_m.scale_vars({"x": 1e-3})
    for p, eliminate in itertools.product((p_m, p_mm), (False, True)):
        prog = SOSProgram(("x",), eliminate=eliminate)
        g = prog.new_variable("g")
        prog.add_sos(p - g)
        prog.maximize(g)
        assert abs(prog.solve().objective - 3.0) < 1e-5


@pytest.mark.parametrize("solver", ["clarabel", "scs", "cvxpy"])
def test_canonical_problems_never_get_a_wrong_answer(solver):
    for problem in canonical.all_problems():
        result = problem.program.solve(solver, raise_on_failure=False)
        if problem.expected == "infeasible":
            assert result.status == "infeasible", problem.name
        elif not result.success:
            # An honest failure is allowed for first-order solvers, never a wrong answer.
            assert solver != "clarabel", f"{problem.name}: {result.solver_status}"
            assert result.status in ("inaccurate", "error")
        elif problem.expected != "feasible":
            assert abs(result.objective - problem.expected) <= 1e-5 * max(1, abs(problem.expected))


def test_motzkin_times_quadratic_is_sos_and_its_certificate_is_proved():
    # (x^2 + y^2 + 1) M is SOS (explicit 5-square identity); M vanishes at (+-1, +-1),
    # so the Gram basis is facially reduced by those points before solving.
    problem = canonical.motzkin_times_quadratic(zeros=True)
    result = problem.program.solve()
    assert proved(result)
    # Without the reduction every Gram matrix is singular and the float answer is no proof.
    unreduced = canonical.motzkin_times_quadratic(zeros=False).program.solve()
    assert unreduced.success and not proved(unreduced)


# ---------------------------------------------------------------- private-entry elimination
@pytest.mark.parametrize("solver", ["clarabel", "scs"])
def test_elimination_replays_the_canonical_problems(solver):
    for problem in canonical.all_problems():
        problem.program.eliminate = True
        result = problem.program.solve(solver, raise_on_failure=False)
        if problem.expected == "infeasible":
            assert result.status == "infeasible", problem.name
        elif not result.success:
            assert solver != "clarabel", f"{problem.name}: {result.solver_status}"
        elif problem.expected != "feasible":
            assert abs(result.objective - problem.expected) <= 1e-5 * max(1, abs(problem.expected))


def test_elimination_removes_every_coefficient_match_of_a_plain_sos_bound():
    # p - gamma = z^T Q z: each monomial's row has a Gram entry of its own, so every
    # equality goes (Rosenbrock n=4: 46 monomials, 66 Gram entries + gamma).
    problem = canonical.rosenbrock_lower_bound(4)
    problem.program.eliminate = True
    st = problem.program.stats()
    assert st["eliminated"] == 46 and st["equality_rows"] == 0
    assert st["variables"] == 67 - 46


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 3))
def test_eliminated_solve_gives_proved_certificates_and_the_same_bound(seed, n):
    p = canonical.random_sos_polynomial(n, squares=n + 3, degree=2, seed=seed)
    feasibility = SOSProgram(p.vars, eliminate=True)
    feasibility.add_sos(p)
    assert all(v.proved for v in feasibility.solve().check().values())
    bounds = []
    for eliminate in (False, True):
        prog = SOSProgram(p.vars, eliminate=eliminate)
        gamma = prog.new_variable("gamma")
        prog.add_sos(p - gamma)
        prog.maximize(gamma)
        bounds.append(prog.solve().objective)
    assert abs(bounds[1] - bounds[0]) <= 1e-6 * max(1.0, abs(bounds[0]))


def test_elimination_keeps_a_level_bisection_parametric():
    levels = []
    for eliminate in (False, True):
        problem = canonical.van_der_pol_roa(multiplier_half_degree=1, reference=False)
        problem.program.eliminate = eliminate
        out = bisect_parameter(problem.program, problem.handles["gamma"], 0.0, 5.0, iterations=15)
        levels.append(out.level)
    assert levels[0] == levels[1]


def test_a_crashing_solver_is_a_solver_error_not_an_answer(monkeypatch):
    import clarabel

    class PanicException(BaseException):  # what pyo3 raises for a Rust panic
        pass

    def panics(*args, **kwargs):
        raise PanicException("attempt to subtract with overflow")

    monkeypatch.setattr(clarabel, "DefaultSolver", panics)
    problem = canonical.univariate_minimum()
    result = problem.program.solve(raise_on_failure=False)
    assert not result.success and result.status == "error"
    assert result.solver_status.startswith("panic")
    with pytest.raises(SolverError, match="panic"):
        problem.program.solve()
