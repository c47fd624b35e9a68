"""The compiled evaluation kernel: `dynamics.evaluate` in one native call (issue 10).

The pure-Python `dynamics.evaluate` is the reference implementation; this package computes the
same `Evaluation` in C++ against Pinocchio's C++ API (kernel.cpp, a line-by-line transcription)
for the contact sets it covers: every sole NONE, FULL, EDGE or CORNER with its no-slip rows
(the paper's contact, and a sticking contact under friction) or slipping under Coulomb friction
(`SoleContact.slip` set: the slip rows of friction.py, the reaction system then not symmetric),
several soles, the soft-contact spheres (`SoftContact`) including the corner spheres of
compliant soles, Baumgarte terms. Which contact slips, and with what radius and coefficient, the
kernel asks its contact modes (`ContactMode.kernel_slip`); without a mode that answers, a contact
is evaluated with its no-slip rows, as the reference does.

Everything an `Evaluation` holds is computed by the kernel (a, H, feet, rows, reactions, gaps,
soft); the numpy views on its output buffer are made on first access; its `source` is "kernel".
The Python reference's evaluation of the same instant is there on request (`reference()`).

Interface: ctypes with raw double pointers (no new dependency, no Python headers): one input
buffer (q, v, tau, the object's kinematics, the contact set, omega, zeta) and one output buffer
per call. The model goes to C++ once, through Pinocchio's own binary serialization of the very
`pin.Model` Python uses (sole and corner frames included), so the two are the same model to the
bit; its nq, nv, joints and frames are checked against Python's.

The integrator's steps over a segment the kernel covers are taken in C++ too: stepper.py.

`Settings.kernel`: "auto" (the kernel where it applies and can be built, else Python, with one
warning), "python" (always the reference), "native" (the kernel, an error if it cannot be built).
The environment variable FLIER_KERNEL (python or native) decides what "auto" means. The choice
is the simulation's evaluator's (flier_model/evaluator.py).
"""
from __future__ import annotations

import ctypes
import os
import tempfile
import warnings

import numpy as np

from ..contact import Character, ConstraintRows, FootKinematics, free_axis_of_edge
from ..dynamics import Evaluation, SoleReaction
from ..objects import SupportRegion
from ..soft_contact import SoftContactResult

# One sole's contact in the input buffer, as kernel.cpp's CONTACT_BLOCK (checked at load):
# character, corner count, corner indices (2), free axis, compliant, anchor_p (3), anchor_R (9);
# the slip: flag (contact.slip set), stored direction (3, zero padded), its length (0: no mode of the
# kernel has the contact slip, so its rows stay the no-slip ones), rho, mu_k.
CONTACT_BLOCK = 25
SLIP_FLAG, SLIP_DIRECTION, SLIP_LENGTH, SLIP_RHO, SLIP_MU = 18, 19, 22, 23, 24

__all__ = ["KernelEvaluation", "KernelUnavailable", "NativeKernel", "load_library", "warn_once"]


class KernelUnavailable(RuntimeError):
    """The kernel cannot be used here (not built, or the model does not fit it), and why."""


_LIB = None
_LIB_ERROR: str | None = None
_WARNED: set[str] = set()


def warn_once(message: str) -> None:
    """A RuntimeWarning, once per message and process (the kernel cannot be used, and why)."""
    if message not in _WARNED:
        _WARNED.add(message)
        warnings.warn(message, RuntimeWarning, stacklevel=3)


def load_library():
    """The kernel library (ctypes), built at first use; raises KernelUnavailable if it cannot be."""
    global _LIB, _LIB_ERROR
    if _LIB is not None:
        return _LIB
    if _LIB_ERROR is not None:
        raise KernelUnavailable(_LIB_ERROR)
    from .build import KernelBuildError, compile_kernel

    try:
        path = compile_kernel()
        lib = ctypes.CDLL(str(path))
    except (KernelBuildError, OSError) as exc:
        _LIB_ERROR = f"the compiled kernel is not available ({exc}); the Python reference evaluates instead"
        raise KernelUnavailable(_LIB_ERROR) from exc
    P, I, D, C = ctypes.c_void_p, ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_double), ctypes.c_char_p
    lib.flier_kernel_create.restype = P
    lib.flier_kernel_create.argtypes = [C, I, I, D, I, D, D, ctypes.c_char_p, ctypes.c_int]
    lib.flier_kernel_info.argtypes = [P, I]
    lib.flier_kernel_joint_name.argtypes = [P, ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
    lib.flier_kernel_evaluate.restype = ctypes.c_int
    lib.flier_kernel_evaluate.argtypes = [P, ctypes.c_void_p, ctypes.c_void_p]
    lib.flier_kernel_destroy.argtypes = [P]
    lib.flier_kernel_time.restype = ctypes.c_int
    lib.flier_stepper_create.restype = P
    lib.flier_stepper_create.argtypes = [P, ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p,
                                         ctypes.c_void_p]
    lib.flier_stepper_step.restype = ctypes.c_int
    lib.flier_stepper_step.argtypes = [P] + [ctypes.c_void_p] * 7
    lib.flier_stepper_extras.restype = ctypes.c_int
    lib.flier_stepper_extras.argtypes = [P] + [ctypes.c_void_p] * 3
    lib.flier_stepper_rosenbrock_step.restype = ctypes.c_int
    lib.flier_stepper_rosenbrock_step.argtypes = [P] + [ctypes.c_void_p] * 7
    lib.flier_stepper_destroy.argtypes = [P]
    lib.flier_kernel_time.argtypes = [P, ctypes.c_void_p, ctypes.c_int, D]
    _LIB = lib
    return lib


def _ints(values) -> ctypes.Array:
    values = [int(x) for x in values]
    return (ctypes.c_int * max(len(values), 1))(*values)


def _doubles(values) -> ctypes.Array:
    values = [float(x) for x in values]
    return (ctypes.c_double * max(len(values), 1))(*values)


def _layout(nq: int, nv: int, nsoles: int, nspheres: int) -> dict:
    """Offsets in the output buffer, as kernel.cpp's Layout::make."""
    sole = {}
    k = 0
    for name, size in (("R_S", 9), ("p_center", 3), ("J_center", 6 * nv), ("drift_center", 6), ("p_corners", 12),
                       ("J_corners", 12 * nv), ("drift_corners", 12), ("gaps", 4), ("m", 1), ("J", 6 * nv),
                       ("A", 6), ("s", 6), ("s_dot", 6), ("p_point", 3), ("rot_axes", 9), ("F", 6), ("force", 3),
                       ("torque", 3), ("normal", 1), ("cop", 2), ("margins", 4),
                       ("mk", 1), ("E", 18), ("G", 3 * nv)):  # a slipping contact's kept rows (0: sticking), E, G
        sole[name] = k
        k += size
    out = {"qdot": 0, "a": nq, "H": nq + nv, "soles": nq + nv + nv * nv, "sole_size": k, "sole": sole}
    k = out["soles"] + nsoles * k
    for name, size in (("gen", nv), ("force", 3), ("torque", 3), ("depth", 1), ("hit", nspheres),
                       ("C", 3 * nspheres), ("f", 3 * nspheres)):
        out["soft_" + name] = k
        k += size
    out["size"] = k
    return out


def check_same_model(name: str, got: tuple, pm) -> None:
    """Refuse a C++ model (nq, nv, njoints, nframes, joint names) that is not the Python one."""
    want = (pm.nq, pm.nv, pm.njoints, pm.nframes, list(pm.names))
    if tuple(got) != want:
        raise KernelUnavailable(f"model {name!r}: the kernel's C++ model differs from the Python one "
                                f"(nq, nv, njoints, nframes, joints: {tuple(got[:4])} {list(got[4])} against "
                                f"{want[:4]} {want[4]}); the Python reference evaluates instead")


class NativeKernel:
    """The kernel for one model, soft contact and contact modes (one Pinocchio Data: not for
    several threads). `modes` (contact_modes.py) say which contacts slip, with what radius and
    coefficient (`ContactMode.kernel_slip`).

    Raises:
        KernelUnavailable: the library cannot be built or loaded, or the C++ model differs from
            the Python one (nq, nv, joint order, frames).
    """

    def __init__(self, model, soft=None, modes=()):
        lib = load_library()
        self.lib = lib
        self.model = model
        self.soft = soft
        self.modes = tuple(modes)
        pm = model.pin_model_no_gravity
        ns = len(model.soles)
        sole_ints = []
        for fid, corners in zip(model.sole_frame_ids, model.corner_frame_ids):
            sole_ints += [fid, *corners]
        dims = [x for s in model.soles for x in (s.length, s.width)]
        group_ints, sphere_dbls = [], []
        nspheres = 0
        law = [0.0] * 5
        if soft is not None:
            for j, centers, radii, _, sole in soft._groups:
                group_ints += [int(j), -1 if sole is None else int(sole), len(radii)]
                for c, r in zip(centers, radii):
                    sphere_dbls += [*c, r]
                nspheres += len(radii)
            lw = soft.law
            law = [lw.stiffness, lw.exponent, lw.dissipation, lw.friction, lw.slip_speed]
        fd, path = tempfile.mkstemp(suffix=".pinmodel")
        os.close(fd)
        err = ctypes.create_string_buffer(512)
        try:
            pm.saveToBinary(path)
            handle = lib.flier_kernel_create(path.encode(), _ints([ns, nspheres, len(group_ints) // 3]),
                                             _ints(sole_ints), _doubles(dims), _ints(group_ints),
                                             _doubles(sphere_dbls), _doubles(law), err, len(err))
        finally:
            os.unlink(path)
        if not handle:
            raise KernelUnavailable(f"model {model.name!r}: the kernel cannot load it: {err.value.decode()}")
        self.handle = handle
        info = (ctypes.c_int * 6)()
        lib.flier_kernel_info(handle, info)
        names = []
        buf = ctypes.create_string_buffer(256)
        for i in range(info[2]):
            lib.flier_kernel_joint_name(handle, i, buf, len(buf))
            names.append(buf.value.decode())
        try:
            check_same_model(model.name, (info[0], info[1], info[2], info[3], names), pm)
        except KernelUnavailable:
            self.close()
            raise
        self.nq, self.nv, self.nsoles, self.nspheres = pm.nq, pm.nv, ns, nspheres
        self.L = _layout(pm.nq, pm.nv, ns, nspheres)
        if self.L["size"] != info[4] or info[5] != CONTACT_BLOCK:
            self.close()
            raise KernelUnavailable("the kernel's output layout differs from the adapter's (stale library?)")
        n = pm.nv - 6
        self._o_obj = pm.nq + pm.nv + n
        self._o_contacts = self._o_obj + 24
        self._o_tail = self._o_contacts + CONTACT_BLOCK * ns
        self._in = np.zeros(self._o_tail + 12 + 4 * ns)  # see kernel.cpp: evaluate's tail
        self._in_ptr = self._in.ctypes.data
        self._contact_key = None
        self._contact_ref = None
        self._obj = None
        self._support = None
        if soft is not None:
            self._links = np.array(soft.links, dtype=object)

    def close(self) -> None:
        if getattr(self, "handle", None):
            self.lib.flier_kernel_destroy(self.handle)
            self.handle = None

    def __del__(self):
        self.close()

    @staticmethod
    def supports(contacts) -> bool:
        """Whether the kernel covers this contact set: every contact sticking or slipping with a
        slip direction of its tangential size (3 for FULL and EDGE, 2 for a corner)."""
        return all(c is None or c.slip is None or len(c.slip) == (2 if c.character == Character.CORNER else 3)
                   for c in contacts)

    def slip_of(self, contact, i: int):
        """(rho, mu_k) of sole i's contact if a mode of the kernel has it slip, else None."""
        for mode in self.modes:
            slip = mode.kernel_slip(contact, i)
            if slip is not None:
                return slip
        return None

    def _pack_contacts(self, contacts, compliant) -> None:
        key = (tuple(id(c) for c in contacts), compliant)
        if key == self._contact_key:
            return
        block = np.zeros((self.nsoles, CONTACT_BLOCK))
        for i, c in enumerate(contacts):
            block[i, 5] = 1.0 if i in compliant else 0.0
            if c is None:
                continue
            ch = c.character
            block[i, 0] = int(ch)
            if ch == Character.CORNER:
                idx = sorted(c.corners)
            elif ch == Character.EDGE:
                idx = list(c.edge_corners())
                block[i, 4] = free_axis_of_edge(c)
            else:
                idx = []
            block[i, 1] = len(idx)
            block[i, 2:2 + len(idx)] = idx
            block[i, 6:9] = c.anchor_p
            block[i, 9:18] = np.asarray(c.anchor_R, dtype=float).reshape(9)
            if c.slip is None:
                continue
            block[i, SLIP_FLAG] = 1.0
            slip = self.slip_of(c, i)
            if slip is not None:
                d = np.asarray(c.slip, dtype=float)
                block[i, SLIP_DIRECTION:SLIP_DIRECTION + len(d)] = d
                block[i, SLIP_LENGTH] = len(d)
                block[i, SLIP_RHO], block[i, SLIP_MU] = slip
        self._in[self._o_contacts:self._o_tail] = block.reshape(-1)
        held = np.zeros((self.nsoles, 4))  # the corners each rigid contact holds (its spheres stand aside)
        for i, c in enumerate(contacts):
            if c is not None:
                held[i, sorted(c.corners)] = 1.0
        self._in[self._o_tail + 12:] = held.reshape(-1)
        self._contact_key = key
        self._contact_ref = (list(contacts), compliant)  # keeps the ids of the key alive

    def evaluate(self, t, q, v, obj, tau, contacts, *, omega, zeta, compliant=frozenset(), python=None,
                 support: SupportRegion = SupportRegion.plane()):
        """The Evaluation (a KernelEvaluation), or None where the kernel does not apply (see
        `supports`) or fails (non-finite input, H not positive definite): the caller then takes
        the Python reference, which raises what it raises."""
        if not self.supports(contacts):
            return None
        self._pack(q, v, obj, tau, contacts, omega, zeta, compliant, support)
        out = np.empty(self.L["size"])
        status = self.lib.flier_kernel_evaluate(self.handle, self._in_ptr, out.ctypes.data)
        if status != 0:
            return None
        return KernelEvaluation(self, out, t, q, v, obj, tau, list(contacts), python, frozenset(compliant))

    def packed_inputs(self, q, v, obj, tau, contacts, *, omega, zeta, compliant, support) -> np.ndarray:
        """A copy of the input buffer of an evaluation (what one integration segment holds fixed:
        the contact set, Baumgarte terms, soft contact, support; stepper.py)."""
        self._pack(q, v, obj, tau, contacts, omega, zeta, compliant, support)
        return self._in.copy()

    def _pack(self, q, v, obj, tau, contacts, omega, zeta, compliant, support) -> None:
        """The input buffer of an evaluation (kernel.cpp's evaluate: q, v, tau, the object's
        kinematics, the contact set, the tail), re-packing only what changed since the last."""
        buf = self._in
        nq, nv = self.nq, self.nv
        buf[:nq] = q
        buf[nq:nq + nv] = v
        buf[nq + nv:self._o_obj] = tau
        if obj is not self._obj:
            o = self._o_obj
            buf[o:o + 3] = obj.p
            buf[o + 3:o + 12] = obj.R.reshape(9)
            buf[o + 12:o + 15] = obj.v
            buf[o + 15:o + 18] = obj.w
            buf[o + 18:o + 21] = obj.a
            buf[o + 21:o + 24] = obj.alpha
            self._obj = obj
        compliant = frozenset(compliant)
        self._pack_contacts(contacts, compliant)
        tail = self._o_tail
        buf[tail] = omega
        buf[tail + 1] = zeta
        buf[tail + 2] = 1.0 if self.soft is not None else 0.0
        if support is not self._support:
            half = support.half_plane
            buf[tail + 3:tail + 12] = (float(support != SupportRegion.plane()), support.x_min, support.x_max,
                                       support.y_min, support.y_max, float(half is not None),
                                       *(half if half is not None else (0.0, 0.0, 0.0)))
            self._support = support

    def time_last_input(self, reps: int = 2000) -> tuple[float, float]:
        """Microseconds per call, timed in C++, of crba + nonLinearEffects alone and of the whole
        evaluation, at the state of the last `evaluate` (the benchmark's floor; not for physics)."""
        us = (ctypes.c_double * 2)()
        if self.lib.flier_kernel_time(self.handle, self._in_ptr, int(reps), us) != 0:
            raise RuntimeError("the kernel could not evaluate the last input")
        return us[0], us[1]


class KernelEvaluation(Evaluation):
    """An Evaluation whose fields are views on the kernel's output, made on first access."""

    def __init__(self, kernel: NativeKernel, out: np.ndarray, t, q, v, obj, tau, contacts, python,
                 compliant=frozenset()):
        d = self.__dict__
        d["t"], d["q"], d["v"], d["obj"], d["tau"], d["contacts"] = t, q, v, obj, tau, contacts
        d["compliant"] = compliant  # the soles in compliant contact
        d["source"] = "kernel"
        nq, nv = kernel.nq, kernel.nv
        d["a"] = out[nq:nq + nv]
        d["dy"] = out[:nq + nv]  # [configuration_rate(q, v), a]: the integrator's right-hand side
        d["_kernel"], d["_out"], d["_python"] = kernel, out, python

    def _sole(self, i: int, name: str, size: int) -> np.ndarray:
        L = self._kernel.L
        o = L["soles"] + i * L["sole_size"] + L["sole"][name]
        return self._out[o:o + size]

    @property
    def H(self) -> np.ndarray:
        d = self.__dict__
        if "H" not in d:
            nq, nv = self._kernel.nq, self._kernel.nv
            d["H"] = self._out[nq + nv:nq + nv + nv * nv].reshape(nv, nv)
        return d["H"]

    @property
    def feet(self) -> list[FootKinematics]:
        d = self.__dict__
        if "feet" not in d:
            nv = self._kernel.nv
            s = self._sole
            d["feet"] = [FootKinematics(s(i, "R_S", 9).reshape(3, 3), s(i, "p_center", 3),
                                        s(i, "J_center", 6 * nv).reshape(6, nv), s(i, "drift_center", 6),
                                        s(i, "p_corners", 12).reshape(4, 3),
                                        s(i, "J_corners", 12 * nv).reshape(4, 3, nv),
                                        s(i, "drift_corners", 12).reshape(4, 3))
                         for i in range(self._kernel.nsoles)]
        return d["feet"]

    @property
    def gaps(self) -> list[np.ndarray]:
        d = self.__dict__
        if "gaps" not in d:
            d["gaps"] = [self._sole(i, "gaps", 4) for i in range(self._kernel.nsoles)]
        return d["gaps"]

    @property
    def rows(self) -> list[ConstraintRows | None]:
        """Each contact's rows in its mode: the kernel's rows, and for a slipping contact its slip
        rows as friction.slip_rows makes them (the kept rows 2 .. 2 + mk of the full ones, G, E)."""
        d = self.__dict__
        if "rows" not in d:
            K = self._kernel
            nv = K.nv
            out = []
            for i, c in enumerate(self.contacts):
                if c is None:
                    out.append(None)
                    continue
                m = c.character.m
                k = m - 3
                s = self._sole
                full = ConstraintRows(s(i, "J", m * nv).reshape(m, nv), s(i, "A", m), s(i, "s", m),
                                      s(i, "s_dot", m), s(i, "p_point", 3), s(i, "rot_axes", 3 * k).reshape(k, 3))
                mk = int(s(i, "mk", 1)[0])
                if mk == 0:
                    out.append(full)
                    continue
                kept = slice(2, 2 + mk)
                out.append(ConstraintRows(full.J[kept], full.A[kept], full.s[kept], full.s_dot[kept], full.p_point,
                                          full.rot_axes, force_rows=s(i, "G", mk * nv).reshape(mk, nv),
                                          expand=s(i, "E", m * mk).reshape(m, mk), full=full))
            d["rows"] = out
        return d["rows"]

    @property
    def reactions(self) -> list[SoleReaction | None]:
        d = self.__dict__
        if "reactions" not in d:
            out = []
            s = self._sole
            for i, c in enumerate(self.contacts):
                if c is None:
                    out.append(None)
                    continue
                ch = c.character
                nm = {Character.FULL: 4, Character.EDGE: 2}.get(ch, 0)
                ncop = {Character.FULL: 2, Character.EDGE: 1}.get(ch, 0)
                out.append(SoleReaction(ch, s(i, "F", ch.m), s(i, "force", 3), s(i, "torque", 3),
                                        float(s(i, "normal", 1)[0]), s(i, "cop", ncop), s(i, "margins", nm)))
            d["reactions"] = out
        return d["reactions"]

    @property
    def soft(self) -> SoftContactResult | None:
        d = self.__dict__
        if "soft" not in d:
            K = self._kernel
            if K.soft is None:
                d["soft"] = None
            else:
                L, out, ns = K.L, self._out, K.nspheres
                hit = np.nonzero(out[L["soft_hit"]:L["soft_hit"] + ns])[0]
                C = out[L["soft_C"]:L["soft_C"] + 3 * ns].reshape(ns, 3)[hit]
                f = out[L["soft_f"]:L["soft_f"] + 3 * ns].reshape(ns, 3)[hit]
                nv = K.nv
                d["soft"] = SoftContactResult(out[L["soft_gen"]:L["soft_gen"] + nv],
                                              out[L["soft_force"]:L["soft_force"] + 3],
                                              out[L["soft_torque"]:L["soft_torque"] + 3],
                                              tuple(dict.fromkeys(K.soft.links[i] for i in hit)), C, f,
                                              float(out[L["soft_depth"]]), hit,
                                              # not returned by the kernel (outputs are taken from
                                              # the reference's evaluations): NaN, never a silent 0
                                              np.full((len(hit), 3), np.nan))
        return d["soft"]

    def reference(self) -> Evaluation:
        """The Python reference's Evaluation of the same instant (computed once, then kept)."""
        d = self.__dict__
        if "_reference" not in d:
            if self._python is None:
                raise AttributeError("no Python reference to fall back to")
            d["_reference"] = self._python()
        return d["_reference"]

    def __getattr__(self, name):  # only for attributes not found otherwise
        raise AttributeError(f"the kernel's evaluation has no attribute {name!r}: it holds the fields of an "
                             "Evaluation (t, q, v, obj, tau, a, H, feet, rows, reactions, gaps, soft, contacts, "
                             "compliant, source) and dy; reference() gives the Python reference's evaluation")
