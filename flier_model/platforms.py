"""Platform models for co-simulation, FMI-free (their FMUs are thin wrappers in fmu_src/).

Every platform outputs the 18 `platform.*` signals of the flier's interface: the pose of its
frame (x, y, z in m; roll, pitch, yaw in rad, Z-Y-X), the velocity of its origin and its
angular velocity (world axes), and their accelerations. They are exact derivatives of each
other (analytic sums of sinusoids and polynomials, or the state of an ODE), which the flier's
contact constraints need.

- `PlatformMotion`: prescribed 6-DOF motion, per axis offset + A sin(2 pi t / T + phase)
  + ramp t^2 / 2.
- `ShipDeck`: a point on a ship's deck in irregular seas: JONSWAP spectrum, heave, roll and
  pitch through second-order transfer functions of a generic vessel.
- `Boat`: a light boat in heave (mass-spring-damper) pushed by the flier's `platform_wrench`.
"""
from __future__ import annotations

import math

import numpy as np

from flier_model.objects import rpy_to_matrix
from flier_model.ports import PLATFORM_SIGNALS, PLATFORM_UNITS, POSE, Port, PortValues
from flier_model.spatial import GRAVITY, cross

AXES = POSE
# Bounds for quantities that must be > 0: model descriptions can only state inclusive bounds.
POSITIVE_PERIOD = 1e-3      # s
POSITIVE_MASS = 1e-3        # kg
POSITIVE_STIFFNESS = 1e-3   # N/m
MAX_DAMPING_RATIO = 0.999   # the second-order responses are written for underdamped modes


def euler_zyx_to_world(rpy, drpy, ddrpy):
    """World angular velocity and acceleration of R = Rz(yaw) Ry(pitch) Rx(roll) from the
    angles and their first and second time derivatives."""
    _, th, ps = rpy
    dph, dth, dps = drpy
    cps, sps, cth, sth = math.cos(ps), math.sin(ps), math.cos(th), math.sin(th)
    e_yaw = np.array([0.0, 0.0, 1.0])
    e_pitch = np.array([-sps, cps, 0.0])
    e_roll = np.array([cps * cth, sps * cth, -sth])
    w = e_yaw * dps + e_pitch * dth + e_roll * dph
    de_pitch = dps * np.array([-cps, -sps, 0.0])
    de_roll = dps * np.array([-sps * cth, cps * cth, 0.0]) + dth * np.array([-cps * sth, -sps * sth, -cth])
    alpha = e_yaw * ddrpy[2] + e_pitch * ddrpy[1] + e_roll * ddrpy[0] + de_pitch * dth + de_roll * dph
    return w, alpha


def platform_signals(p, rpy, v, drpy, a, ddrpy) -> dict[str, float]:
    """The 18 outputs from position, angles and their derivatives."""
    w, alpha = euler_zyx_to_world(rpy, drpy, ddrpy)
    vals = [*p, *rpy, *v, *w, *a, *alpha]
    return {name: float(x) for name, x in zip(PLATFORM_SIGNALS, vals)}


class PlatformCore(PortValues):
    """Shared bookkeeping of the platform models (the same interface as CoSimFlier)."""

    def __init__(self, parameters: list[Port], inputs: list[Port] = ()):
        outputs = [Port(n, "real", "output", u, "platform frame motion, world axes")
                   for n, u in zip(PLATFORM_SIGNALS, PLATFORM_UNITS)]
        self.t: float | None = None
        super().__init__([*parameters, *inputs, *outputs])

    @property
    def initialized(self) -> bool:
        return self.t is not None

    def initialize(self, t0: float) -> list[str]:
        if self.problems:
            return list(self.problems.values())
        problem = self.prepare()
        if problem:
            return [problem]
        self.t = t0
        self.values.update(self.signals(t0))
        return []

    def prepare(self) -> str | None:
        return None

    def step(self, t: float, h: float) -> list[str]:
        refusals = self.step_refusals(t, h, self.t)
        if refusals:
            return refusals
        self.advance(t, h)
        self.t = t + h
        self.values.update(self.signals(self.t))
        return []

    def advance(self, t: float, h: float) -> None:
        """Integrate internal state over [t, t + h] (prescribed motions have none)."""

    def get_state(self):
        return {"values": dict(self.values), "problems": dict(self.problems), "t": self.t, "extra": self.extra_state()}

    def set_state(self, state):
        self.values, self.problems, self.t = dict(state["values"]), dict(state["problems"]), state["t"]
        self.restore_extra(state["extra"])
        self.prepare()

    def extra_state(self):
        """Internal state beyond the port values (prescribed motions have none)."""
        return None

    def restore_extra(self, extra) -> None:
        """Restore what extra_state returned."""


class PlatformMotion(PlatformCore):
    """Prescribed motion: per axis q(t) = offset + amplitude sin(2 pi t / period + phase) + ramp t^2 / 2
    (ramp: a constant acceleration, m/s^2 or rad/s^2); period 0 means no sinusoid."""

    def __init__(self):
        params = []
        for axis, unit in zip(AXES, ("m",) * 3 + ("rad",) * 3):
            params += [Port(f"{axis}.offset", "real", "parameter", unit, f"{axis}: constant part"),
                       Port(f"{axis}.amplitude", "real", "parameter", unit, f"{axis}: sinusoid amplitude"),
                       Port(f"{axis}.period", "real", "parameter", "s", f"{axis}: sinusoid period (0: none)", min=0.0),
                       Port(f"{axis}.phase", "real", "parameter", "rad", f"{axis}: sinusoid phase"),
                       Port(f"{axis}.ramp", "real", "parameter", unit + "/s2", f"{axis}: constant acceleration")]
        super().__init__(params)

    def signals(self, t: float) -> dict[str, float]:
        q, dq, ddq = np.zeros(6), np.zeros(6), np.zeros(6)
        for i, axis in enumerate(AXES):
            def value(k, axis=axis):
                return self.values[f"{axis}.{k}"]

            q[i] = value("offset") + 0.5 * value("ramp") * t * t
            dq[i] = value("ramp") * t
            ddq[i] = value("ramp")
            if value("period") > 0:
                om = 2 * math.pi / value("period")
                arg = om * t + value("phase")
                q[i] += value("amplitude") * math.sin(arg)
                dq[i] += value("amplitude") * om * math.cos(arg)
                ddq[i] -= value("amplitude") * om * om * math.sin(arg)
        return platform_signals(q[:3], q[3:], dq[:3], dq[3:], ddq[:3], ddq[3:])


def jonswap(omega: np.ndarray, hs: float, tp: float, gamma: float) -> np.ndarray:
    """JONSWAP spectral density S(omega) (m^2 s/rad) for significant height hs (m), peak period tp (s)."""
    wp = 2 * math.pi / tp
    sigma = np.where(omega <= wp, 0.07, 0.09)
    r = np.exp(-((omega - wp) ** 2) / (2 * sigma ** 2 * wp ** 2))
    pm = 5.0 / 16.0 * hs ** 2 * wp ** 4 * omega ** -5.0 * np.exp(-1.25 * (wp / omega) ** 4)
    return (1 - 0.287 * math.log(gamma)) * pm * gamma ** r


def second_order_response(omega: np.ndarray, period: float, damping: float) -> np.ndarray:
    """H(i omega) = wn^2 / (wn^2 - omega^2 + 2 i zeta wn omega): a generic vessel DOF."""
    wn = 2 * math.pi / period
    return wn ** 2 / (wn ** 2 - omega ** 2 + 2j * damping * wn * omega)


class ShipDeck(PlatformCore):
    """A point on a ship's deck in irregular seas (deep water, long-crested waves).

    The wave elevation at the motion centre is a sum of N components of a JONSWAP spectrum
    (frequencies evenly spaced in [0.5, 3] x peak, random phases from the seed). Heave follows
    the elevation, pitch the slope along the ship, roll the slope across it, each through a
    second-order transfer function (natural period, damping ratio). The deck point sits at
    (deck.x, deck.y, deck.z) in ship axes from the motion centre; its motion includes what
    rotation induces there (omega x r and alpha x r + omega x (omega x r)).
    """

    def __init__(self):
        def real_parameter(n, u, d, s, **bounds):
            return Port(n, "real", "parameter", u, d, s, **bounds)

        period = dict(min=POSITIVE_PERIOD)
        damping = dict(min=0.0, max=MAX_DAMPING_RATIO)
        params = [
            real_parameter("Hs", "m", "significant wave height", 3.25, min=0.0),
            real_parameter("Tp", "s", "peak period", 9.7, **period),
            real_parameter("gamma", "", "JONSWAP peak enhancement", 3.3, min=1.0),
            real_parameter("heading", "rad", "wave heading relative to the bow (0: head seas, pi/2: beam seas)",
                           math.pi / 4),
            Port("seed", "integer", "parameter", "", "random seed of the phases", 1),
            Port("components", "integer", "parameter", "", "number of wave components", 60, min=1, max=2000),
            real_parameter("heave.period", "s", "heave natural period", 8.0, **period),
            real_parameter("heave.damping", "", "heave damping ratio", 0.3, **damping),
            real_parameter("roll.period", "s", "roll natural period", 12.0, **period),
            real_parameter("roll.damping", "", "roll damping ratio", 0.08, **damping),
            real_parameter("pitch.period", "s", "pitch natural period", 7.0, **period),
            real_parameter("pitch.damping", "", "pitch damping ratio", 0.25, **damping),
            real_parameter("deck.x", "m", "deck point forward of the motion centre", 10.0),
            real_parameter("deck.y", "m", "deck point to port of the motion centre", 3.0),
            real_parameter("deck.z", "m", "deck point above the motion centre", 2.0),
        ]
        super().__init__(params)
        self._components = None

    def prepare(self):
        v = self.values
        n = int(v["components"])
        wp = 2 * math.pi / v["Tp"]
        omega = np.linspace(0.5 * wp, 3.0 * wp, n)
        dw = omega[1] - omega[0] if n > 1 else wp
        amp = np.sqrt(2 * jonswap(omega, v["Hs"], v["Tp"], v["gamma"]) * dw)
        phase = np.random.default_rng(int(v["seed"])).uniform(0, 2 * math.pi, n)
        k = omega ** 2 / GRAVITY  # deep-water wave number
        # The waves come from the heading (0: head seas), travelling along -x' with x' pointing
        # to where they come from: eta = Re(a e^{i(omega t + phase + k x')}), so the slope
        # d(eta)/dx' is Re(i k a e^{...}), a quarter period ahead of the elevation. Bow up (slope
        # along the ship rising forward) is negative pitch; port side up is positive roll.
        slope = 1j * k * amp
        self._components = {
            "omega": omega, "phase": phase, "amp": amp,
            "heave": amp * second_order_response(omega, v["heave.period"], v["heave.damping"]),
            "pitch": (-slope * math.cos(v["heading"])
                      * second_order_response(omega, v["pitch.period"], v["pitch.damping"])),
            "roll": slope * math.sin(v["heading"]) * second_order_response(omega, v["roll.period"], v["roll.damping"]),
        }
        return None

    def elevation(self, t: float) -> float:
        c = self._components
        return float(np.sum(c["amp"] * np.cos(c["omega"] * t + c["phase"])))

    def motions(self, t) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Heave (m), roll and pitch (rad), each with its first and second time derivative, at
        the times t (s, an array): the same sums `signals` evaluates one instant at a time, for
        the operability estimators (co_sim/operability.py) that need whole records."""
        c = self._components
        t = np.asarray(t, dtype=float)
        phase = np.exp(1j * (np.multiply.outer(t, c["omega"]) + c["phase"]))
        w = c["omega"]
        return {key: ((phase @ c[key]).real, (phase @ (1j * w * c[key])).real, (phase @ (-w * w * c[key])).real)
                for key in ("heave", "roll", "pitch")}

    def _dof(self, key: str, t: float):
        c = self._components
        z = c[key] * np.exp(1j * (c["omega"] * t + c["phase"]))
        w = c["omega"]
        return float(np.sum(z.real)), float(np.sum((1j * w * z).real)), float(np.sum((-w * w * z).real))

    def signals(self, t: float) -> dict[str, float]:
        heave, roll, pitch = (self._dof(k, t) for k in ("heave", "roll", "pitch"))
        rpy, drpy, ddrpy = (np.array([roll[i], pitch[i], 0.0]) for i in range(3))
        w, alpha = euler_zyx_to_world(rpy, drpy, ddrpy)
        R = rpy_to_matrix(*rpy)
        r = R @ np.array([self.values["deck.x"], self.values["deck.y"], self.values["deck.z"]])
        p = np.array([0.0, 0.0, heave[0]]) + r
        v = np.array([0.0, 0.0, heave[1]]) + cross(w, r)  # spatial.cross: numpy's costs 25 us a call on 3-vectors
        a = np.array([0.0, 0.0, heave[2]]) + cross(alpha, r) + cross(w, cross(w, r))
        return platform_signals(p, rpy, v, drpy, a, ddrpy)


class Boat(PlatformCore):
    """A light boat in heave, pushed by the flier: m z'' + c z' + k z = f_z, with z the deck's
    displacement from its unloaded equilibrium and f_z the vertical force the flier exerts on it
    (input `wrench.fz`, N, world z). Integrated exactly over each step for the input held
    constant (the step response of a damped oscillator)."""

    def __init__(self):
        params = [Port("mass", "real", "parameter", "kg", "boat mass", 300.0, min=POSITIVE_MASS),
                  Port("stiffness", "real", "parameter", "N/m", "heave stiffness rho g A_waterplane", 40000.0,
                       min=POSITIVE_STIFFNESS),
                  Port("damping", "real", "parameter", "N.s/m", "heave damping", 4000.0, min=0.0)]
        inputs = [Port("wrench.fz", "real", "input", "N", "vertical force of the flier on the boat, world z")]
        super().__init__(params, inputs)
        self.z = np.zeros(2)  # displacement (m), velocity (m/s)


    def _system(self):
        m, k, c = self.values["mass"], self.values["stiffness"], self.values["damping"]
        return np.array([[0.0, 1.0], [-k / m, -c / m]]), np.array([0.0, 1.0 / m])

    def advance(self, t, h):
        from scipy.linalg import expm
        A, B = self._system()
        M = expm(np.block([[A, B[:, None]], [np.zeros((1, 3))]]) * h)  # exact zero-order-hold step
        self.z = M[:2, :2] @ self.z + M[:2, 2] * self.values["wrench.fz"]

    def signals(self, t):
        A, B = self._system()
        acc = (A @ self.z + B * self.values["wrench.fz"])[1]
        zero = np.zeros(3)
        return platform_signals([0.0, 0.0, self.z[0]], zero, [0.0, 0.0, self.z[1]], zero, [0.0, 0.0, acc], zero)

    def extra_state(self):
        return self.z.copy()

    def restore_extra(self, extra):
        self.z = np.array(extra)
