"""The integrator's inner loop in C++ (issue 10): scipy's DOP853 with its steps taken by the kernel.

`KernelDOP853` is scipy's `DOP853` (the same object the simulator's `_Segment` steps, saves and
restores: t, y, f, h_abs, t_old, h_previous, y_old, status, t_bound, nfev) whose `_step_impl` is
one call into kernel.cpp (`dop853_step`: scipy's step-size control, error norm and stages,
transcribed) instead of twelve Python right-hand sides, and whose dense output takes the three
extra stages that call computed. The right-hand side there is the kernel's evaluation with what
one integration segment holds fixed: the contact set, the joint references (constant arrays), the
gains, the object's motion (a second-order hold, or a still object). Where any of that does not
hold (a slipping contact, walls, time-varying references, another kind of motion, the kernel not
built) the step is scipy's own, with the Python right-hand side; so is any step whose C++
evaluation fails (the Python one then says why). The last stage of every step is its end state's
evaluation (DOP853 is FSAL): it goes into the simulator's cache, so the event functions at the
step's end cost no further evaluation.

`Settings.stepper`: "auto" (this where it applies) or "python" (scipy's own steps always: the
reference, and the comparison of tests/test_kernel.py).
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import DOP853
from scipy.integrate._ivp import dop853_coefficients
from scipy.integrate._ivp.rk import Dop853DenseOutput

from ..objects import ObjectKinematics, SecondOrderHold
from . import KernelEvaluation, NativeKernel, prepared_inputs

__all__ = ["INTEGRATORS", "KernelDOP853", "continue_solver", "integrator_kind", "make_solver"]

_COEFFS = np.concatenate([DOP853.A.reshape(-1), DOP853.B, DOP853.C, DOP853.E3, DOP853.E5,
                          DOP853.A_EXTRA.reshape(-1), DOP853.C_EXTRA]).astype(float)
assert DOP853.A.shape == (12, 12) and DOP853.A_EXTRA.shape == (3, 16), "scipy's DOP853 tableau changed"


def _hold_of(motion, t0: float) -> np.ndarray | None:
    """kernel.cpp's hold: still, t0, p0, R0, v0, a0, w0, alpha0; None for a motion it cannot follow."""
    if isinstance(motion, SecondOrderHold):
        return np.concatenate([[float(motion.is_still()), motion.t0], motion.p0, motion.R0.reshape(9), motion.v0,
                               motion.a0, motion.w0, motion.alpha0])
    if motion.is_still():
        k = motion.at(t0)
        return np.concatenate([[1.0, t0], k.p, k.R.reshape(9), np.zeros(12)])
    return None


class KernelDOP853(DOP853):
    """scipy's DOP853 whose steps the kernel takes (see the module's docstring)."""

    def __init__(self, sim, t0, y0, t_bound, **options):
        super().__init__(sim._rhs, t0, y0, t_bound, **options)
        self._sim = sim
        self._extra_ready = False
        self._stepper = self._make_stepper(sim, t0, y0)

    @staticmethod
    def _make_stepper(sim, t0, y0):
        kern = sim.__dict__.get("_native_kernel")
        if not isinstance(kern, NativeKernel) or getattr(sim.settings, "stepper", "auto") == "python":
            return None
        ref = sim.reference
        if any(callable(x) for x in (ref.q_ref, ref.dq_ref, ref.tau_ff)):
            return None
        hold = _hold_of(sim.obj.motion, t0)
        if hold is None:
            return None
        q, v = sim._split(np.asarray(y0, dtype=float))
        template = prepared_inputs(sim, kern, t0, q, v)
        if template is None:
            return None
        q_ref, dq_ref, tau_ff = ref.at(t0)
        n = sim.model.n
        pd = np.concatenate([np.broadcast_to(np.asarray(x, dtype=float), (n,)) for x in (q_ref, dq_ref, tau_ff, sim.k,
                                                                                         sim.b)])
        handle = kern.lib.flier_stepper_create(kern.handle, template.ctypes.data, len(template), hold.ctypes.data,
                                               pd.ctypes.data, _COEFFS.ctypes.data)
        if not handle:
            return None
        return _Handle(kern, handle)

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
        self._remember_end(st)
        return True, None

    def _remember_end(self, st) -> None:
        """The step's last stage is the evaluation at its end: the simulator's cache keeps it."""
        sim = self._sim
        t, y = self.t, self.y
        q, v = sim._split(y)
        o = st.fsal[st.size:].copy()  # the object's kinematics the kernel evaluated with (p, R, v, w, a, alpha)
        obj = ObjectKinematics(o[0:3], o[3:12].reshape(3, 3), o[12:15], o[15:18], o[18:21], o[21:24])
        tau = sim.torque(t, q, v)
        contacts = list(sim.contacts)

        def python():
            return sim.evaluate(t, q, v, contacts)

        ev = KernelEvaluation(st.kernel, st.fsal[:st.size].copy(), t, q, v, obj, tau, contacts, python, sim.compliant)
        cache = sim._cache
        if len(cache) > 16:
            cache.clear()
        cache[(t, y.tobytes())] = ev

    def _dense_output_impl(self):
        if not self._extra_ready:  # scipy's own step: its own extra stages
            return super()._dense_output_impl()
        K = self.K_extended
        h = self.h_previous
        F = np.empty((dop853_coefficients.INTERPOLATOR_POWER, self.n), dtype=self.y_old.dtype)
        f_old = K[0]
        delta_y = self.y - self.y_old
        F[0] = delta_y
        F[1] = h * f_old - delta_y
        F[2] = 2 * delta_y - h * (self.f + f_old)
        F[3:] = h * np.dot(self.D, K)
        return Dop853DenseOutput(self.t_old, self.t, self.y_old, F)


class _Handle:
    """One C++ stepper (freed with this object) and its buffers."""

    def __init__(self, kernel: NativeKernel, handle):
        self.kernel, self.handle = kernel, handle
        self.io = np.zeros(10)
        self.size = kernel.L["size"]
        self.fsal = np.empty(self.size + 24)

    def __del__(self):
        if self.handle:
            self.kernel.lib.flier_stepper_destroy(self.handle)
            self.handle = None


INTEGRATORS = ("dop853", "rosenbrock", "auto")


def integrator_kind(solver) -> str:
    """The name (Settings.integrator) of the integrator `solver` is."""
    from ..integrators import RosenbrockW

    return "rosenbrock" if isinstance(solver, RosenbrockW) else "dop853"


def make_solver(sim, t0, y0, t_bound, *, integrator: str | None = None, **options):
    """The segment's integrator (`integrator`, else Settings.integrator): DOP853 (KernelDOP853:
    the kernel's steps where they apply, else scipy's), ROS34PW2 with the W of the PD gains
    projected on the contacts (flier_model/integrators), or "auto": the one `choose` picks,
    bounded to AUTO_SPAN (see continue_solver)."""
    kind = integrator or getattr(sim.settings, "integrator", "dop853")
    if kind == "auto":
        from ..integrators.stiffness import AUTO_SPAN, choose

        t_bound = min(t_bound, t0 + AUTO_SPAN)
        measured = options.get("first_step")
        if measured is not None:
            options = {**options, "first_step": min(measured, t_bound - t0)}
        probe = _dop853(sim, t0, y0, t_bound, options)
        if choose(sim, probe, measured)[0] == "dop853":
            return probe
        kind = "rosenbrock"
    if kind == "rosenbrock":
        from ..integrators import RosenbrockW
        from ..integrators.stiffness import contact_pd_w

        return RosenbrockW(sim._rhs, t0, y0, t_bound, jacobian=contact_pd_w(sim), **options)
    return _dop853(sim, t0, y0, t_bound, options)


def _dop853(sim, t0, y0, t_bound, options):
    if getattr(sim.settings, "kernel", "auto") == "python":
        return DOP853(sim._rhs, t0, y0, t_bound, **options)
    return KernelDOP853(sim, t0, y0, t_bound, **options)  # its first evaluation (scipy's) loads the kernel


def continue_solver(sim, solver, free_step: float | None):
    """The integrator that goes on where `solver` reached its bound with the inputs held: the
    same one, unbounded; in "auto" the one `choose` picks from the step it reached, for the
    next AUTO_SPAN (a new one from (t, y) with that first step if the kind changes)."""
    if getattr(sim.settings, "integrator", "dop853") != "auto":
        solver.t_bound, solver.status = np.inf, "running"
        return solver
    options = dict(rtol=solver.rtol, atol=solver.atol, max_step=solver.max_step)
    if free_step:
        options["first_step"] = free_step
    return make_solver(sim, solver.t, solver.y, np.inf, **options)
