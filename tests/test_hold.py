"""The second-order hold of the platform's inputs, each input alone and from rest, through fmpy.

The platform of Flier.fmu moves by a second-order hold of its 18 signals over each communication
step (flier_model/objects.py SecondOrderHold). A hold whose signals are all zero is still: its
kinematics are cached and the step may reuse the running object (CoSimFlier._platform). Each
test starts a motion from rest with one kind of input only (angular acceleration, angular
velocity, linear acceleration, linear velocity), 5 ms before the paper demonstration's
touch-down (0.145 s), so the landing happens on the moving platform; the oracle is the library's
simulator run to the same instant and then given the same motion from that instant on as a
function of time (PrescribedMotion: no hold, no stillness decision), which it integrates without
communication points. Two masters: one that sets the signals once and takes one step to the
end (the hold alone), and one that sets the motion's exact signals at every 10 ms point.
"""
import math
from dataclasses import replace

import numpy as np
import pytest
from test_fmu import PAPER_CONTACT, Slave

from flier_model.cosim import CoSimFlier, soft_contact_of
from flier_model.objects import ContactObject, ObjectKinematics, PrescribedMotion, rpy_to_matrix
from flier_model.results import snapshot
from flier_model.scenarios import scenario

DT = 1e-3
T_ON = 0.14      # s: the motion starts from rest here, in flight, 5 ms before the touch-down
T_END = 0.25     # s: 105 ms of contact on the moving platform
H = 0.01         # s: the streaming master's communication step

# name -> (signal, value): the only nonzero input at T_ON; the motion it starts about the
# platform origin (rotations about world x, translations along world z)
MOTIONS = {
    "angular acceleration": ("platform.alphax", 5.0),   # rad/s^2
    "angular velocity": ("platform.wx", 0.2),            # rad/s
    "linear acceleration": ("platform.az", 3.0),        # m/s^2
    "linear velocity": ("platform.vz", 0.3),            # m/s
}


def motion_signals(kind: str, t: float) -> dict:
    """The platform's 18 signals of motion `kind` at time t (exact: the motion is a polynomial of
    degree <= 2 from rest at T_ON, about a fixed axis)."""
    signal, c = MOTIONS[kind]
    s = max(t - T_ON, 0.0)
    out = dict.fromkeys(("platform." + n for n in ("x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz", "wx",
                                                     "wy", "wz", "ax", "ay", "az", "alphax", "alphay", "alphaz")), 0.0)
    if signal == "platform.alphax":
        out.update({"platform.roll": c * s * s / 2, "platform.wx": c * s, "platform.alphax": c})
    elif signal == "platform.wx":
        out.update({"platform.roll": c * s, "platform.wx": c})
    elif signal == "platform.az":
        out.update({"platform.z": c * s * s / 2, "platform.vz": c * s, "platform.az": c})
    else:
        out.update({"platform.z": c * s, "platform.vz": c})
    return out


def prescribed(kind: str) -> PrescribedMotion:
    """The same motion as a function of time (the oracle's object): pose, twist, acceleration."""
    def kinematics(t: float) -> ObjectKinematics:
        x = motion_signals(kind, t)
        return ObjectKinematics(np.array([0.0, 0.0, x["platform.z"]]), rpy_to_matrix(x["platform.roll"], 0.0, 0.0),
                                np.array([0.0, 0.0, x["platform.vz"]]), np.array([x["platform.wx"], 0.0, 0.0]),
                                np.array([0.0, 0.0, x["platform.az"]]), np.array([x["platform.alphax"], 0.0, 0.0]))
    return PrescribedMotion(kinematics)


def library_run(kind: str) -> dict:
    """The paper demonstration with the FMU's soft contact (Flier.fmu's defaults), still ground to
    T_ON, then the motion given as a function of time: the outputs at T_END."""
    drop = scenario("paper-drop")
    sim = replace(drop, soft=soft_contact_of(drop.model, CoSimFlier(drop.model).values)).simulator()
    sim.advance(T_ON)
    sim.set_inputs(ContactObject(prescribed(kind), drop.obj.support), sim.reference, T_END)
    sim.advance(T_END)
    out = snapshot(drop.model, drop.model.pin_model.createData(), sim.reached(), sim.contacts, sim.soft)
    out["impacts"] = len(sim.impacts)
    return out


def fmu_run(fmus, kind: str, streamed: bool) -> dict:
    s = Slave(fmus["Flier"], kind).init(**PAPER_CONTACT)
    for k in range(int(round(T_ON / DT))):  # still platform, held inputs: the library's k * 1 ms
        s.fmu.doStep(currentCommunicationPoint=k * DT, communicationStepSize=DT)
    points = [T_ON + j * H for j in range(int(round((T_END - T_ON) / H)) + 1)] if streamed else [T_ON, T_END]
    for t, t_next in zip(points, points[1:]):
        for name, x in motion_signals(kind, t).items():
            s.set(name, x)
        s.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=t_next - t)
    out = s.outputs()
    s.close()
    return out


KINEMATICS = [f"q[{i}]" for i in range(1, 19)] + [f"dq[{i}]" for i in range(1, 19)] + [
    f"base.{n}" for n in ("x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz", "wx", "wy", "wz")]


@pytest.fixture(scope="module")
def still_end(fmus):
    """The outputs at T_END on a platform that stays still (the motions must move the body away from them)."""
    s = Slave(fmus["Flier"], "still").init(**PAPER_CONTACT)
    for k in range(int(round(T_END / DT))):
        s.fmu.doStep(currentCommunicationPoint=k * DT, communicationStepSize=DT)
    out = s.outputs()
    s.close()
    return out


@pytest.mark.parametrize("streamed", [False, True], ids=["hold-alone", "streamed"])
@pytest.mark.parametrize("kind", list(MOTIONS))
def test_a_motion_from_rest_with_one_input_is_the_motion_given_as_a_function_of_time(fmus, still_end, kind, streamed):
    """The FMU lands on the moving platform as the library's simulator does on the same motion given
    from the start as a function of time: every joint and torso coordinate and rate at T_ON + 110 ms
    to 1e-10 (measured: at most 8e-14), while the still platform's run is 0.2 or more away."""
    want, got = library_run(kind), fmu_run(fmus, kind, streamed)
    assert got["impacts"] == want["impacts"] >= 1
    apart = max(abs(got[n] - want[n]) for n in KINEMATICS)
    moved = max(abs(still_end[n] - want[n]) for n in KINEMATICS)
    assert moved > 0.1, f"{kind}: the motion changes the landing by only {moved:g} (the test would prove nothing)"
    assert apart < 1e-10, f"{kind}: the FMU is {apart:g} from the motion given as a function of time"
    assert math.isfinite(got["base.z"])
