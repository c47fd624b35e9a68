"""A standing humanoid on a rotating, accelerating platform (issue 8, item 1).

The paper humanoid stands on both flat soles (the "stand" posture of the co-simulation cases,
knees bent 0.1 rad; k = 3000, b = 60 on joints 1..14 as co_sim/cases/heave.toml) on a platform
that heaves, surges, rolls and pitches (sinusoids) with a pitch ramp, so that its angular
velocity and angular acceleration are never zero. The platform follows the law of
flier_model/platforms.PlatformMotion (per axis offset + A sin(2 pi t / T + phase) + ramp t^2 / 2).
The same case runs through the library (the motion written here as a PrescribedMotion with
exact derivatives) and through Flier.fmu coupled to PlatformMotion.fmu with fmpy.

The oracles do not share the code under test:
- momentum: the sum of the sole reactions (world axes) equals the rate of the whole body's
  linear momentum minus m g, and their moment about the mass centre the rate of the angular
  momentum about it, the rates from Pinocchio's centroidal dynamics
  (computeCentroidalMomentumTimeVariation with the solved accelerations; in the FMU, central
  differences of computeCentroidalMomentum of the state rebuilt from the outputs);
- anchoring: every sole corner, from Pinocchio's forward kinematics, keeps its coordinates in
  the platform frame (the platform pose from this file's own kinematics of the law, or the
  PlatformMotion FMU's outputs);
- ZMP = CoP, and the ZMP from Pinocchio's centroidal wrench;
- the ZMP inside the convex hull of the touching sole corners (the support polygon, item 7);
- invariance: the same run in a yawed and translated world frame gives the same event times
  and the same quantities relative to the platform.
The amplitudes keep both soles in full contact (the CoP stays > 20 mm inside each sole edge).
Checked against a deliberate fault: with the platform's angular acceleration dropped from the
rotational contact rows (contact.constraint_rows, A^c), the anchoring tests fail (library drift
4.5e-5 m, FMU 1.0e-8 m) and so does the FMU-against-library test (2.5e-4 rad).

Also here: the Bioloid in double support on the rolling platform. Its legs have no hip yaw, so
with both soles flat the 12 sole rows are redundant (the reaction system's smallest singular value
is round-off, 1e-21 to 1e-12 of the largest, and drifts); its reactions are the minimum-norm
solution (dynamics.solve_reactions), checked against one built here from Pinocchio's quantities.
"""
import math
import shutil

import numpy as np
import pinocchio as pin
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from scipy.spatial import ConvexHull

from flier_model.contact import Character
from flier_model.models import paper_humanoid
from flier_model.models.paper_humanoid import STAND_POSTURE
from flier_model.objects import ContactObject, ObjectKinematics, PrescribedMotion
from flier_model.platforms import PlatformMotion
from flier_model.simulator import Simulator, place_on_object
from flier_model.zmp import cop, zmp

AXES = ("x", "y", "z", "roll", "pitch", "yaw")
KEYS = ("offset", "amplitude", "period", "phase", "ramp")
# The platform law, PlatformMotion's parameters per axis: (offset, amplitude, period, phase,
# ramp). The pitch phase makes the pitch acceleration zero at t = 0 (A w^2 sin(phase) = ramp),
# the other sinusoids start at phase 0, so the platform's acceleration starts at zero and does
# not shake the body's stiff PD modes (which would make the integrator crawl). Heave 10 mm,
# surge 10 mm, roll and pitch 5 mrad; the pitch ramp 0.05 rad/s^2; angular accelerations up
# to 0.2 rad/s^2.
PITCH_RAMP, PITCH_A, PITCH_T = 0.05, 0.005, 1.2
LAW = {
    "x": (0.0, 0.01, 1.1, 0.0, 0.0),
    "z": (0.0, 0.01, 1.0, 0.0, 0.0),
    "roll": (0.0, 0.005, 1.0, 0.0, 0.0),
    "pitch": (0.0, PITCH_A, PITCH_T, math.asin(PITCH_RAMP / (PITCH_A * (2 * math.pi / PITCH_T) ** 2)), PITCH_RAMP),
}
PLACE = dict(x=0.4, y=-0.3)          # the torso's place on the platform (m, platform frame):
#                                      away from its origin, so alpha x d and w x (w x d) matter
YAW, SHIFT = 0.7, (1.5, -2.0, 0.3)   # the second world frame: yawed by 0.7 rad and translated
GAINS_K = [3000.0] * 14 + [20.0] * 4  # co_sim/cases/heave.toml
GAINS_B = [60.0] * 14 + [5.0] * 4
T_LIB = 0.3                           # s of simulated time (wall time: the humanoid is stiff)
T_FMU = 0.3
H_FMU = 1e-3                          # s, communication step
PROBES = (50, 100, 150, 200, 250)     # communication steps after which the FMU is probed
DELTA = 1e-4                          # s, half width of the central differences in the FMU


def law(yaw: float = 0.0, shift=(0.0, 0.0, 0.0), axes: dict = LAW) -> dict:
    """PlatformMotion parameters of LAW seen from a world frame yawed by `yaw` and shifted by
    `shift`: R' = Rz(yaw) R, p' = Rz(yaw) p + shift. The surge (x) sinusoid splits into x and y
    sinusoids of the same period and phase; roll and pitch stay Euler angles under the yaw."""
    p = {f"{a}.{k}": 0.0 for a in AXES for k in KEYS}
    for a, vals in axes.items():
        p.update({f"{a}.{k}": v for k, v in zip(KEYS, vals)})
    assert p["y.amplitude"] == p["x.offset"] == p["x.ramp"] == 0.0
    c, s = math.cos(yaw), math.sin(yaw)
    amp = p["x.amplitude"]
    p["x.amplitude"], p["y.amplitude"] = c * amp, s * amp
    p["y.period"], p["y.phase"] = p["x.period"], p["x.phase"]
    p["x.offset"], p["y.offset"] = shift[0], shift[1]
    p["z.offset"] += shift[2]
    p["yaw.offset"] += yaw
    return p


def _axis(params: dict, axis: str, t: float):
    def value(k):
        return params[f"{axis}.{k}"]

    x, dx, ddx = value("offset") + value("ramp") * t * t / 2, value("ramp") * t, value("ramp")
    if value("period") > 0:
        w = 2 * math.pi / value("period")
        arg = w * t + value("phase")
        x += value("amplitude") * math.sin(arg)
        dx += value("amplitude") * w * math.cos(arg)
        ddx -= value("amplitude") * w * w * math.sin(arg)
    return x, dx, ddx


def _rot(axis: int, angle: float) -> np.ndarray:
    e = np.zeros(3)
    e[axis] = 1.0
    return pin.exp3(e * angle)


def law_kinematics(params: dict, t: float) -> ObjectKinematics:
    """The platform's pose, twist and acceleration (world axes), written here, not taken from
    flier_model/platforms.py: R = Rz(yaw) Ry(pitch) Rx(roll); its world angular velocity is
    yaw' z + pitch' Rz y + roll' Rz Ry x, and alpha its time derivative."""
    lin = [_axis(params, a, t) for a in "xyz"]
    (ph, dph, ddph), (th, dth, ddth), (ps, dps, ddps) = (_axis(params, a, t) for a in ("roll", "pitch", "yaw"))
    Rz, Ry, Rx = _rot(2, ps), _rot(1, th), _rot(0, ph)
    ez, ey, ex = np.array([0.0, 0, 1]), Rz @ [0.0, 1, 0], Rz @ Ry @ [1.0, 0, 0]
    w_zy = dps * ez + dth * ey
    w = w_zy + dph * ex
    alpha = ddps * ez + ddth * ey + dth * np.cross(dps * ez, ey) + ddph * ex + dph * np.cross(w_zy, ex)
    return ObjectKinematics(np.array([x[0] for x in lin]), Rz @ Ry @ Rx, np.array([x[1] for x in lin]), w,
                            np.array([x[2] for x in lin]), alpha)


def platform(params: dict) -> ContactObject:
    return ContactObject(PrescribedMotion(lambda t: law_kinematics(params, t)))


# -- independent measurements (Pinocchio, nothing of the simulator) ----------------------------
def corners_in_platform(model, data, q, kin: ObjectKinematics) -> np.ndarray:
    """The 8 sole corners (2 x 4 x 3) in the platform frame, from Pinocchio's kinematics."""
    pin.framesForwardKinematics(model.pin_model, data, q)
    return np.array([[kin.R.T @ (data.oMf[f].translation - kin.p) for f in ids] for ids in model.corner_frame_ids])


def centroidal_zmp(F: np.ndarray, n_O: np.ndarray, kin: ObjectKinematics) -> np.ndarray:
    """The point of the platform surface where the moment of (F, n_O about O) has no tangential
    part: n(p) = n_O - (x x_O + y y_O) x F with x_O . n(p) = y_O . n(p) = 0."""
    xO, yO, zO = kin.R.T
    return np.array([-(yO @ n_O) / (zO @ F), (xO @ n_O) / (zO @ F)])


def hull_margin(points: np.ndarray, p: np.ndarray) -> float:
    """Signed distance of p inside the convex hull of the 2-D points (negative: outside)."""
    hull = ConvexHull(points)
    return float(-np.max(hull.equations[:, :2] @ p + hull.equations[:, 2]))


@pytest.fixture(scope="module")
def humanoid():
    return paper_humanoid(q_reference=STAND_POSTURE)


# -- the platform law --------------------------------------------------------------------------
def test_platform_law_has_exact_derivatives_and_is_what_the_platform_fmu_outputs():
    core = PlatformMotion()
    for name, value in law().items():
        core.values[name] = value
    eps = 1e-5
    for t in (0.0, 0.137, 0.3):
        k = law_kinematics(law(), t)
        out = core.signals(t)
        got = [np.array([out[f"platform.{s}"] for s in names]) for names in
               (("x", "y", "z"), ("vx", "vy", "vz"), ("wx", "wy", "wz"), ("ax", "ay", "az"),
                ("alphax", "alphay", "alphaz"))]
        R_fmu = pin.rpy.rpyToMatrix(out["platform.roll"], out["platform.pitch"], out["platform.yaw"])
        # the library's motion and the FMU's are the same motion, to round-off
        for a, b in zip((k.p, k.v, k.w, k.a, k.alpha), got):
            assert np.max(np.abs(a - b)) < 1e-14
        assert np.max(np.abs(R_fmu - k.R)) < 1e-15
        # and a consistent one: central differences, truncation eps^2/6 x (A w^4 < 20) < 4e-10,
        # round-off 1e-16 / eps = 1e-11
        km, kp = law_kinematics(law(), t - eps), law_kinematics(law(), t + eps)
        assert np.max(np.abs((kp.p - km.p) / (2 * eps) - k.v)) < 1e-8
        assert np.max(np.abs((kp.v - km.v) / (2 * eps) - k.a)) < 1e-8
        assert np.max(np.abs(pin.log3(kp.R @ km.R.T) / (2 * eps) - k.w)) < 1e-8
        assert np.max(np.abs((kp.w - km.w) / (2 * eps) - k.alpha)) < 1e-8
    assert np.linalg.norm(law_kinematics(law(), 0.2).alpha) > 0.05  # a rotating, accelerating deck


# -- the library -------------------------------------------------------------------------------
def _library_run(model, params):
    obj = platform(params)
    q, v = place_on_object(model, obj, joints=np.array(STAND_POSTURE), height=0.0, **PLACE)
    sim = Simulator(model, obj, q, v, k=GAINS_K, b=GAINS_B)
    assert [c.character for c in sim.contacts] == [Character.FULL, Character.FULL]
    data = model.pin_model.createData()
    start = corners_in_platform(model, data, q, law_kinematics(params, 0.0))
    m, g = model.total_mass, model.pin_model.gravity.linear
    rows = []

    def sample(ev):
        kin = law_kinematics(params, ev.t)
        pin.computeCentroidalMomentumTimeVariation(model.pin_model, data, ev.q, ev.v, ev.a)
        c, dh_lin, dh_ang = data.com[0].copy(), data.dhg.linear.copy(), data.dhg.angular.copy()
        corners = corners_in_platform(model, data, ev.q, kin)
        pin.framesForwardKinematics(model.pin_model, data, ev.q)
        centres = [data.oMf[f].translation.copy() for f in model.sole_frame_ids]
        f = sum(r.force for r in ev.reactions)
        m_c = sum(r.torque + np.cross(pc - c, r.force) for r, pc in zip(ev.reactions, centres))
        F = dh_lin - m * g                       # gravito-inertial force and its moment about O
        n_O = dh_ang + np.cross(c - kin.p, F)
        p_zmp = zmp(model, data, ev)
        rows.append(dict(
            t=ev.t, characters=[r.character for r in ev.reactions],
            linear=np.linalg.norm(f - F), angular=np.linalg.norm(m_c - dh_ang),
            drift=np.max(np.linalg.norm(corners - start, axis=2)),
            zmp_cop=np.linalg.norm(p_zmp - cop(ev)),
            zmp_centroidal=np.linalg.norm(centroidal_zmp(F, n_O, kin) - cop(ev)),
            hull=hull_margin(corners.reshape(-1, 3)[:, :2], p_zmp),
            edge=min(float(np.min(r.margins) / r.normal) for r in ev.reactions),
            relative=np.concatenate([ev.q[7:], ev.v[6:], p_zmp, corners.ravel()]
                                    + [kin.R.T @ x for r in ev.reactions for x in (r.force, r.torque)])))

    sim.advance(T_LIB, sample_times=np.linspace(T_LIB / 12, T_LIB, 12), on_sample=sample)
    return [(e.t, e.kind, e.sole, e.before, e.after) for e in sim.events], rows


@pytest.fixture(scope="module")
def library(humanoid):
    return {"still": _library_run(humanoid, law()), "yawed": _library_run(humanoid, law(YAW, SHIFT))}


def test_library_stays_in_full_double_support(library):
    events, rows = library["still"]
    assert events == [] and len(rows) == 12
    assert all(r["characters"] == [Character.FULL, Character.FULL] for r in rows)
    # well inside: the CoP of each sole at least 15 mm from its edges (half width 50 mm;
    # measured 21.9 mm)
    assert min(r["edge"] for r in rows) > 0.015


def test_library_reactions_are_the_centroidal_momentum_rate(library, humanoid):
    weight = humanoid.total_mass * 9.81
    for frame in library:
        rows = library[frame][1]
        # Both sides come from the same accelerations; the reactions solve (17)+(18) whose
        # basic-body rows are Newton-Euler, so they agree to round-off of the saddle-point
        # solve (measured ~1e-12 N); 1e-6 of the weight is the bound. Angular part:
        # the same, with a 1 m lever (N m).
        assert max(r["linear"] for r in rows) < 1e-6 * weight, frame
        assert max(r["angular"] for r in rows) < 1e-6 * weight * 1.0, frame


def test_library_soles_stay_anchored_to_the_rotating_platform(library):
    for frame in library:
        # Baumgarte (omega 20 rad/s) holds s^c at the integrator's error (rtol 1e-10,
        # atol 1e-11): measured drift ~1e-12 m; 1e-9 m is the documented bound (method.md §7).
        assert max(r["drift"] for r in library[frame][1]) < 1e-9, frame


def test_library_zmp_is_the_cop_and_inside_the_support_polygon(library):
    for frame in library:
        rows = library[frame][1]
        # the same point from the motion and from the forces (identity up to round-off)
        assert max(r["zmp_cop"] for r in rows) < 1e-9, frame
        assert max(r["zmp_centroidal"] for r in rows) < 1e-9, frame
        # item 7: inside the convex hull of the 8 touching corners, with room to spare
        assert min(r["hull"] for r in rows) > 0.01, frame


def test_library_yawed_translated_frame_gives_the_same_relative_motion(library, humanoid):
    (ev_a, rows_a), (ev_b, rows_b) = library["still"], library["yawed"]
    assert [e[1:] for e in ev_a] == [e[1:] for e in ev_b]
    assert all(abs(a[0] - b[0]) < 1e-9 for a, b in zip(ev_a, ev_b))
    diff = np.max(np.abs(np.array([r["relative"] for r in rows_a]) - np.array([r["relative"] for r in rows_b])), axis=0)
    n = humanoid.n
    # The two runs differ by round-off in the initial state and in every rotation; the
    # integrator (rtol 1e-10) carries that along: angles and corner coordinates to 1e-9
    # rad and m, rates to 1e-8 rad/s, reactions to 1e-9 of the weight.
    assert np.max(diff[:n]) < 1e-9
    assert np.max(diff[n:2 * n]) < 1e-8
    assert np.max(diff[2 * n:2 * n + 2 + 24]) < 1e-9
    assert np.max(diff[2 * n + 2 + 24:]) < 1e-9 * humanoid.total_mass * 9.81


# -- Flier.fmu coupled to PlatformMotion.fmu ---------------------------------------------------
class Slave:
    """An fmpy co-simulation instance with variables by name."""

    def __init__(self, path, name):
        md = read_model_description(str(path))
        self.vars = {v.name: v for v in md.modelVariables}
        self.outputs = [n for n, v in self.vars.items() if v.causality == "output"]
        self.dir = extract(str(path))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.dir, modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate(loggingOn=False)

    def init(self, params: dict, inputs: dict | None = None):
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in params.items():
            self.set(name, value)
        self.set_reals(inputs or {})
        self.fmu.exitInitializationMode()
        return self

    def set(self, name, value):
        v = self.vars[name]
        if v.type == "Integer":
            self.fmu.setInteger([v.valueReference], [int(value)])
        else:
            self.fmu.setReal([v.valueReference], [float(value)])

    def set_reals(self, values: dict):
        if values:
            self.fmu.setReal([self.vars[n].valueReference for n in values], [float(x) for x in values.values()])

    def get(self, names=None) -> dict:
        names = self.outputs if names is None else names
        reals = [n for n in names if self.vars[n].type == "Real"]
        ints = [n for n in names if self.vars[n].type != "Real"]
        out = dict(zip(reals, self.fmu.getReal([self.vars[n].valueReference for n in reals])))
        if ints:
            out.update(zip(ints, self.fmu.getInteger([self.vars[n].valueReference for n in ints])))
        return out

    def step(self, t, h):
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def state_from_outputs(model, out: dict):
    """Pinocchio (q, v) rebuilt from the flier's outputs: base.* are the torso's mass centre,
    its roll/pitch/yaw (Z-Y-X), that point's world velocity and the world angular velocity."""
    pm = model.pin_model
    lever = pm.inertias[1].lever
    R = pin.rpy.rpyToMatrix(out["base.roll"], out["base.pitch"], out["base.yaw"])
    n = model.n
    q = np.zeros(model.nq)
    q[:3] = np.array([out["base.x"], out["base.y"], out["base.z"]]) - R @ lever
    q[3:7] = pin.Quaternion(R).coeffs()
    q[7:] = [out[f"q[{j}]"] for j in range(1, n + 1)]
    w_body = R.T @ np.array([out["base.wx"], out["base.wy"], out["base.wz"]])
    v = np.zeros(model.nv)
    v[:3] = R.T @ np.array([out["base.vx"], out["base.vy"], out["base.vz"]]) - np.cross(w_body, lever)
    v[3:6] = w_body
    v[6:] = [out[f"dq[{j}]"] for j in range(1, n + 1)]
    return q, v


def deck_pose(out: dict, s: float = 0.0):
    """The deck's pose from its outputs; with s > 0 the flier's second-order hold of them s
    seconds later (p0 + v0 s + a0 s^2/2, exp([w0 s + alpha0 s^2/2]x) R0), as method.md §7
    states it."""

    def outputs(*names):
        return np.array([out[f"platform.{n}"] for n in names])

    p = outputs("x", "y", "z") + outputs("vx", "vy", "vz") * s + outputs("ax", "ay", "az") * s * s / 2
    R = pin.exp3(outputs("wx", "wy", "wz") * s + outputs("alphax", "alphay", "alphaz") * s * s / 2) @ \
        pin.rpy.rpyToMatrix(*outputs("roll", "pitch", "yaw"))
    z = np.zeros(3)
    return ObjectKinematics(p, R, z, z, z, z)


def _cosim_run(fmus, model, params, t_end, probes):
    deck = Slave(fmus["PlatformMotion"], "deck").init(params)
    flier_params = {"initial.height": 0.0, "initial.x": PLACE["x"], "initial.y": PLACE["y"], "support": 3}
    for j in range(model.n):
        flier_params.update({f"initial.q[{j + 1}]": STAND_POSTURE[j], f"q_ref[{j + 1}]": STAND_POSTURE[j],
                             f"k[{j + 1}]": GAINS_K[j], f"b[{j + 1}]": GAINS_B[j]})
    signals = [n for n in deck.outputs if n.startswith("platform.")]
    flier = Slave(fmus["Flier"], "flier").init(flier_params, deck.get(signals))
    data = model.pin_model.createData()
    m = model.total_mass
    rows, probed = [], []
    try:
        rows.append((0.0, flier.get(), deck.get(signals)))
        steps = int(round(t_end / H_FMU))
        for i in range(steps):
            t = i * H_FMU
            platform_now = deck.get(signals)
            flier.set_reals(platform_now)
            if i in probes:
                # Central differences of Pinocchio's centroidal momentum inside this step,
                # about its midpoint, where the platform moves by one smooth hold: three
                # steps from the same saved state (each re-integrates the same trajectory).
                saved = flier.fmu.getFMUstate()
                outs = {}
                for s in (H_FMU / 2 - DELTA, H_FMU / 2, H_FMU / 2 + DELTA):
                    flier.fmu.setFMUstate(saved)
                    flier.step(t, s)
                    outs[s] = flier.get()
                flier.fmu.setFMUstate(saved)
                flier.fmu.freeFMUstate(saved)
                hg = {}
                for s, out in outs.items():
                    q, v = state_from_outputs(model, out)
                    pin.computeCentroidalMomentum(model.pin_model, data, q, v)
                    hg[s] = (data.hg.linear.copy(), data.hg.angular.copy(), data.com[0].copy(), q)
                lo, mid, hi = (hg[s] for s in sorted(hg))
                rate_lin = (hi[0] - lo[0]) / (2 * DELTA)
                rate_ang = (hi[1] - lo[1]) / (2 * DELTA)
                out = outs[H_FMU / 2]
                hold = deck_pose(platform_now, H_FMU / 2)
                f = -np.array([out[f"platform_wrench.{a}"] for a in ("fx", "fy", "fz")])
                m_O = -np.array([out[f"platform_wrench.{a}"] for a in ("tx", "ty", "tz")])
                m_c = m_O + np.cross(hold.p - mid[2], f)
                probed.append(dict(t=t + H_FMU / 2,
                                   linear=np.linalg.norm(f - (rate_lin - m * model.pin_model.gravity.linear)),
                                   angular=np.linalg.norm(m_c - rate_ang), q=mid[3], hold=hold,
                                   zmp_cop=math.hypot(out["zmp.x"] - out["cop.x"], out["zmp.y"] - out["cop.y"])))
            flier.step(t, H_FMU)
            deck.step(t, H_FMU)
            rows.append(((i + 1) * H_FMU, flier.get(), deck.get(signals)))
    finally:
        flier.close()
        deck.close()
    return rows, probed


@pytest.fixture(scope="module")
def cosim(fmus, humanoid):
    return {"still": _cosim_run(fmus, humanoid, law(), T_FMU, PROBES),
            "yawed": _cosim_run(fmus, humanoid, law(YAW, SHIFT), T_FMU, PROBES)}


def test_fmu_stays_in_full_double_support_with_zmp_equal_to_cop(cosim):
    for frame in cosim:
        rows, probed = cosim[frame]
        assert rows[-1][1]["events"] == 0, frame
        assert all(out["right_foot.contact"] == out["left_foot.contact"] == int(Character.FULL) for _, out, _ in rows)
        # identity of the motion and the forces at every communication point and probe
        assert max(math.hypot(o["zmp.x"] - o["cop.x"], o["zmp.y"] - o["cop.y"]) for _, o, _ in rows) < 1e-9
        assert max(p["zmp_cop"] for p in probed) < 1e-9


def test_fmu_reactions_are_the_centroidal_momentum_rate(cosim, humanoid):
    weight = humanoid.total_mass * 9.81
    for frame in cosim:
        probed = cosim[frame][1]
        assert len(probed) == len(PROBES)
        # Central differences over 2 DELTA = 0.2 ms: truncation DELTA^2/6 x (third derivative
        # of the momentum, ~m x 100 m/s^4) ~ 1e-5 N; the integrator's error in v (rtol 1e-10)
        # over 2 DELTA ~ 1e-6 N. Both far below 1e-6 of the weight (7e-4 N; N m with 1 m).
        assert max(p["linear"] for p in probed) < 1e-6 * weight, frame
        assert max(p["angular"] for p in probed) < 1e-6 * weight * 1.0, frame


def test_fmu_soles_stay_anchored_to_the_platform(cosim, humanoid):
    data = humanoid.pin_model.createData()
    for frame in cosim:
        rows, probed = cosim[frame]
        q0, _ = state_from_outputs(humanoid, rows[0][1])
        start = corners_in_platform(humanoid, data, q0, deck_pose(rows[0][2]))
        # At communication points against the PlatformMotion FMU's own pose: the flier moved
        # its platform by the second-order hold of the step's start, which misses the law's
        # jerk by j h^3/6 ~ 4e-10 m (heave j = A w^3 = 0.25 m/s^3 ... 2.5 m/s^3, h = 1 ms).
        drift = [np.max(np.linalg.norm(corners_in_platform(humanoid, data, state_from_outputs(humanoid, out)[0],
                                                           deck_pose(deck)) - start, axis=2))
                 for _, out, deck in rows[1:]]
        assert max(drift) < 1e-9, frame
        # Inside a step, against the hold the flier integrates (Baumgarte, rtol 1e-10).
        for p in probed:
            assert np.max(np.linalg.norm(corners_in_platform(humanoid, data, p["q"], p["hold"]) - start, axis=2)) < 1e-9


def test_fmu_yawed_translated_frame_gives_the_same_relative_motion(cosim, humanoid):
    (rows_a, _), (rows_b, _) = cosim["still"], cosim["yawed"]
    n = humanoid.n
    rel = ([f"q[{j}]" for j in range(1, n + 1)], [f"dq[{j}]" for j in range(1, n + 1)], ["zmp.x", "zmp.y"],
           [f"{s}.{c}" for s in ("right_foot", "left_foot") for c in ("fx", "fy", "fz", "tx", "ty", "tz")])
    weight = humanoid.total_mass * 9.81
    for names, tol in zip(rel, (1e-9, 1e-8, 1e-9, 1e-9 * weight)):  # as in the library test
        diff = max(abs(a[1][k] - b[1][k]) for a, b in zip(rows_a, rows_b) for k in names)
        assert diff < tol, (names[0], diff)
    assert [r[1]["events"] for r in rows_a] == [r[1]["events"] for r in rows_b]


def test_fmu_follows_the_library(cosim, library, humanoid):
    """The co-simulation against the continuous run: the platform moves by a second-order hold
    per 1 ms step, so the joint angles differ by the hold's error, not by round-off: its
    acceleration lags the law's by up to j h (2.5e-3 m/s^2, 1.2e-3 rad/s^2), to which the
    stiff standing body responds by ~1e-8 rad (measured 2.3e-8 rad)."""
    rows = {round(t, 9): out for t, out, _ in cosim["still"][0]}
    lib = library["still"][1]
    n = humanoid.n
    worst = 0.0
    for r in lib:
        out = rows[round(r["t"], 9)]
        worst = max(worst, np.max(np.abs(np.array([out[f"q[{j}]"] for j in range(1, n + 1)]) - r["relative"][:n])))
    assert worst < 1e-7


# -- the Bioloid's redundant double support -----------------------------------------------------
BIOLOID_LAW = {"x": (0.0, 0.01, 1.1, 0.2, 0.0), "z": (0.0, 0.015, 0.6, 0.0, 0.0),
               "roll": (0.0, 0.02, 0.8, 0.3, 0.0), "pitch": (0.0, 0.02, 0.9, 1.0, 0.3)}
BIOLOID_T = 0.6
BIOLOID_CHECKS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.526, 0.527, 0.6)  # s: the reactions checked independently


@pytest.fixture(scope="module")
def bioloid_run():
    """The Bioloid on both flat soles on the rolling platform for 0.6 s: the CoP margins every
    1 ms, the sole corners in the platform frame and the evaluation at BIOLOID_CHECKS."""
    from flier_model.models import bioloid
    model = bioloid()
    params = law(axes=BIOLOID_LAW)
    obj = platform(params)
    q, v = place_on_object(model, obj, x=0.1, y=-0.05, height=0.0)
    sim = Simulator(model, obj, q, v)
    data = model.pin_model.createData()
    corners0 = corners_in_platform(model, data, q, law_kinematics(params, 0.0))
    inside, drift, checked = {}, [], {}

    def sample(ev):  # the distances of each CoP to its sole's edges (m)
        full = all(r is not None and r.character == Character.FULL for r in ev.reactions)
        inside[ev.t] = np.array([r.margins / r.normal for r in ev.reactions]) if full else np.full((2, 4), np.nan)
        corners = corners_in_platform(model, data, ev.q, law_kinematics(params, ev.t))
        drift.append(float(np.max(np.abs(corners - corners0))))
        if any(abs(ev.t - t) < 1e-9 for t in BIOLOID_CHECKS):
            checked[round(ev.t, 6)] = ev

    times = np.union1d(np.arange(1, round(BIOLOID_T * 1000) + 1) * 1e-3, BIOLOID_CHECKS)
    sim.advance(BIOLOID_T, sample_times=times, on_sample=sample)
    return model, params, sim, inside, drift, checked


def test_bioloid_double_support_cop_moves_continuously_on_a_rolling_platform(bioloid_run):
    """No spurious edge event: the CoP moves continuously, and both soles stay flat."""
    _, _, sim, inside, drift, _ = bioloid_run
    assert sim.t == pytest.approx(BIOLOID_T)
    assert not sim.events, [e.describe() for e in sim.events]  # the amplitudes keep both soles flat
    margins = np.array([inside[t] for t in sorted(inside)])  # samples x soles x edges
    assert np.min(margins) > 0.02  # m of the 33 mm half width
    # each CoP moves continuously (the former solve took one from 27 mm inside to an edge within
    # 0.45 ms): at most 2.4 mm per 1 ms in the first settling from rest (t = 2 ms), and after 20 ms
    # its speed (measured up to 0.21 m/s) changes smoothly from 1 ms to the next
    speed = np.diff(margins, axis=0)
    settled = speed[20:]
    assert np.max(np.abs(speed)) < 3e-3, np.max(np.abs(speed))
    assert np.max(np.abs(settled)) < 5e-4 and np.max(np.abs(np.diff(settled, axis=0))) < 1e-4, (
        np.max(np.abs(settled)), np.max(np.abs(np.diff(settled, axis=0))))
    # every sole corner keeps its place on the platform: measured 1.4e-8 m (the redundant rows'
    # direction is the soles' relative yaw, which no reaction corrects), against 1e-12 m for the paper humanoid
    assert max(drift) < 1e-7


def _independent_minimum_norm(model, params, ev, omega=20.0, zeta=1.0):
    """The two soles' reactions (world force, world torque about the sole centre) and the
    acceleration, solved here from Pinocchio's quantities: H and h (crba, nle), the sole frames'
    Jacobians and drifts, the platform's kinematics of this file's law, and a minimum-norm
    pseudo-inverse (numpy.linalg.pinv) of the Schur complement of the contact problem.
    Returns (F per sole, a, the soles' constraint residual)."""
    pm, data = model.pin_model, model.pin_model.createData()
    q, v = ev.q, ev.v
    kin = law_kinematics(params, ev.t)
    H = pin.crba(pm, data, q)
    H = np.triu(H) + np.triu(H, 1).T
    h = pin.nle(pm, data, q, v)
    pin.forwardKinematics(pm, data, q, v, np.zeros(model.nv))
    pin.updateFramePlacements(pm, data)
    pin.computeJointJacobians(pm, data, q)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    rows, drifts, targets = [], [], []
    for i, fid in enumerate(model.sole_frame_ids):
        J = pin.getFrameJacobian(pm, data, fid, lwa)
        gamma = pin.getFrameClassicalAcceleration(pm, data, fid, lwa).vector
        p, R_S = data.oMf[fid].translation, data.oMf[fid].rotation
        w_L = J[3:] @ v
        d = p - kin.p
        u = J[:3] @ v - kin.v - np.cross(kin.w, d)  # the sole centre's velocity relative to the deck
        c = ev.contacts[i]
        # held in the deck frame: d^2/dt^2 (R^T d) = -(2 zeta omega s_dot + omega^2 s), and the
        # sole's orientation relative to the deck likewise
        s_t, sdot_t = kin.R.T @ d - c.anchor_p, kin.R.T @ u
        s_r, sdot_r = pin.log3(c.anchor_R.T @ kin.R.T @ R_S), R_S.T @ (w_L - kin.w)
        lin = (kin.a + np.cross(kin.alpha, d) + 2 * np.cross(kin.w, u) + np.cross(kin.w, np.cross(kin.w, d))
               - kin.R @ (2 * zeta * omega * sdot_t + omega ** 2 * s_t))
        ang = kin.alpha - np.cross(w_L, kin.w) - R_S @ (2 * zeta * omega * sdot_r + omega ** 2 * s_r)
        rows.append(J)
        drifts.append(gamma)
        targets.append(np.concatenate([lin, ang]))
    Jc, gamma, target = np.vstack(rows), np.concatenate(drifts), np.concatenate(targets)
    tau = np.concatenate([np.zeros(6), ev.tau])
    HinvJT = np.linalg.solve(H, Jc.T)
    a_free = np.linalg.solve(H, tau - h)
    S = Jc @ HinvJT
    F = np.linalg.pinv(S, rcond=1e-8, hermitian=True) @ (target - gamma - Jc @ a_free)
    a = a_free + HinvJT @ F
    return F.reshape(2, 6), a, Jc @ a + gamma - target, S


def test_bioloid_double_support_reactions_are_the_minimum_norm_solution(bioloid_run):
    """At instants of the run (before, at and after 0.5264 s, where the former solve jumped):
    the simulator's reactions and accelerations against the independent minimum-norm solution;
    the rows are redundant there (one singular value of the reaction system is round-off, the next
    above 1e-4 of the largest), and the accelerations keep both soles on the moving deck."""
    model, params, _, _, _, checked = bioloid_run
    assert sorted(checked) == sorted(BIOLOID_CHECKS)
    weight = model.total_mass * 9.81
    for t, ev in sorted(checked.items()):
        F, a, residual, S = _independent_minimum_norm(model, params, ev)
        sv = np.linalg.svd(S, compute_uv=False)
        assert sv[-1] < 1e-11 * sv[0] and sv[-2] > 1e-5 * sv[0], (t, sv[-2:] / sv[0])  # redundant
        got = np.array([np.concatenate([r.force, r.torque]) for r in ev.reactions])
        assert np.max(np.abs(got - F)) < 1e-8 * weight, (t, got - F)
        assert np.max(np.abs(ev.a - a)) < 1e-8 * np.max(np.abs(a)), t
        # the accelerations meet the rows' targets except along the redundant direction u, where
        # no reaction reaches (u^T J = 0): there the residual is the target's own, the least
        # squares' (measured up to 3.7e-5 rad/s^2 of the soles' relative yaw; 4e-11 elsewhere)
        U = np.linalg.svd(S)[0]
        u = U[:, -1]
        assert np.max(np.abs(residual - u * (u @ residual))) < 1e-9, (t, residual)  # m/s^2, rad/s^2
        assert abs(u @ residual) < 1e-4, (t, u @ residual)


def test_bioloid_redundant_impact_is_the_minimum_norm_impulse():
    """A plastic impact of both flat soles (dynamics.solve_impact), with the right hip roll turned
    by 2e-5 rad from the flat stance: the impact system's smallest singular value is then 1.5e-12
    of the largest, above the cut of lstsq's default rcond (the former solve's: it gave the soles
    opposite yaw impulses of 182 N m s, against 0.05 for the largest minimum-norm impulse) and
    below dynamics.RANK_CUT. The impulse against the minimum-norm one built
    from Pinocchio's frame Jacobians (world axes, about the sole centres) with numpy.linalg.pinv."""
    from flier_model.contact import constraint_rows, new_contact
    from flier_model.dynamics import kinematics, mass_matrix_and_bias, solve_impact
    from flier_model.models import bioloid

    model = bioloid()
    ground = ContactObject.ground()
    q, _ = place_on_object(model, ground, x=0.1, y=-0.05, height=0.0)
    q[7] += 2e-5
    v = np.random.default_rng(2).normal(size=model.nv) * 0.2
    data = model.pin_model.createData()
    kin = ground.motion.at(0.0)
    feet = kinematics(model, data, q, v)
    rows = [constraint_rows(fk, new_contact(fk, frozenset(range(4)), kin), kin, v) for fk in feet]
    H, _ = mass_matrix_and_bias(model, data, q, v)
    dv, P = solve_impact(H, np.vstack([r.J for r in rows]), -np.concatenate([r.s_dot for r in rows]))
    got = np.array([np.concatenate([kin.R @ Pi[:3], r.rot_axes.T @ Pi[3:]])
                    for r, Pi in zip(rows, P.reshape(2, 6))])
    # independent: the sole frames' Jacobians at their centres, world axes
    pm = model.pin_model
    pin.computeJointJacobians(pm, data, q)
    pin.updateFramePlacements(pm, data)
    Jw = np.vstack([pin.getFrameJacobian(pm, data, f, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
                    for f in model.sole_frame_ids])
    Hp = pin.crba(pm, data, q)
    Hp = np.triu(Hp) + np.triu(Hp, 1).T
    S = Jw @ np.linalg.solve(Hp, Jw.T)
    sv = np.linalg.svd(S, compute_uv=False)
    assert 1e-14 < sv[-1] / sv[0] < 1e-10 and sv[-2] / sv[0] > 1e-5, sv[-2:] / sv[0]
    want = np.linalg.pinv(S, rcond=1e-8, hermitian=True) @ -(Jw @ v)
    scale = np.max(np.abs(want))
    assert np.max(np.abs(got.reshape(-1) - want)) < 1e-9 * scale, (got.reshape(-1) - want) / scale
    assert np.max(np.abs(dv - np.linalg.solve(Hp, Jw.T @ want))) < 1e-9 * np.max(np.abs(dv))
