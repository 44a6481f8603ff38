"""Exact polynomial recasting: unicycle, dynamic model, generic terms, refusals."""

import concurrent.futures as cf
import multiprocessing

import numpy as np
import pytest
import sympy as sp

from sosdesign.errors import InputError, RecastError
from sosdesign.models import dynamic_model, thesis_equations_1_24, unicycle_model
from sosdesign.recast import RecastSystem, recast, recast_model

RNG = np.random.default_rng(11)
N = 4000


def _close(a, b, tol=1e-12):
    a, b = np.asarray(a), np.asarray(b)
    return np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b))) <= tol


@pytest.fixture(scope="module")
def uni():
    return recast_model(unicycle_model())


@pytest.fixture(scope="module")
def dyn():
    return recast_model(dynamic_model())


def test_unicycle_structure(uni):
    assert isinstance(uni, RecastSystem)
    assert uni.states == ("px", "py", "s", "c")
    assert uni.inputs == ("v", "omega")
    assert uni.original_states == ("px", "py", "theta")
    s, c, v, w = (sp.Symbol(n, real=True) for n in ("s", "c", "v", "omega"))
    assert uni.field_sympy == (c * v, s * v, c * w, -s * w)
    assert uni.equalities_sympy == (s**2 + c**2 - 1,)
    assert dict(uni.back_map)["theta"] == sp.atan2(s, c)
    th = sp.Symbol("theta", real=True)
    assert dict(uni.lifting)["s"] == sp.sin(th) and dict(uni.lifting)["c"] == sp.cos(th)
    assert [t.kind for t in uni.terms] == ["trig"]


def test_dynamic_structure(dyn):
    assert dyn.states == ("px", "py", "v", "s", "c", "omega")
    assert dyn.inputs == ("T_L", "T_R")
    assert len(dyn.equalities_sympy) == 1
    gens = [sp.Symbol(n, real=True) for n in dyn.variables]
    assert all(e.is_polynomial(*gens) for e in dyn.field_sympy)
    assert not dyn.parameters


def _uni_samples(n):
    x = np.column_stack([RNG.uniform(-1, 1, n), RNG.uniform(-1, 1, n), RNG.uniform(-7, 7, n)])
    u = np.column_stack([RNG.uniform(-1, 1, n), RNG.uniform(-3, 3, n)])
    return x, u


def _dyn_samples(n):
    x = np.column_stack(
        [RNG.uniform(-1, 1, n), RNG.uniform(-1, 1, n), RNG.uniform(-0.6, 0.6, n),
         RNG.uniform(-7, 7, n), RNG.uniform(-5, 5, n)]
    )
    return x, RNG.uniform(-2e-3, 2e-3, (n, 2))


def test_unicycle_field_exact_on_manifold(uni):
    m = unicycle_model()
    x, u = _uni_samples(N)
    z = uni.lift(x)
    np.testing.assert_allclose(uni.constraint_residual(z), 0.0, atol=1e-15)
    F = uni.rhs(z, u)
    f = m.rhs(x, u)
    # positions equal the original field; (s, c)' = (cos th, -sin th) * th'
    assert _close(F[:, :2], f[:, :2])
    assert _close(F[:, 2], np.cos(x[:, 2]) * f[:, 2])
    assert _close(F[:, 3], -np.sin(x[:, 2]) * f[:, 2])
    assert uni.lift_error(x, u) <= 1e-12


def test_dynamic_field_exact_on_manifold(dyn):
    m = dynamic_model()
    x, u = _dyn_samples(N)
    z = dyn.lift(x)
    F, f = dyn.rhs(z, u), m.rhs(x, u)
    idx = {n: i for i, n in enumerate(dyn.states)}
    for j, name in enumerate(m.state_names):
        if name != "theta":
            assert _close(F[:, idx[name]], f[:, j]), name
    assert _close(F[:, idx["s"]], np.cos(x[:, 3]) * f[:, 3])
    assert _close(F[:, idx["c"]], -np.sin(x[:, 3]) * f[:, 3])
    assert dyn.lift_error(x, u) <= 1e-9  # absolute; values up to ~600


def test_map_back_recovers_wrapped_angle(uni, dyn):
    x, _ = _uni_samples(N)
    back = uni.unlift(uni.lift(x))
    np.testing.assert_allclose(back[:, :2], x[:, :2], atol=0)
    np.testing.assert_allclose(np.angle(np.exp(1j * (back[:, 2] - x[:, 2]))), 0.0, atol=1e-13)
    assert np.all(np.abs(back[:, 2]) <= np.pi)
    xd, _ = _dyn_samples(100)
    bd = dyn.unlift(dyn.lift(xd))
    np.testing.assert_allclose(np.cos(bd[:, 3]), np.cos(xd[:, 3]), atol=1e-14)


def test_euler_commutes_on_positions_but_leaves_circle(uni):
    m = unicycle_model()
    x, u = _uni_samples(N)
    Ts = 0.4
    lifted_after = uni.lift(m.euler_step(x, u, Ts))
    recast_euler = uni.euler_step(uni.lift(x), u, Ts)
    # positions: Euler of the original then lift == Euler of the recast
    assert _close(recast_euler[:, :2], lifted_after[:, :2])
    # (s, c): the Euler map of the recast variables is NOT on the circle (SPEC §3.4)
    radius2 = recast_euler[:, 2] ** 2 + recast_euler[:, 3] ** 2
    np.testing.assert_allclose(radius2, 1 + (Ts * u[:, 1]) ** 2, rtol=1e-12)
    assert np.max(np.abs(recast_euler[:, 2:] - lifted_after[:, 2:])) > 0.1


def test_dynamic_euler_commutes_except_angle(dyn):
    m = dynamic_model()
    x, u = _dyn_samples(500)
    a = dyn.lift(m.euler_step(x, u))
    b = dyn.euler_step(dyn.lift(x), u)
    keep = [dyn.states.index(n) for n in ("px", "py", "v", "omega")]
    assert _close(b[:, keep], a[:, keep])


def test_polynomial_layer_matches_sympy(uni, dyn):
    for system, (x, u) in ((uni, _uni_samples(200)), (dyn, _dyn_samples(200))):
        z = system.lift(x)
        Z = np.concatenate([z, u], axis=1)
        polys = system.field
        assert all(p.vars == system.variables for p in polys)
        F = np.column_stack([p(Z) for p in polys])
        assert _close(F, system.rhs(z, u))
        (h,) = system.equalities
        assert h.vars == system.states
        np.testing.assert_allclose(h(z), 0.0, atol=1e-14)
    from sosdesign.poly import Polynomial

    assert isinstance(uni.field[0], Polynomial)
    assert uni.field[2].to_sympy().equals(sp.Symbol("c") * sp.Symbol("omega"))


def test_tilted_dynamic_model_is_refused():
    with pytest.raises(RecastError, match=r"sign\(sin\(theta\)\)"):
        recast_model(dynamic_model(tilt=0.1))


def test_thesis_sin_over_abs_sin_is_refused():
    rhs = thesis_equations_1_24()
    xs = [sp.Symbol(n, real=True) for n in ("px", "py", "v", "theta", "omega")]
    us = [sp.Symbol(n, real=True) for n in ("T_L", "T_R")]
    with pytest.raises(RecastError, match=r"Abs\(sin\(theta\)\)") as exc:
        recast(xs, us, rhs)
    assert "d(omega)/dt" in str(exc.value)
    # with phi = 0 the offending term vanishes and (1.24) recasts
    flat = recast(xs, us, [e.subs(sp.Symbol("phi", real=True), 0) for e in rhs])
    assert flat.states == ("px", "py", "v", "s", "c", "omega")
    assert set(flat.parameters) == {"M", "J_W", "R", "D", "J_theta", "b"}
    with pytest.raises(InputError, match="symbolic"):
        flat.field  # noqa: B018 - needs numeric parameters


@pytest.mark.parametrize(
    "bad, fragment",
    [
        ("Abs(x)", "Abs(x)"),
        ("sign(x)*y", "sign(x)"),
        ("Heaviside(x - 1)", "Heaviside"),
        ("Max(x, y)", "Max"),
        ("Piecewise((x, x > 0), (0, True))", "Piecewise"),
        ("sqrt(1 + x**2)", "sqrt"),
        ("log(1 + x**2)", "log"),
        ("atan(x)", "atan"),
        ("2**x", "2**x"),
        ("sin(u)", "inputs"),
        ("x/u", "inputs"),
        ("sin(x + u)", "inputs"),
    ],
)
def test_refusals_name_the_term(bad, fragment):
    with pytest.raises(RecastError) as exc:
        recast(["x", "y"], ["u"], [bad, "u"])
    assert fragment in str(exc.value)


def test_whirling_pendulum_appendix_example():
    # (A.22) -> (A.24)-(A.26) with all parameters 1 and g = 10
    r = recast(["x1", "x2"], [], ["x2", "sin(x1)*cos(x1) - 10*sin(x1)"], name="pendulum")
    assert r.states == ("s", "c", "x2")
    s, c, x2 = (sp.Symbol(n, real=True) for n in ("s", "c", "x2"))
    assert r.field_sympy == (c * x2, -s * x2, s * c - 10 * s)
    assert r.equalities_sympy == (s**2 + c**2 - 1,)
    X = RNG.uniform(-4, 4, (N, 2))
    assert r.lift_error(X, np.zeros((N, 0))) <= 1e-12


def test_generic_terms_tan_exp_reciprocal_nested_and_multiple_angles():
    rhs = [
        "sin(th)**2 + 1/(1 + x**2) + tan(x)",
        "exp(-y)*cos(2*th) + sin(sin(th))*u",
        "u + sin(th - phi0)",
    ]
    r = recast(["x", "y", "th"], ["u"], rhs)
    kinds = sorted(t.kind for t in r.terms)
    assert kinds == ["exp", "reciprocal", "tan", "trig", "trig"]
    assert "y" not in r.states and "th" not in r.states and "x" in r.states
    assert r.parameters == ("phi0",)
    back = dict(r.back_map)
    assert str(back["y"]) == "-log(e)"
    assert len(r.equalities_sympy) == 3  # two circles, one r*p - 1
    assert len(r.inequalities_sympy) == 1  # e >= 0
    r0 = recast(["x", "y", "th"], ["u"], [sp.sympify(e).subs("phi0", 0.3) for e in rhs])
    X = np.column_stack([RNG.uniform(-1.2, 1.2, N), RNG.uniform(-2, 2, N), RNG.uniform(-5, 5, N)])
    U = RNG.uniform(-1, 1, (N, 1))
    assert r0.lift_error(X, U) <= 1e-10
    Z = r0.lift(X)
    np.testing.assert_allclose(r0.constraint_residual(Z), 0.0, atol=1e-13)
    assert np.all(Z[:, r0.states.index("e")] > 0)
    np.testing.assert_allclose(r0.unlift(Z)[:, :2], X[:, :2], atol=1e-12)


def test_angle_combinations_share_one_pair():
    r = recast(["px", "th"], ["w"], ["cos(2*th) + sin(th + 1)", "w"])
    assert r.states == ("px", "s", "c")
    X = RNG.uniform(-3, 3, (N, 2))
    assert r.lift_error(X, RNG.uniform(-1, 1, (N, 1))) <= 1e-12


def test_two_angles_get_distinct_names_and_overrides():
    r = recast(["a", "b"], [], ["sin(b)", "cos(a)"])
    assert r.states == ("s_a", "c_a", "s_b", "c_b")
    r2 = recast(["a"], [], ["sin(a)"], names={"sin(a)": "sa", "cos(a)": "ca"})
    assert r2.states == ("sa", "ca")
    with pytest.raises(InputError, match="do not occur"):
        recast(["a"], [], ["sin(a)"], names={"cos(b)": "q"})


def test_kept_state_when_it_also_appears_polynomially():
    r = recast(["th"], ["u"], ["u - th + sin(th)"])
    assert r.states == ("th", "s", "c")
    X = RNG.uniform(-3, 3, (N, 1))
    assert r.lift_error(X, RNG.uniform(-1, 1, (N, 1))) <= 1e-12


def test_input_errors():
    with pytest.raises(InputError, match="right-hand sides"):
        recast(["x"], [], ["x", "x"])
    with pytest.raises(InputError, match="duplicate"):
        recast(["x"], ["x"], ["x"])


def _returned(obj):
    return obj


def test_recast_system_travels_to_a_worker_process_and_summarises(uni):
    uni.rhs(np.zeros(4), np.zeros(2))
    with cf.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        r2 = pool.submit(_returned, uni).result()  # what the offline process pool does
    assert r2 == uni
    assert r2.summary()["back_map"] == {"px": "px", "py": "py", "theta": "atan2(s, c)"}
