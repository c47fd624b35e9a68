"""The Rosenbrock-W integrator (flier_model/integrators, issue 18) against analytic oracles: the
published order conditions of its tableau, its stability function, the order of convergence
measured on a stiff linear system with the exact and with an inexact W, its error control, its
dense output and event location on a free fall, and its cost against DOP853's stability bound."""
import numpy as np
import pytest
from scipy.integrate import DOP853
from scipy.linalg import expm
from scipy.optimize import brentq

from flier_model.integrators import ROS34PW2, DenseW, RosenbrockW

# y' = A y: a slow mode (-1) driving a fast one (-1e4), and a lightly damped oscillation (-0.5 +- 3j)
A = np.array([[-1.0, 0.0, 0.0, 0.0],
              [50.0, -1.0e4, 0.0, 0.0],
              [0.0, 0.0, -0.5, 3.0],
              [0.0, 0.0, -3.0, -0.5]])
Y0 = np.array([1.0, 0.0, 1.0, 0.0])


def exact(t):
    return expm(A * t) @ Y0


def run(solver):
    while solver.status == "running":
        solver.step()
    assert solver.status == "finished"
    return solver


def fixed_step_error(h: float, W: np.ndarray) -> float:
    s = run(RosenbrockW(lambda t, y: A @ y, 0.0, Y0, 1.0, jacobian=lambda t, y: DenseW(W), first_step=h, max_step=h,
                        rtol=1e10, atol=1e10))
    return float(np.max(np.abs(s.y - exact(1.0))))


def test_tableau_satisfies_the_order_conditions_of_rosenbrock_methods():
    # Hairer & Wanner II, Table IV.7.1 (beta = alpha + Gamma, beta' its row sums without gamma)
    tb = ROS34PW2
    g = tb.gamma
    beta = tb.alpha + tb.Gamma - g * np.eye(tb.stages)
    bp = beta.sum(axis=1)
    a = tb.c

    def residuals(w):
        return {1: [w.sum() - 1.0],
                2: [w @ bp - (0.5 - g)],
                3: [w @ a ** 2 - 1 / 3, w @ (beta @ bp) - (1 / 6 - g + g * g)]}
    main, embedded = residuals(tb.b), residuals(tb.b_hat)
    assert max(abs(x) for p in (1, 2, 3) for x in main[p]) < 1e-14
    assert max(abs(x) for p in (1, 2) for x in embedded[p]) < 1e-14
    assert max(abs(x) for x in embedded[3]) > 1e-3  # the estimate is of order 2, not 3
    # stiffly accurate: the last stage is the solution (b = last row of alpha + Gamma)
    np.testing.assert_allclose(tb.b, (tb.alpha + tb.Gamma)[-1], atol=1e-15)


def stability(w, z):
    tb = ROS34PW2
    B = tb.alpha + tb.Gamma
    return 1 + z * w @ np.linalg.solve(np.eye(tb.stages) - z * B, np.ones(tb.stages))


def test_l_stable_and_a_stable():
    tb = ROS34PW2
    assert abs(stability(tb.b, -1e12)) < 1e-9  # R(-inf) = 0: stiff modes are damped out in one step
    for z in -np.logspace(-3, 9, 400):
        assert abs(stability(tb.b, z)) <= 1 + 1e-14
    for y in np.logspace(-3, 6, 400):
        assert abs(stability(tb.b, 1j * y)) <= 1 + 1e-12
    # the embedded estimate sees linear problems (R_hat != R)
    assert abs(stability(tb.b, -0.5) - stability(tb.b_hat, -0.5)) > 1e-4


def observed_orders(W):
    hs = [0.1, 0.05, 0.025, 0.0125]
    errors = [fixed_step_error(h, W) for h in hs]
    return [np.log2(e0 / e1) for e0, e1 in zip(errors, errors[1:])]


def test_order_three_with_the_exact_jacobian():
    orders = observed_orders(A)
    assert all(2.8 < p < 3.3 for p in orders), orders


def test_order_two_with_an_inexact_w():
    # W holds the stiff coupling only (the slow modes and the oscillation left out): a W-method
    W = np.zeros_like(A)
    W[1, 1] = A[1, 1]
    orders = observed_orders(W)
    assert all(1.8 < p < 3.3 for p in orders), orders
    assert fixed_step_error(0.0125, W) < 1e-4  # stable with h |lambda| = 125 although W is not the Jacobian


@pytest.mark.parametrize("rtol", [1e-4, 1e-6, 1e-8])
def test_error_control_is_honoured(rtol):
    s = run(RosenbrockW(lambda t, y: A @ y, 0.0, Y0, 1.0, jacobian=lambda t, y: DenseW(A), rtol=rtol,
                        atol=rtol * 1e-3))
    error = np.abs(s.y - exact(1.0)) / (np.abs(exact(1.0)) + 1e-3)
    assert error.max() < 20 * rtol
    assert error.max() > 1e-3 * rtol  # the tolerance, not a much finer step, sets the error


def test_a_stiff_system_costs_far_below_dop853s_stability_bound():
    rtol = 1e-6
    ros = run(RosenbrockW(lambda t, y: A @ y, 0.0, Y0, 1.0, jacobian=lambda t, y: DenseW(A), rtol=rtol,
                          atol=rtol * 1e-3))
    dop = run(DOP853(lambda t, y: A @ y, 0.0, Y0, 1.0, rtol=rtol, atol=rtol * 1e-3))
    assert dop.nfev >= 12 * 1e4 / 6.4  # DOP853's steps are bounded by h |lambda| <= 6.39
    assert ros.nfev < dop.nfev / 20
    np.testing.assert_allclose(ros.y, dop.y, rtol=0, atol=1e-5)


def test_dense_output_locates_a_free_fall_touch_down_to_round_off():
    g, z0 = 9.81, 0.1034
    fun = lambda t, y: np.array([y[1], -g])  # noqa: E731
    W = np.array([[0.0, 1.0], [0.0, 0.0]])
    s = RosenbrockW(fun, 0.0, np.array([z0, 0.0]), 1.0, jacobian=lambda t, y: DenseW(W), rtol=1e-6, atol=1e-7,
                    first_step=0.03)
    while s.y[0] > 0:
        s.step()
    dense = s.dense_output()
    t_touch = brentq(lambda t: dense(t)[0], s.t_old, s.t, xtol=1e-15, rtol=4 * np.finfo(float).eps)
    assert abs(t_touch - np.sqrt(2 * z0 / g)) < 1e-14
    assert s.t_old < t_touch < s.t


def test_dense_output_between_steps_is_within_the_tolerance():
    rtol = 1e-6
    s = RosenbrockW(lambda t, y: A @ y, 0.0, Y0, 1.0, jacobian=lambda t, y: DenseW(A), rtol=rtol, atol=rtol * 1e-3)
    worst = 0.0
    while s.status == "running":
        s.step()
        dense = s.dense_output()
        for t in np.linspace(s.t_old, s.t, 7)[1:-1]:
            worst = max(worst, float(np.max(np.abs(dense(t) - exact(t)))))
    assert worst < 50 * rtol
    np.testing.assert_allclose(dense(np.array([s.t_old, s.t])).T, [s.y_old, s.y], atol=1e-15)
