"""The FMU's and the library's outputs against quantities computed independently in the test.

Velocities against central finite differences of the matching position outputs, in flight
and in contact and on a fast-spinning body whose torso frame is not at its mass centre;
energies against Pinocchio's own energy and mass-matrix functions; the wrench on the platform
against the sole reactions moved to the platform origin. The finite differences are taken on
the dense output of one integration (held inputs: the communication points, or the sample
times, do not restart it), so they differ from the derivative only by the truncation error
O(h^2 x''' / 6) and by round-off of order eps |x| / h.
"""
import numpy as np
import pinocchio as pin
import pytest
from test_fmu import Slave

from flier_model.description import Description, RevoluteJoint, Segment
from flier_model.model import FlierModel, Sole
from flier_model.models import paper_humanoid
from flier_model.models.paper_humanoid import DEMO_POSTURE
from flier_model.objects import ContactObject
from flier_model.results import snapshot
from flier_model.scenarios import scenario
from flier_model.simulator import Simulator, place_on_object

H = 1e-5  # s, finite-difference half step: truncation h^2/6 x''' and round-off eps |x|/h are both
#           below 1e-8 here (measured: error ~ h^2 from 1e-3 down to 1e-5 s, round-off 3e-12 in flight)
N = 18
RPY = ("roll", "pitch", "yaw")

# Joint rates at t0 so the flight is not a plain free fall: the body turns, the joints move.
SWING = {"initial.dq[1]": 0.8, "initial.dq[6]": 0.6, "initial.dq[12]": -1.0, "initial.dq[15]": -2.0,
         "initial.dq[17]": 1.5}


def rotation(out: dict, prefix: str = "base") -> np.ndarray:
    """World rotation from Z-Y-X angle outputs, by Pinocchio (R = Rz Ry Rx, independent code)."""
    return pin.rpy.rpyToMatrix(*(out[f"{prefix}.{a}"] for a in RPY))


def derivative_errors(before: dict, at: dict, after: dict, dt: float) -> dict[str, float]:
    """Largest |velocity output - central difference of its position output| per group."""

    def central_difference(names):
        return np.array([(after[n] - before[n]) / dt for n in names])

    def values_at(names):
        return np.array([at[n] for n in names])

    out = {}
    for group, pos, vel in (("base.v", [f"base.{a}" for a in "xyz"], [f"base.v{a}" for a in "xyz"]),
                            ("com.v", [f"com.{a}" for a in "xyz"], [f"com.v{a}" for a in "xyz"]),
                            ("dq", [f"q[{j}]" for j in range(1, N + 1) if f"q[{j}]" in at],
                             [f"dq[{j}]" for j in range(1, N + 1) if f"dq[{j}]" in at])):
        out[group] = float(np.max(np.abs(central_difference(pos) - values_at(vel))))
    # world angular velocity: R(t+h) R(t-h)^T = exp([w] 2h) + O(h^3)
    w = pin.log3(rotation(after) @ rotation(before).T) / dt
    out["base.w"] = float(np.max(np.abs(w - np.array([at[f"base.w{a}"] for a in "xyz"]))))
    return out


def step_to(s: Slave, t: float, h: float = 1e-3) -> None:
    while s.t + h < t - 1e-9:
        s.step(h)
    s.step(t - s.t)


@pytest.fixture(scope="module")
def swinging_drop(fmus):
    """Flier.fmu dropped with swinging joints: outputs at t - H, t, t + H for a flight instant
    and a full-sole contact instant."""
    s = Slave(fmus["Flier"]).init(**SWING)
    samples = {}
    for label, t in (("flight", 0.07), ("contact", 0.3)):
        step_to(s, t - H)
        before = s.outputs()
        t0 = s.t
        s.step(H)
        at = s.outputs()
        s.step(H)
        samples[label] = (before, at, s.outputs(), s.t - t0)
    s.close()
    return samples


@pytest.mark.parametrize("phase", ["flight", "contact"])
def test_fmu_velocity_outputs_are_the_derivatives_of_its_position_outputs(swinging_drop, phase):
    before, at, after, dt = swinging_drop[phase]
    assert at["right_foot.contact"] == (0 if phase == "flight" else 1)  # NONE, then FULL
    # the case is not trivial: the torso turns and the joints move
    assert np.linalg.norm([at[f"base.w{a}"] for a in "xyz"]) > 0.1
    assert max(abs(at[f"dq[{j}]"]) for j in range(1, N + 1)) > 0.3
    errors = derivative_errors(before, at, after, dt)
    # measured (h = 1e-5 s): flight 1.8e-10 (base.v), 1.2e-11 (com.v), 5.5e-8 (dq, the swinging
    # arms), 1.5e-9 (base.w); contact 6.9e-10, 5.0e-10, 2.8e-8, 5.7e-9. All scale as h^2
    # (truncation). 1e-6 leaves 20x over the worst for other machines and library versions and
    # is far below any frame, axis or lever mistake (1e-2 and more).
    assert max(errors.values()) < 1e-6, errors


def offset_torso_model() -> FlierModel:
    """A small flier whose basic-body frame is NOT at the torso's mass centre (lever 0.16 m),
    as in most URDFs (Talos: 0.11 m); the built-in models put it at the mass centre."""
    desc = Description("offset_torso", [
        Segment("torso", 12.0, "box", (0.2, 0.3, 0.45), (0.04, -0.03, 0.15)),
        Segment("arm", 2.0, "cylinder", (0.04, 0.5), (0.0, 0.0, -0.25)),
        Segment("leg", 5.0, "cylinder", (0.06, 0.6), (0.0, 0.0, -0.3)),
        Segment("foot", 1.0, "box", (0.22, 0.1, 0.06), (0.04, 0.0, -0.03)),
    ], [RevoluteJoint("shoulder", "torso", "arm", (0.0, 0.2, 0.3), (0.0, 1.0, 0.0)),
        RevoluteJoint("hip", "torso", "leg", (0.0, -0.05, -0.1), (0.0, 1.0, 0.0)),
        RevoluteJoint("ankle", "leg", "foot", (0.0, 0.0, -0.6), (0.0, 1.0, 0.0))])
    sole = Sole("foot", "foot", center=(0.04, 0.0, -0.06), length=0.22, width=0.1)
    return FlierModel.from_description(desc, soles=[sole], q_reference=[-0.5, 0.2, -0.1], k=[40.0, 80.0, 30.0],
                                       b=[1.0, 2.0, 1.0])


def sampled(sim: Simulator, times) -> dict[float, tuple[dict, object]]:
    """snapshot() outputs and the Evaluation (for q, v) at each time, from one integration."""
    data = sim.model.pin_model.createData()
    rows = {}
    sim.advance(max(times), sample_times=sorted(times),
                on_sample=lambda ev: rows.__setitem__(ev.t, (snapshot(sim.model, data, ev, sim.contacts), ev)))
    return rows


@pytest.fixture(scope="module")
def spinning():
    """The offset-torso flier thrown spinning at about 11 rad/s (body axes 6, -4, 9) with joint
    rates, 3 m above the ground (free flight throughout), sampled around 0.05 and 0.15 s."""
    model = offset_torso_model()
    ground = ContactObject.ground()
    q, v = place_on_object(model, ground, height=3.0, dq=[2.0, -1.0, 0.5])
    v[:3] = [0.4, -0.2, 1.0]
    v[3:6] = [6.0, -4.0, 9.0]
    times = [t + d for t in (0.05, 0.15) for d in (-H, 0.0, H)]
    return model, sampled(Simulator(model, ground, q, v), times)


def test_spinning_body_velocities_are_the_derivatives_of_the_positions(spinning):
    """The torso mass-centre velocity is the frame origin's plus omega x lever; only a test on a
    spinning body whose frame is off its mass centre sees that term."""
    model, rows = spinning
    lever = model.pin_model.inertias[1].lever
    for t in (0.05, 0.15):
        (before, _), (at, ev), (after, _) = (rows[t - H], rows[t], rows[t + H])
        assert at["foot.contact"] == 0
        assert abs(np.cos(at["base.pitch"])) > 0.2  # away from the Z-Y-X singularity
        R = pin.Quaternion(ev.q[6], *ev.q[3:6]).toRotationMatrix()
        omega_x_lever = R @ np.cross(ev.v[3:6], lever)
        assert np.linalg.norm(omega_x_lever) > 0.3  # the term the test is about is large
        errors = derivative_errors(before, at, after, (t + H) - (t - H))
        # measured: base.v 1.0e-9, com.v 1.8e-11, dq 2.0e-8, base.w 1.6e-8 (truncation h^2/6
        # |omega|^3 with |omega| ~ 11 rad/s); 1e-6 leaves 60x and is 3e5 times below the
        # omega x lever term (> 0.3 m/s)
        assert max(errors.values()) < 1e-6, errors


@pytest.fixture(scope="module")
def paper_drop_samples():
    """The library's paper demonstration at a flight instant (0.07 s) and in full-sole contact (0.3 s)."""
    sc = scenario("paper-drop")
    return sc.model, sampled(sc.simulator(), [0.07, 0.3])


def test_energies_against_pinocchio(paper_drop_samples, spinning):
    """energy.kinetic against pin.computeKineticEnergy and 1/2 v^T H v with H from pin.crba;
    energy.potential against m g z_com with m from pin.computeTotalMass and z_com from
    pin.centerOfMass (gravity 9.81 m/s^2, README)."""
    for model, rows in (paper_drop_samples, spinning):
        pm = model.pin_model
        data = pm.createData()
        mass = pin.computeTotalMass(pm)
        for out, ev in rows.values():
            q, v = ev.q, ev.v
            ke = pin.computeKineticEnergy(pm, data, q, v)
            M = pin.crba(pm, data, q)
            M = np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle
            assert ke > 1.0
            # both are sums of ~25-600 products of size ~ke: round-off ~1e-14 relative at worst
            # (measured 4e-16 against computeKineticEnergy, 0 against crba); 1e-12 relative
            assert abs(out["energy.kinetic"] - ke) < 1e-12 * ke, (ev.t, out["energy.kinetic"], ke)
            assert abs(out["energy.kinetic"] - 0.5 * v @ M @ v) < 1e-12 * ke
            pe = mass * 9.81 * pin.centerOfMass(pm, data, q)[2]
            assert abs(out["energy.potential"] - pe) < 1e-12 * abs(pe), (ev.t, out["energy.potential"], pe)


PLATFORM = {"platform.x": 0.4, "platform.y": -0.3, "platform.z": 0.25, "platform.roll": 0.04,
            "platform.pitch": -0.03, "platform.yaw": 0.6}


def test_platform_wrench_is_minus_the_sole_reactions_moved_to_the_platform_origin(fmus):
    """On a still platform that is shifted, tilted and turned (so platform and world axes and
    origins all differ), from Flier.fmu's outputs only: the pose rebuilt from base.* and q[j],
    the sole centres by Pinocchio, the reactions (platform axes) turned to world axes."""
    model = paper_humanoid(q_reference=DEMO_POSTURE)
    pm = model.pin_model
    data = pm.createData()
    lever = pm.inertias[1].lever
    s = Slave(fmus["Flier"]).init(**PLATFORM)  # inputs set in initialisation mode, held throughout
    R_O = pin.rpy.rpyToMatrix(PLATFORM["platform.roll"], PLATFORM["platform.pitch"], PLATFORM["platform.yaw"])
    p_O = np.array([PLATFORM[f"platform.{a}"] for a in "xyz"])
    checked = []
    for t in (0.1, 0.2, 0.3):
        step_to(s, t)
        out = s.outputs()
        R = rotation(out)
        q = np.concatenate([np.array([out[f"base.{a}"] for a in "xyz"]) - R @ lever, pin.Quaternion(R).coeffs(),
                            [out[f"q[{j}]"] for j in range(1, N + 1)]])
        pin.framesForwardKinematics(pm, data, q)
        F, M = np.zeros(3), np.zeros(3)
        for sole, fid in zip(model.soles, model.sole_frame_ids):
            f = R_O @ np.array([out[f"{sole.name}.f{a}"] for a in "xyz"])
            tq = R_O @ np.array([out[f"{sole.name}.t{a}"] for a in "xyz"])
            F += f
            M += tq + np.cross(data.oMf[fid].translation - p_O, f)
        wrench = np.array([out[f"platform_wrench.{a}"] for a in ("fx", "fy", "fz", "tx", "ty", "tz")])
        expected = -np.concatenate([F, M])
        scale = max(1.0, np.max(np.abs(expected)))
        # round-off only (rotations, the pose rebuilt from the outputs, cross products with
        # forces ~1e3 N): measured 1.8e-16 of the largest component; 1e-10 relative allowed,
        # which a wrong axis, origin or sign (errors of order 1) cannot pass
        err = np.max(np.abs(wrench - expected)) / scale
        assert err < 1e-10, (t, wrench, expected)
        checked.append((out["right_foot.contact"], float(np.linalg.norm(F))))
    s.close()
    assert checked[0] == (0, 0.0)  # in flight: no reaction, no wrench
    assert all(c == 1 and f > 100.0 for c, f in checked[1:])  # full sole, carrying the body
