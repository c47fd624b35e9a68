"""The evaluator: the dynamics at one (t, q, v) with a simulation's inputs, and its right-hand side.

One evaluator belongs to one simulation. It reads the simulation's inputs and contact set from
the automaton's state (`SimulationState` of simulator.py: obj, reference, contacts, compliant)
and never writes them. Where the compiled kernel applies (flier_model/kernel: no contact mode
it does not cover, no walls under soft contact, `Settings.kernel` not "python") the kernel
evaluates, else the Python reference (dynamics.evaluate); which one did is the result's
`source`. The kernel is loaded at the first evaluation it applies to, once (`kernel`).

The evaluations of the integrator's states (`at_state`, and so the right-hand side `rate` and
every event function) are cached by (t, y), with the end state of each step the kernel takes
(its last stage: DOP853 is first-same-as-last), so the event functions at a step's end cost no
further evaluation. The owner clears the cache (`clear`) whenever its inputs or contact set
change.
"""
from __future__ import annotations

import os

import numpy as np
import pinocchio as pin

from .contact_modes import modes_cover
from .dynamics import Evaluation, evaluate, pd_torque
from .kernel import KernelEvaluation, KernelUnavailable, NativeKernel, warn_once
from .objects import ObjectKinematics
from .spatial import cross

KERNEL, REFERENCE = "kernel", "reference"  # Evaluation.source


def configuration_rate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """dq/dt from Pinocchio's v: position rate R v_lin, quaternion rate 0.5 quat * (w, 0)."""
    x, y, z, w = q[3:7]
    R = pin.Quaternion(w, x, y, z).toRotationMatrix()
    u = np.array([x, y, z])
    omega = v[3:6]
    dquat = np.concatenate([0.5 * (w * omega + cross(u, omega)), [-0.5 * u @ omega]])
    return np.concatenate([R @ v[:3], dquat, v[6:]])


def split_state(y: np.ndarray, nq: int):
    """(q, v) of the integrator's state y = [q, v], the quaternion normalised (q a copy)."""
    q = y[:nq].copy()
    q[3:7] /= np.linalg.norm(q[3:7])
    return q, y[nq:]


class Evaluator:
    """Evaluations for one simulation (see the module's docstring).

    Args:
        model: the flier.
        settings: the simulation's Settings (kernel, stepper, Baumgarte terms).
        state: the automaton's state, read for obj, reference, contacts and compliant.
        soft: soft contact of the body (soft_contact.py) or None.
        modes: the contact modes beyond the paper's contact (contact_modes.py).
        k, b: PD gains (N m/rad, N m s/rad).
    """

    CACHE_SIZE = 16

    def __init__(self, model, settings, state, *, soft, modes, k: np.ndarray, b: np.ndarray):
        self.model, self.settings, self.state = model, settings, state
        self.soft, self.modes = soft, tuple(modes)
        self.k, self.b = k, b
        self.data = model.pin_model.createData()
        self._kernel: NativeKernel | None | bool = None  # None: not resolved yet; False: not used
        self._cache: dict = {}

    # -- the two sources ------------------------------------------------------------------------
    def torque(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        q_ref, dq_ref, tau_ff = self.state.reference.at(t)
        return pd_torque(self.model, q, v, q_ref, dq_ref, tau_ff, self.k, self.b)

    def reference(self, t: float, q: np.ndarray, v: np.ndarray, contacts=None) -> Evaluation:
        """The Python reference's evaluation (with `contacts`, default the current set)."""
        st, s = self.state, self.settings
        contacts = st.contacts if contacts is None else contacts
        return evaluate(self.model, self.data, t, q, v, st.obj.motion.at(t), self.torque(t, q, v), contacts,
                        omega=s.baumgarte_omega, zeta=s.baumgarte_zeta, soft=self.soft, modes=self.modes,
                        compliant_soles=st.compliant, walls=st.obj.walls, support=st.obj.support)

    def evaluate(self, t: float, q: np.ndarray, v: np.ndarray) -> Evaluation:
        """The evaluation with the current contact set: the kernel's where it applies (it is the
        reference's to 1e-12, tests/test_kernel.py), else the reference's."""
        ev = self.compiled(t, q, v)
        return ev if ev is not None else self.reference(t, q, v)

    def for_output(self, t: float, q: np.ndarray, v: np.ndarray) -> Evaluation:
        """The evaluation for outputs and samples: as `evaluate`, except that a compliant sole's
        outputs need its spheres' slip velocities, which only the reference returns."""
        ev = self.compiled(t, q, v) if not self.state.compliant else None
        return ev if ev is not None else self.reference(t, q, v)

    @property
    def kernel(self) -> NativeKernel | None:
        """The compiled kernel of this simulation, loaded once, or None where it is not used
        (Settings.kernel "python", FLIER_KERNEL=python, or it cannot be built: one warning)."""
        if self._kernel is None:
            mode = self.settings.kernel
            if mode == "auto":  # FLIER_KERNEL=python (or native) decides "auto", e.g. for a test suite
                mode = os.environ.get("FLIER_KERNEL", "auto")
            if mode == "python":
                self._kernel = False
            else:
                try:
                    self._kernel = NativeKernel(self.model, self.soft, self.modes)
                except KernelUnavailable as exc:
                    if mode == "native":
                        raise
                    warn_once(str(exc))
                    self._kernel = False
        return self._kernel or None

    def kernel_applies(self) -> bool:
        """Whether the kernel covers the current contact set, modes and surfaces (before loading it)."""
        st = self.state
        if self.settings.kernel == "python" or not NativeKernel.supports(st.contacts):
            return False
        if self.soft is not None and not self.soft.kernel_covers(st.contacts, st.obj.walls):
            return False
        return modes_cover(self.modes, st.contacts, st.obj.walls)

    def compiled(self, t: float, q: np.ndarray, v: np.ndarray) -> Evaluation | None:
        """The kernel's evaluation with the current contact set, or None where it does not apply."""
        if not self.kernel_applies():
            return None
        kern = self.kernel
        if kern is None:
            return None
        st, s = self.state, self.settings
        contacts = st.contacts

        def python():  # the same instant by the reference, on request (KernelEvaluation.reference)
            return self.reference(t, q, v, contacts)

        return kern.evaluate(t, q, v, st.obj.motion.at(t), self.torque(t, q, v), contacts, omega=s.baumgarte_omega,
                             zeta=s.baumgarte_zeta, compliant=st.compliant, python=python, support=st.obj.support)

    # -- the integrator's view ------------------------------------------------------------------
    def split(self, y: np.ndarray):
        return split_state(y, self.model.nq)

    def at_state(self, t: float, y: np.ndarray) -> Evaluation:
        """The evaluation at the integrator's (t, y), cached."""
        key = (t, y.tobytes())
        ev = self._cache.get(key)
        if ev is None:
            q, v = self.split(y)
            ev = self.evaluate(t, q, v)
            self._remember(key, ev)
        return ev

    def rate(self, t: float, y: np.ndarray) -> np.ndarray:
        """The right-hand side dy/dt = [configuration_rate(q, v), a]."""
        try:
            with np.errstate(over="ignore", invalid="ignore"):
                ev = self.at_state(t, y)
        except ValueError:  # non-finite forces at a trial stage thrown deep into a surface:
            return np.full_like(y, np.nan)  # DOP853 rejects the step and retries a shorter one
        return ev.dy if ev.source == KERNEL else np.concatenate([configuration_rate(ev.q, ev.v), ev.a])

    def clear(self) -> None:
        """Forget the cached evaluations (the inputs or the contact set changed)."""
        self._cache.clear()

    def _remember(self, key, ev: Evaluation) -> None:
        if len(self._cache) > self.CACHE_SIZE:
            self._cache.clear()
        self._cache[key] = ev

    def native_step(self, t0: float, y0: np.ndarray):
        """The kernel's DOP853 step for an integration from (t0, y0) with the inputs and contact
        set held (kernel/stepper.py), or None where it does not apply: the kernel not loaded,
        Settings.stepper "python", time-varying references, a motion the kernel cannot follow."""
        from .kernel.stepper import native_step

        kern = self._kernel
        if not isinstance(kern, NativeKernel) or self.settings.stepper == "python":
            return None
        st, s = self.state, self.settings
        ref = st.reference
        if any(callable(x) for x in (ref.q_ref, ref.dq_ref, ref.tau_ff)) or not self.kernel_applies():
            return None
        q, v = self.split(np.asarray(y0, dtype=float))
        template = kern.packed_inputs(q, v, st.obj.motion.at(t0), self.torque(t0, q, v), st.contacts,
                                      omega=s.baumgarte_omega, zeta=s.baumgarte_zeta, compliant=st.compliant,
                                      support=st.obj.support)
        return native_step(kern, template, st.obj.motion, t0, ref.at(t0), self.k, self.b, self._step_end,
                           moving=ref.origin is not None)

    def _step_end(self, t: float, y: np.ndarray, out: np.ndarray, o: np.ndarray) -> None:
        """The kernel step's last stage `out`, the evaluation at its end, with the object's
        kinematics `o` it was made with (p, R, v, w, a, alpha): cached for the event functions."""
        q, v = self.split(y)
        obj = ObjectKinematics(o[0:3], o[3:12].reshape(3, 3), o[12:15], o[15:18], o[18:21], o[21:24])
        contacts = list(self.state.contacts)

        def python():
            return self.reference(t, q, v, contacts)

        ev = KernelEvaluation(self._kernel, out, t, q, v, obj, self.torque(t, q, v), contacts, python,
                              self.state.compliant)
        self._remember((t, y.tobytes()), ev)
