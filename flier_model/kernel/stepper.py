"""The integrators' inner loops in C++ (issues 10 and 18): scipy's DOP853 and ROS34PW2 with their
steps taken by the kernel.

`KernelDOP853` is scipy's `DOP853` (the same object the event integrator steps, saves and
restores: t, y, f, h_abs, t_old, h_previous, y_old, status, t_bound, nfev) whose `_step_impl` is
one call into kernel.cpp (`dop853_step`: scipy's step-size control, error norm and stages,
transcribed) instead of twelve Python right-hand sides, and whose dense output computes the three
extra stages in C++ when it is asked for (`dop853_extras`: as scipy's, only for a step whose dense
output is used). The right-hand side there is the kernel's evaluation with what
one integration segment holds fixed: the contact set, the joint references (constant arrays), the
gains, the object's motion (a second-order hold, or a still object). Where any of that does not
hold (walls under soft contact, time-varying references, another kind of motion, the kernel not
built) the step is scipy's own, with the Python right-hand side; so is any step whose C++
evaluation fails (the Python one then says why). The last stage of every step is its end state's
evaluation (DOP853 is FSAL): it goes into the evaluator's cache (`NativeStep.on_end`), so the
event functions at the step's end cost no further evaluation.

`KernelRosenbrockW` is integrators/rosenbrock.py's RosenbrockW whose steps are one call into
kernel.cpp (`ros34pw2_step`, with ContactPDW's W of the joints' PD law built there from the
mass matrix and contact rows of the evaluation at the step's start). While a soft sphere
touches, W needs the spheres' gains, and the step is the Python one.

`Settings.stepper`: "auto" (these where they apply) or "python" (the Python steps always: the
references, and the comparisons of tests/test_kernel.py and tests/test_rosenbrock_flier.py).
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import DOP853
from scipy.integrate._ivp import dop853_coefficients
from scipy.integrate._ivp.rk import Dop853DenseOutput

from ..integrators.rosenbrock import ROS34PW2, RosenbrockW
from ..objects import SecondOrderHold
from . import NativeKernel

__all__ = ["KernelDOP853", "KernelRosenbrockW", "NativeStep", "native_step"]

_COEFFS = np.concatenate([DOP853.A.reshape(-1), DOP853.B, DOP853.C, DOP853.E3, DOP853.E5,
                          DOP853.A_EXTRA.reshape(-1), DOP853.C_EXTRA]).astype(float)
assert DOP853.A.shape == (12, 12) and DOP853.A_EXTRA.shape == (3, 16), "scipy's DOP853 tableau changed"
# kernel.cpp's ros34pw2_step: gamma, A, C (4 x 4 each), m, e, c (4 each) of the transformed tableau
_ROSENBROCK = np.concatenate([[ROS34PW2.gamma], ROS34PW2.A.reshape(-1), ROS34PW2.C.reshape(-1), ROS34PW2.m,
                              ROS34PW2.e, ROS34PW2.c]).astype(float)


def _hold_of(motion, t0: float) -> np.ndarray | None:
    """kernel.cpp's hold: still, t0, p0, R0, v0, a0, w0, alpha0, j0, zeta0; None for a motion it
    cannot follow."""
    if isinstance(motion, SecondOrderHold):
        return np.concatenate([[float(motion.is_still()), motion.t0], motion.p0, motion.R0.reshape(9), motion.v0,
                               motion.a0, motion.w0, motion.alpha0, motion.j0, motion.zeta0])
    if motion.is_still():
        k = motion.at(t0)
        return np.concatenate([[1.0, t0], k.p, k.R.reshape(9), np.zeros(18)])
    return None


class KernelDOP853(DOP853):
    """scipy's DOP853 whose steps the kernel takes (see the module's docstring).

    Args:
        fun: the right-hand side (t, y) -> dy/dt, for scipy's own steps.
        native: (t0, y0) -> NativeStep or None, asked once after scipy's first evaluation
            (which loads the kernel): the kernel's step for this integration, if it applies.
    """

    def __init__(self, fun, t0, y0, t_bound, *, native=None, **options):
        super().__init__(fun, t0, y0, t_bound, **options)
        self._extra_ready = False
        self._stepper = native(t0, y0) if native is not None else None

    def _step_impl(self):
        st = self._stepper
        self._extra_ready = False
        if st is None or np.ndim(self.atol) or np.ndim(self.rtol):
            return super()._step_impl()
        io = st.io
        io[:6] = (self.t, self.t_bound, self.h_abs, self.max_step, self.rtol, self.atol)
        y = np.ascontiguousarray(self.y, dtype=float)
        f = np.ascontiguousarray(self.f, dtype=float)
        y_new, f_new = np.empty_like(y), np.empty_like(y)
        code = st.kernel.lib.flier_stepper_step(st.handle, io.ctypes.data, y.ctypes.data, f.ctypes.data,
                                                self.K_extended.ctypes.data, y_new.ctypes.data, f_new.ctypes.data,
                                                st.fsal.ctypes.data)
        self.nfev += int(io[9])
        if code == 1:
            return False, self.TOO_SMALL_STEP
        if code != 0:  # an evaluation failed in C++: scipy's own step, whose Python evaluation says why
            return super()._step_impl()
        self.h_previous = float(io[8])
        self.y_old = self.y
        self.t = float(io[6])
        self.y = y_new
        self.h_abs = float(io[7])
        self.f = f_new
        self._extra_ready = True
        st.step_end(self.t, self.y)
        return True, None

    def _dense_output_impl(self):
        if not self._extra_ready:  # scipy's own step: its own extra stages
            return super()._dense_output_impl()
        K = self.K_extended
        h = self.h_previous
        st = self._stepper
        io = st.io
        io[0], io[1], io[9] = self.t_old, h, 0
        code = st.kernel.lib.flier_stepper_extras(st.handle, io.ctypes.data, self.y_old.ctypes.data, K.ctypes.data)
        self.nfev += int(io[9])
        if code != 0:  # an evaluation failed in C++: scipy's own extra stages (the Python evaluation says why)
            self._extra_ready = False
            return super()._dense_output_impl()
        F = np.empty((dop853_coefficients.INTERPOLATOR_POWER, self.n), dtype=self.y_old.dtype)
        f_old = K[0]
        delta_y = self.y - self.y_old
        F[0] = delta_y
        F[1] = h * f_old - delta_y
        F[2] = 2 * delta_y - h * (self.f + f_old)
        F[3:] = h * np.dot(self.D, K)
        return Dop853DenseOutput(self.t_old, self.t, self.y_old, F)


class KernelRosenbrockW(RosenbrockW):
    """RosenbrockW whose steps the kernel takes (see the module's docstring).

    Args:
        as RosenbrockW's, and native as KernelDOP853's.
    """

    def __init__(self, fun, t0, y0, t_bound, *, native=None, **options):
        super().__init__(fun, t0, y0, t_bound, **options)
        self._stepper = native(t0, y0) if native is not None else None
        self.native_steps = 0  # accepted steps the kernel took (the rest were Python's)

    def _step_impl(self):
        st = self._stepper
        if st is None or np.ndim(self.atol) or np.ndim(self.rtol):
            return super()._step_impl()
        io = st.io
        io[:6] = (self.t, self.t_bound, self.h_abs, self.max_step, self.rtol, self.atol)
        io[9] = 0
        y = np.ascontiguousarray(self.y, dtype=float)
        f = np.ascontiguousarray(self.f, dtype=float)
        y_new, f_new = np.empty_like(y), np.empty_like(y)
        code = st.kernel.lib.flier_stepper_rosenbrock_step(st.handle, io.ctypes.data, y.ctypes.data, f.ctypes.data,
                                                           _ROSENBROCK.ctypes.data, y_new.ctypes.data,
                                                           f_new.ctypes.data, st.fsal.ctypes.data)
        self.nfev += int(io[9])
        if code == 1:
            return False, self.TOO_SMALL_STEP
        if code != 0:  # a sphere touches, or an evaluation failed in C++: the Python step (which says why)
            return super()._step_impl()
        self.h_previous = float(io[8])
        self.y_old, self.f_old, self._f_old_of = self.y, self.f, self.y
        self.t = float(io[6])
        self.y, self.f = y_new, f_new
        self.h_abs = float(io[7])
        self.native_steps += 1
        st.step_end(self.t, self.y)
        return True, None


class NativeStep:
    """One C++ stepper (freed with this object), its buffers, and what becomes of the evaluation
    at each step's end (its last stage): `on_end(t, y, out, object_kinematics)`."""

    def __init__(self, kernel: NativeKernel, handle, on_end):
        self.kernel, self.handle, self.on_end = kernel, handle, on_end
        self.io = np.zeros(10)
        self.size = kernel.L["size"]
        self.fsal = np.empty(self.size + 24)

    def step_end(self, t: float, y: np.ndarray) -> None:
        """The step's last stage is the evaluation at its end (and the object's kinematics the
        kernel evaluated with: p, R, v, w, a, alpha): handed on, copied."""
        self.on_end(t, y, self.fsal[:self.size].copy(), self.fsal[self.size:].copy())

    def __del__(self):
        if self.handle:
            self.kernel.lib.flier_stepper_destroy(self.handle)
            self.handle = None


def native_step(kern: NativeKernel, template: np.ndarray, motion, t0: float, references, k, b,
                on_end, *, moving: bool = False) -> NativeStep | None:
    """The kernel's stepper for an integration from t0 with the kernel input `template` (the
    contact set and terms it holds fixed), the object's `motion`, the joint `references` at t0
    (q_ref, dq_ref, tau_ff: constant, or with `moving` q_ref + dq_ref (t - t0), a first-order
    hold) and gains k, b; None where the kernel cannot follow the motion."""
    hold = _hold_of(motion, t0)
    if hold is None:
        return None
    n = len(k)
    pd = np.concatenate([np.broadcast_to(np.asarray(x, dtype=float), (n,)) for x in (*references, k, b)]
                        + [[t0, 1.0 if moving else 0.0]])
    handle = kern.lib.flier_stepper_create(kern.handle, template.ctypes.data, len(template), hold.ctypes.data,
                                           pd.ctypes.data, _COEFFS.ctypes.data)
    if not handle:
        return None
    return NativeStep(kern, handle, on_end)
