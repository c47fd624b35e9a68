"""A linearly implicit integrator for stiff systems: the Rosenbrock-W method ROS34PW2 (issue 18).

ROS34PW2 is from Rang & Angermann, "New Rosenbrock W-methods of order 3 for partial
differential algebraic equations of index 1", BIT Numer. Math. 45 (2005) 761-787, Table 4.1
(alpha_ij, gamma_ij, b_i, b_hat_i as printed there): 4 stages, order 3 with the exact Jacobian,
order 2 with any matrix W in its place (a W-method), an embedded method of order 2, stiffly
accurate and L-stable. tests/test_rosenbrock.py checks the order conditions, the stability
function and the order of convergence.

Each step solves four linear systems with one matrix, (I / (h gamma) - W) u = r, W an
approximation of the Jacobian df/dy that the caller provides (`jacobian(t, y)`, built where the
right-hand side was just evaluated: at the start and at every accepted step's end). Stiffness
only has to be in W, not accuracy: an inexact W costs the method one order, never stability
of the modes W holds. The stages are in the transformed form of Hairer & Wanner (Solving ODEs
II, IV.7, (7.25)): no products with W, one factorisation per step size.

`RosenbrockW` has scipy's OdeSolver interface (step, dense_output, t, y, f, h_abs, t_old,
y_old, h_previous, nfev, status), so it stands where DOP853 stands: its whole step state is
those fields (the step-size control uses h_abs alone), so restoring them continues bit for bit.
Its dense output is the cubic Hermite interpolant of the step's ends (y, f at both): O(h^4)
locally, the order of the method, and exact for the quadratic motion of a free fall.
"""
from __future__ import annotations

from typing import Callable, Protocol

import numpy as np
from scipy.integrate import OdeSolver
from scipy.integrate._ivp.base import DenseOutput
from scipy.linalg import lu_factor, lu_solve

__all__ = ["ROS34PW2", "DenseW", "HermiteDenseOutput", "RosenbrockW", "WMatrix"]


class _Tableau:
    """A Rosenbrock method in the form it is published (alpha, Gamma with gamma on the
    diagonal, b, b_hat) and the transformed coefficients its steps use."""

    def __init__(self, name: str, gamma: float, alpha, gamma_lower, b, b_hat, order: int, order_embedded: int):
        s = len(b)
        self.name, self.gamma, self.stages = name, gamma, s
        self.order, self.order_embedded = order, order_embedded
        self.alpha = np.array(alpha, dtype=float)
        self.Gamma = np.array(gamma_lower, dtype=float) + gamma * np.eye(s)
        self.b, self.b_hat = np.array(b, dtype=float), np.array(b_hat, dtype=float)
        inv = np.linalg.inv(self.Gamma)
        self.A = self.alpha @ inv                     # stage points: Y_i = y + sum_j A_ij u_j
        self.C = np.diag(np.diag(inv)) - inv          # stage coupling: + sum_j C_ij u_j / h
        self.m = self.b @ inv                         # y_new = y + m @ u
        self.e = (self.b - self.b_hat) @ inv          # error estimate = e @ u
        self.c = self.alpha.sum(axis=1)               # stage abscissae


# Rang & Angermann (2005), Table 4.1: ROS34PW2.
ROS34PW2 = _Tableau(
    "ROS34PW2", gamma=4.3586652150845900e-01,
    alpha=[[0.0, 0.0, 0.0, 0.0],
           [8.7173304301691801e-01, 0.0, 0.0, 0.0],
           [8.4457060015369423e-01, -1.1299064236484185e-01, 0.0, 0.0],
           [0.0, 0.0, 1.0, 0.0]],
    gamma_lower=[[0.0, 0.0, 0.0, 0.0],
                 [-8.7173304301691801e-01, 0.0, 0.0, 0.0],
                 [-9.0338057013044082e-01, 5.4180672388095326e-02, 0.0, 0.0],
                 [2.4212380706095346e-01, -1.2232505839045147e+00, 5.4526025533510214e-01, 0.0]],
    b=[2.4212380706095346e-01, -1.2232505839045147e+00, 1.5452602553351020e+00, 4.3586652150845900e-01],
    b_hat=[3.7810903145819369e-01, -9.6042292212423178e-02, 0.5, 2.1793326075422950e-01],
    order=3, order_embedded=2)


class WMatrix(Protocol):
    """An approximation W of df/dy at one point, for the steps that start there."""

    def solver(self, c: float) -> Callable[[np.ndarray], np.ndarray]:
        """A function r -> u solving (c I - W) u = r (one factorisation for every call)."""


class DenseW:
    """W given as a dense matrix (an analytic Jacobian, or any approximation of one)."""

    def __init__(self, W: np.ndarray):
        self.W = np.asarray(W, dtype=float)

    def solver(self, c: float):
        lu = lu_factor(c * np.eye(len(self.W)) - self.W, check_finite=False)
        return lambda r: lu_solve(lu, r, check_finite=False)


class HermiteDenseOutput(DenseOutput):
    """The cubic Hermite interpolant of (y_old, f_old) at t_old and (y, f) at t."""

    def __init__(self, t_old: float, t: float, y_old: np.ndarray, f_old: np.ndarray, y: np.ndarray, f: np.ndarray):
        super().__init__(t_old, t)
        h = t - t_old
        dy = y - y_old
        self.h, self.y_old = h, y_old
        # y(t_old + s h) = y_old + s (h f_old + s (c2 + s c3))
        self.c1 = h * f_old
        self.c2 = 3 * dy - h * (2 * f_old + f)
        self.c3 = h * (f_old + f) - 2 * dy

    def _call_impl(self, t):
        s = (np.asarray(t, dtype=float) - self.t_old) / self.h
        if s.ndim == 0:
            return self.y_old + s * (self.c1 + s * (self.c2 + s * self.c3))
        s = s[None, :]
        return self.y_old[:, None] + s * (self.c1[:, None] + s * (self.c2[:, None] + s * self.c3[:, None]))


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.dot(x, x) / x.size))


class RosenbrockW(OdeSolver):
    """ROS34PW2 with embedded error control (scipy's norm and step-size rule, as its RK solvers).

    Args:
        fun, t0, y0, t_bound: as scipy's solvers.
        jacobian: (t, y) -> WMatrix, the approximation of df/dy used for the steps from (t, y);
            called where `fun` was just evaluated at the same (t, y).
        rtol, atol, max_step, first_step: as scipy's solvers (scipy's heuristic for its first
            step when first_step is None, with the embedded method's order).
    """

    TOO_SMALL_STEP = "Required step size is less than spacing between numbers."
    SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 5.0
    tableau = ROS34PW2

    def __init__(self, fun, t0, y0, t_bound, *, jacobian: Callable[[float, np.ndarray], WMatrix], max_step=np.inf,
                 rtol=1e-3, atol=1e-6, first_step=None, vectorized=False, **extraneous):
        from scipy.integrate._ivp.common import (
            select_initial_step,
            validate_first_step,
            validate_max_step,
            validate_tol,
            warn_extraneous,
        )

        warn_extraneous(extraneous)
        super().__init__(fun, t0, y0, t_bound, vectorized)
        self.max_step = validate_max_step(max_step)
        self.rtol, self.atol = validate_tol(rtol, atol, self.n)
        self._jacobian = jacobian
        self.f = self.fun(self.t, self.y)
        if first_step is None:
            self.h_abs = select_initial_step(self.fun, self.t, self.y, t_bound, self.max_step, self.f, self.direction,
                                             self.tableau.order_embedded, self.rtol, self.atol)
        else:
            self.h_abs = validate_first_step(first_step, t0, t_bound)
        self.h_previous = None
        self.y_old = None
        self.f_old = None
        self.error_exponent = -1.0 / (self.tableau.order_embedded + 1)

    def _step_impl(self):
        tb = self.tableau
        t, y, f = self.t, self.y, self.f
        rtol, atol = self.rtol, self.atol
        min_step = 10 * np.abs(np.nextafter(t, self.direction * np.inf) - t)
        h_abs = min(max(self.h_abs, min_step), self.max_step)
        U = np.empty((tb.stages, self.n))
        rejected = False
        while True:
            if h_abs < min_step:
                return False, self.TOO_SMALL_STEP
            h = h_abs * self.direction
            t_new = t + h
            if self.direction * (t_new - self.t_bound) > 0:
                t_new = self.t_bound
            h = t_new - t
            h_abs = abs(h)
            solve = self._w().solver(1.0 / (h * tb.gamma))
            with np.errstate(over="ignore", invalid="ignore"):
                for i in range(tb.stages):
                    fi = f if i == 0 else self.fun(t + tb.c[i] * h, y + tb.A[i, :i] @ U[:i])
                    U[i] = solve(fi + (tb.C[i, :i] @ U[:i]) / h if i else fi)
                y_new = y + tb.m @ U
                scale = atol + np.maximum(np.abs(y), np.abs(y_new)) * rtol
                # [choice] the estimate filtered by (I - h gamma W)^-1 (as Hairer & Wanner's RADAU5,
                # II IV.8 (8.20)): the embedded method is not L-stable (|R_hat(-inf)| = 0.48), so
                # unfiltered it reports the stiff modes' transient that the solution damps
                error_norm = _rms(solve((tb.e @ U) / (h * tb.gamma)) / scale)
                f_new = self.fun(t_new, y_new) if error_norm < 1 else None
            if error_norm < 1 and np.all(np.isfinite(f_new)):
                factor = self.MAX_FACTOR if error_norm == 0 else min(self.MAX_FACTOR,
                                                                     self.SAFETY * error_norm ** self.error_exponent)
                if rejected:
                    factor = min(1.0, factor)
                break
            # a rejected step (or a non-finite evaluation: a trial thrown deep into a surface)
            factor = self.MIN_FACTOR if not np.isfinite(error_norm) or error_norm < 1 else max(
                self.MIN_FACTOR, self.SAFETY * error_norm ** self.error_exponent)
            h_abs *= factor
            rejected = True
        self.h_previous = h
        self.y_old, self.f_old, self._f_old_of = y, f, y
        self.t, self.y, self.f = t_new, y_new, f_new
        self.h_abs = h_abs * factor
        return True, None

    def _w(self) -> WMatrix:
        """W at the step's start (t, y), built when a step first needs it there: where `fun` was
        just evaluated (the caller's cache holds that evaluation), and again after a restore."""
        if self._W_of is not self.y:
            self._W, self._W_of = self._jacobian(self.t, self.y), self.y
        return self._W

    def _dense_output_impl(self):
        return HermiteDenseOutput(self.t_old, self.t, self.y_old, self._f_at_old(), self.y, self.f)

    def _f_at_old(self) -> np.ndarray:
        """f at the last step's start: kept by the step, or (after a restore of the step state,
        which holds t_old, y_old but not f_old) evaluated again there: the same number."""
        if self._f_old_of is not self.y_old:
            self.f_old, self._f_old_of = self.fun(self.t_old, self.y_old), self.y_old
        return self.f_old

    _f_old_of = None
    _W_of = None
