"""Kinematic unicycle (1.13): ZOH arc step, Euler map, vectorisation, numpy-only stepping."""

import concurrent.futures as cf
import multiprocessing
import subprocess
import sys

import numpy as np
import pytest

from sosdesign.errors import InputError
from sosdesign.models import (
    arc_coefficients,
    rk4_step,
    unicycle_euler_step,
    unicycle_model,
    unicycle_rhs,
    unicycle_zoh_step,
    unicycle_zoh_step_sc,
)

RNG = np.random.default_rng(20240601)


def _samples(n):
    x = np.column_stack([RNG.uniform(-1, 1, n), RNG.uniform(-1, 1, n), RNG.uniform(-4, 4, n)])
    u = np.column_stack([RNG.uniform(-0.6, 0.6, n), RNG.uniform(-3, 3, n)])
    return x, u


def test_model_metadata_and_symbolic_rhs():
    m = unicycle_model()
    assert m.name == "unicycle"
    assert m.state_names == ("px", "py", "theta")
    assert m.input_names == ("v", "omega")
    xs, us, rhs = m.symbolic()
    assert [s.name for s in xs] == ["px", "py", "theta"]
    assert str(rhs) == "(v*cos(theta), v*sin(theta), omega)"


def test_rhs_matches_closed_form_and_broadcasts():
    m = unicycle_model()
    x, u = _samples(50)
    np.testing.assert_allclose(m.rhs(x, u), unicycle_rhs(x, u), atol=1e-15)
    # broadcasting: one input for many states, and a (2, 25) grid
    out = m.rhs(x.reshape(2, 25, 3), u[0])
    assert out.shape == (2, 25, 3)
    np.testing.assert_allclose(out[1, 3], m.rhs(x[28], u[0]))
    assert m.rhs(x[0], u[0]).shape == (3,)


def test_euler_step_is_x_plus_Ts_f():
    m = unicycle_model()
    x, u = _samples(100)
    np.testing.assert_allclose(m.euler_step(x, u), x + 0.4 * unicycle_rhs(x, u), atol=1e-15)
    np.testing.assert_allclose(m.euler_step(x, u, 0.1), unicycle_euler_step(x, u, 0.1), atol=1e-15)


def test_zoh_arc_matches_fine_rk4():
    m = unicycle_model()
    x, u = _samples(500)
    u[:20, 1] = 0.0  # straight segments included
    u[20:40, 1] = RNG.uniform(-1e-9, 1e-9, 20)
    exact = m.plant_step(x, u, 0.4)
    fine = rk4_step(unicycle_rhs, x, u, 0.4, 400)
    assert np.max(np.abs(exact - fine)) < 1e-9
    np.testing.assert_array_equal(exact, unicycle_zoh_step(x, u, 0.4))


def test_zoh_arc_continuous_as_omega_goes_to_zero():
    x = np.array([0.1, -0.2, 0.7])
    straight = unicycle_zoh_step(x, [0.3, 0.0], 0.4)
    np.testing.assert_allclose(
        straight, [0.1 + 0.12 * np.cos(0.7), -0.2 + 0.12 * np.sin(0.7), 0.7], atol=1e-16
    )
    prev = None
    for w in [1e-2, 1e-4, 1e-6, 1e-8, 1e-12, 1e-300, 0.0, -1e-12, -1e-6]:
        y = unicycle_zoh_step(x, [0.3, w], 0.4)
        # distance to the straight step is O(v Ts |delta|)
        assert np.max(np.abs(y[:2] - straight[:2])) <= 0.3 * 0.4 * abs(0.4 * w) / 2 + 1e-16
        if prev is not None:
            assert np.all(np.isfinite(y))
        prev = y
    S, C = arc_coefficients(np.array([0.0, 1e-20, 1e-8]))
    np.testing.assert_allclose(S, [1.0, 1.0, 1.0], atol=1e-16)
    np.testing.assert_allclose(C, [0.0, 5e-21, 5e-9], rtol=1e-12, atol=1e-30)


def test_arc_coefficients_against_direct_formula():
    d = RNG.uniform(-6, 6, 1000)
    d = d[np.abs(d) > 1e-3]
    S, C = arc_coefficients(d)
    np.testing.assert_allclose(S, np.sin(d) / d, rtol=1e-13, atol=1e-15)
    # (1 - cos d)/d loses digits to cancellation; 2 sin^2(d/2)/d is the same number, stably
    np.testing.assert_allclose(C, 2 * np.sin(d / 2) ** 2 / d, rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(C, (1 - np.cos(d)) / d, rtol=1e-9, atol=1e-15)


def test_sc_step_is_lifted_zoh_step():
    x, u = _samples(300)
    z = np.column_stack([x[:, 0], x[:, 1], np.sin(x[:, 2]), np.cos(x[:, 2])])
    y = unicycle_zoh_step(x, u)
    zy = unicycle_zoh_step_sc(z, u)
    np.testing.assert_allclose(zy[:, :2], y[:, :2], atol=1e-14)
    np.testing.assert_allclose(zy[:, 2], np.sin(y[:, 2]), atol=1e-14)
    np.testing.assert_allclose(zy[:, 3], np.cos(y[:, 2]), atol=1e-14)
    np.testing.assert_allclose(zy[:, 2] ** 2 + zy[:, 3] ** 2, 1.0, atol=1e-14)


def test_positive_omega_turns_left():
    y = unicycle_zoh_step([0.0, 0.0, 0.0], [0.1, 0.5], 0.4)
    assert y[1] > 0 and y[2] > 0


def test_shape_errors_are_input_errors():
    m = unicycle_model()
    with pytest.raises(InputError, match="state"):
        m.rhs(np.zeros(4), np.zeros(2))
    with pytest.raises(InputError, match="input"):
        m.euler_step(np.zeros(3), np.zeros(3))


def _rhs_in_worker(model, x, u):
    return model, model.rhs(x, u)


def test_model_travels_to_a_worker_process_and_keeps_working():
    # what the offline process pool does with a model (it is sent by value)
    m = unicycle_model()
    m.rhs(np.zeros(3), np.ones(2))  # populate the lambdify cache
    with cf.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        m2, rhs = pool.submit(_rhs_in_worker, m, [0, 0, 0.3], [1, 2]).result()
    assert m2 == m
    np.testing.assert_allclose(rhs, m.rhs([0, 0, 0.3], [1, 2]))


def test_simulate_rolls_inputs():
    m = unicycle_model()
    traj = m.simulate([0, 0, 0], np.tile([0.02, 0.5], (5, 1)))
    assert traj.shape == (6, 3)
    np.testing.assert_allclose(traj[-1, 2], 5 * 0.4 * 0.5)


def test_step_module_and_models_package_do_not_import_sympy():
    code = (
        "import sys; import sosdesign.models as m; from sosdesign.models.unicycle_step import "
        "unicycle_zoh_step; m.Elisa3Params(); unicycle_zoh_step([0,0,0],[0.1,0.2]); "
        "assert 'sympy' not in sys.modules, 'sympy imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_wheel_speeds_and_quantisation():
    from sosdesign.models import Elisa3Params, quantise_command, unicycle_from_wheels, wheel_speeds

    D = Elisa3Params().wheel_distance
    u = np.array([[0.02, 0.5], [0.0, -0.3], [0.6, 0.0]])
    vw = wheel_speeds(u, D)
    np.testing.assert_allclose(vw[0], [0.02 - 0.0102, 0.02 + 0.0102])
    np.testing.assert_allclose(unicycle_from_wheels(vw, D), u, atol=1e-15)
    q = quantise_command(u, D)
    counts = wheel_speeds(q, D) / 0.005
    np.testing.assert_allclose(counts, np.rint(counts), atol=1e-9)
    np.testing.assert_allclose(wheel_speeds(q, D)[0], [0.010, 0.030], atol=1e-12)
    assert np.all(np.abs(wheel_speeds(quantise_command([[5.0, 0.0]], D), D)) <= 127 * 0.005 + 1e-12)
