"""A box sliding on a tilted deck that turns about the vertical and translates (issue 19): frame
invariance with a contact that slides, where the Coriolis term 2 w x u of the moving-object rows
(contact.constraint_rows, A^c) acts.

The deck: R(t) = Rz(W t) Ry(BETA) (a plane tilted by BETA whose downhill direction turns with it
about the world vertical at W rad/s), its origin moving at constant acceleration. A box placed on
it moving with it starts to slide at once (tan BETA > mu_s) and slides for the whole run.

The oracle: the same physical situation posed in the deck's frame as a still plane, the box a
point mass at its mass centre with the fictitious forces written analytically (the deck frame's
acceleration, centrifugal, Coriolis; Euler's is zero at constant W), the normal force from the
condition that the sole stays on the plane, kinetic Coulomb friction against the sole's velocity
in the plane, integrated by scipy's solve_ivp. Nothing of the simulator is used. The box's square
footprint (Ixx = Iyy) keeps its spin relative to the deck at zero, so its friction has no torsion
and the point mass is the box.

Why a tilted deck: a sliding contact keeps only its normal and tilt rows (friction.slip_rows), so
2 w x u reaches the dynamics through the normal row alone, as 2 (w x u) . n, which is zero for a
deck turning about its own normal. Tilted, w has a component W sin BETA in the deck's plane, and
the Coriolis term changes the normal force by up to 2 m W sin BETA |u|, the friction with it.
Measured: the library's box and the FMU's are 1.8e-11 m from the oracle after sliding 0.52 m and
0.53 m in 1 s. Checked against a deliberate fault: with `- 2 * cross(obj.w, u)` dropped from
contact.constraint_rows both tests fail, the box 3.7e-5 m off the oracle (library and FMU; the
Baumgarte term makes up most of the missing normal force while the sole sinks 0.6 mm into the deck).
"""
import math

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from flier_model.friction import Friction
from flier_model.models import rigid_box
from flier_model.objects import ContactObject, ObjectKinematics, PrescribedMotion
from flier_model.simulator import Settings, Simulator, place_on_object
from flier_model.spatial import GRAVITY as g

W = 1.0                                 # rad/s about the world vertical
BETA = 0.15                             # rad: the deck's tilt (tan BETA = 0.151)
MU_S, MU_K = 0.12, 0.1
P0 = np.array([0.2, -0.1, 0.05])        # m: the deck origin's motion, p0 + v0 t + a0 t^2 / 2
V0 = np.array([0.5, 0.0, 0.0])
A0 = np.array([0.0, 2.0, 0.0])
T_END = 1.0
SAMPLES = np.arange(1, 21) * 0.05       # s
BOX = dict(length=0.4, width=0.4, height=0.1, mass=2.0)
PLACE = dict(x=0.3, y=0.2)              # m: the box on the deck, off the axis the deck turns about


def _rz(a):
    return pin.exp3(np.array([0.0, 0.0, a]))


def deck(t: float) -> ObjectKinematics:
    """The deck's pose, twist and acceleration (world axes), written here."""
    R = _rz(W * t) @ pin.exp3(np.array([0.0, BETA, 0.0]))
    z = np.zeros(3)
    return ObjectKinematics(P0 + V0 * t + A0 * t * t / 2, R, V0 + A0 * t, np.array([0.0, 0.0, W]), A0.copy(), z)


def oracle(x0: np.ndarray, h_g: float, times) -> np.ndarray:
    """The sole centre's coordinates in the deck frame (x, y) at `times`, from the point mass
    at height h_g above it on the still plane with the fictitious forces; it starts at x0 at
    rest relative to the deck."""
    e_z = np.array([0.0, 0.0, 1.0])

    def rhs(t, y):
        kin = deck(t)
        w_b = kin.R.T @ kin.w
        X, V = np.array([y[0], y[1], 0.0]), np.array([y[2], y[3], 0.0])
        # the mass centre's acceleration relative to the deck frame, but for the contact force:
        # gravity, the frame's acceleration, centrifugal (of the mass centre: X + h_g e_z), Coriolis
        free = (kin.R.T @ (np.array([0.0, 0.0, -g]) - kin.a) - np.cross(w_b, np.cross(w_b, X + h_g * e_z))
                - 2 * np.cross(w_b, V))
        normal = -free[2]  # N / m: the sole stays on the plane
        speed = math.hypot(y[2], y[3])
        d = V[:2] / speed if speed > 0 else free[:2] / np.linalg.norm(free[:2])  # from rest: along the pull
        acc = free[:2] - MU_K * normal * d
        return [y[2], y[3], acc[0], acc[1]]

    sol = solve_ivp(rhs, (0.0, float(times[-1])), [x0[0], x0[1], 0.0, 0.0], method="DOP853", rtol=1e-12,
                    atol=1e-14, t_eval=times, dense_output=False)
    assert sol.success
    return sol.y[:2].T


def test_box_sliding_on_a_turning_tilted_deck_follows_the_deck_frame_oracle():
    box = rigid_box(**BOX)
    obj = ContactObject(PrescribedMotion(deck))
    q, v = place_on_object(box, obj, height=0.0, **PLACE)
    sim = Simulator(box, obj, q, v, friction=Friction(MU_S, MU_K), settings=Settings(rtol=1e-12, atol=1e-13))
    data = box.pin_model.createData()
    fid = box.sole_frame_ids[0]

    def sole_in_deck(t, q_):
        pin.framesForwardKinematics(box.pin_model, data, q_)
        kin = deck(t)
        return kin.R.T @ (data.oMf[fid].translation - kin.p), kin.R.T @ data.oMf[fid].rotation

    got, spin = [], []

    def sample(ev):
        p, R_rel = sole_in_deck(ev.t, ev.q)
        got.append(p)
        spin.append(abs(pin.log3(R_rel)[2]))

    x0, _ = sole_in_deck(0.0, q)
    sim.advance(T_END, sample_times=SAMPLES, on_sample=sample)
    kinds = [e.kind for e in sim.events]
    assert kinds == ["slip"] and sim.events[0].t == 0.0, [e.describe() for e in sim.events]
    got = np.array(got)
    want = oracle(x0, BOX["height"] / 2, SAMPLES)
    assert np.linalg.norm(want[-1] - x0[:2]) > 0.5  # m: it slides far (and turns: Coriolis)
    err = np.max(np.linalg.norm(got[:, :2] - want, axis=1))
    assert err < 1e-9, err  # m (measured 1.8e-11 m)
    assert np.max(np.abs(got[:, 2])) < 1e-9  # the sole on the plane
    assert max(spin) < 1e-9  # rad: no turn relative to the deck, as the oracle assumes


# -- through an FMU ----------------------------------------------------------------------------
def platform_inputs(t: float) -> dict:
    """The deck's motion as the 18 platform inputs: R = Rz(yaw) Ry(pitch) Rx(roll), world axes.
    The FMU's second-order hold of them is this motion exactly (constant w and a)."""
    kin = deck(t)
    out = {"platform.roll": 0.0, "platform.pitch": BETA, "platform.yaw": W * t}
    for name, vec in (("", kin.p), ("v", kin.v), ("w", kin.w), ("a", kin.a), ("alpha", kin.alpha)):
        for axis, value in zip("xyz", vec):
            out[f"platform.{name}{axis}"] = float(value)
    return out


def test_fmu_box_sliding_on_a_turning_tilted_deck_follows_the_deck_frame_oracle(tmp_path):
    """The same situation through fmpy: a box FMU (`flier build --urdf`, the 0.3 x 0.2 x 0.4 m,
    5 kg block of test_restitution, its mass centre 0.2 m above the sole) coupled step by step
    (10 ms) to the deck's motion; its mass centre output against the oracle's."""
    from test_fmu import Slave
    from test_restitution import build_box_fmu
    box = build_box_fmu(tmp_path, 0.0)
    h, h_g = 0.01, 0.2
    s = Slave(box).setup(**{"friction.model": 1, "friction.static": MU_S, "friction.kinetic": MU_K,
                            "initial.x": PLACE["x"], "initial.y": PLACE["y"], **platform_inputs(0.0)}).start()
    e_z = np.array([0.0, 0.0, 1.0])

    def com_in_deck(t):
        kin = deck(t)
        com = np.array([s.get("com.x"), s.get("com.y"), s.get("com.z")])
        vel = np.array([s.get("com.vx"), s.get("com.vy"), s.get("com.vz")])
        return kin.R.T @ (com - kin.p) - h_g * e_z, kin.R.T @ (vel - kin.point_velocity(com))

    x0, u0 = com_in_deck(0.0)
    assert abs(x0[2]) < 1e-12 and np.max(np.abs(u0)) < 1e-12  # on the deck, moving with it
    got, slipping = [], []
    steps = round(T_END / h)
    for k in range(steps):
        for name, value in platform_inputs(k * h).items():
            s.set(name, value)
        s.step(h)
        got.append(com_in_deck((k + 1) * h)[0])
        slipping.append(s.get("bottom.slip"))
    s.close()
    got = np.array(got)
    times = np.arange(1, steps + 1) * h
    want = oracle(x0, h_g, times)
    assert np.linalg.norm(want[-1] - x0[:2]) > 0.5
    err = np.max(np.linalg.norm(got[:, :2] - want, axis=1))
    assert err < 1e-9, err  # m (measured 1.8e-11 m)
    assert all(x == 1 for x in slipping)
    assert np.max(np.abs(got[:, 2])) < 1e-9
