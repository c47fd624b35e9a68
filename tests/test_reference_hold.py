"""The joint references' hold over a co-simulation step (issue 20): Flier.fmu through fmpy, its
right shoulder's reference ramped at a constant rate and given at each communication point as
its sampled angle and rate, as Posture.fmu gives them.

Oracles: the reference angle the PD law used, recovered from the FMU's outputs at each step's end
(tau = -k (q - q_ref) - b (dq - dq_ref): q_ref = q + (tau + b (dq - dq_ref)) / k), is the exact ramp
there with the default first-order hold (`reference.hold` = 1) and the step's sampled angle with
the zero-order hold (0); and with the first-order hold, the run does not depend on the
communication step (a linear ramp is held exactly), where the zero-order hold's does."""
import numpy as np
import pytest
from test_fmu import Slave

JOINT = 15            # the right shoulder of the paper humanoid (q_ref[15])
RATE = 0.5            # rad/s
T_RAMP, T_END = 0.1, 0.3


def _ramped(path, h: float, hold: int):
    s = Slave(path, f"ramp{h}{hold}").init(**{"reference.hold": hold})
    q0 = s.get(f"q_ref[{JOINT}]")
    k, b = s.get(f"k[{JOINT}]"), s.get(f"b[{JOINT}]")
    recovered, ramp_at_end, sampled = [], [], []
    while s.t < T_END - 1e-9:
        rate = RATE if s.t >= T_RAMP - 1e-9 else 0.0
        angle = q0 + RATE * max(s.t - T_RAMP, 0.0)
        s.set(f"q_ref[{JOINT}]", angle)
        s.set(f"dq_ref[{JOINT}]", rate)
        s.step(h)
        q, dq, tau = (s.get(f"{name}[{JOINT}]") for name in ("q", "dq", "tau"))
        if rate:
            recovered.append(q + (tau + b * (dq - rate)) / k)
            ramp_at_end.append(q0 + RATE * (s.t - T_RAMP))
            sampled.append(angle)
    return np.array(recovered), np.array(ramp_at_end), np.array(sampled), s.get(f"q[{JOINT}]"), s


@pytest.mark.slow
def test_a_ramped_reference_is_held_along_its_rate(fmus):
    path = fmus["Flier"]
    recovered, ramp, _, q_coarse, s = _ramped(path, 0.01, 1)
    assert len(recovered) == 20
    assert np.max(np.abs(recovered - ramp)) < 1e-9          # the law's reference is the ramp itself
    _, _, _, q_fine, _ = _ramped(path, 0.002, 1)
    held, _, sampled, q_held, _ = _ramped(path, 0.01, 0)
    assert np.max(np.abs(held - sampled)) < 1e-9            # zero-order: the step's sampled angle
    assert np.max(np.abs(held - ramp)) == pytest.approx(RATE * 0.01, rel=1e-6)
    # the first-order hold's run does not depend on the communication step (each step's inputs
    # continue the running line, so the integration runs on across them: 5e-16 rad measured); the
    # zero-order hold's shoulder lags it by 1.0e-3 rad at 0.3 s (measured)
    assert abs(q_fine - q_coarse) < 1e-12
    assert abs(q_held - q_coarse) > 1e-4


def test_the_kernels_stepper_holds_the_reference_along_its_rate():
    """The compiled stepper (kernel/stepper.py) integrates the first-order hold itself: the
    humanoid standing on still ground, its right shoulder's reference a line from t = 0 given as
    JointReference(origin=0) (the kernel steps it), ends where the same line given as a callable
    ends (a time-varying reference: scipy's DOP853 on the Python reference steps it)."""
    from flier_model.models import paper_humanoid
    from flier_model.objects import ContactObject
    from flier_model.simulator import JointReference, Simulator, place_on_object

    model = paper_humanoid()
    ground = ContactObject.ground()
    q0 = model.q_reference.copy()
    rate = np.zeros(model.n)
    rate[JOINT - 1] = RATE
    zeros = np.zeros(model.n)
    held = JointReference(q0, rate, zeros, origin=0.0)
    line = JointReference(lambda t: q0 + rate * t, lambda t: rate, lambda t: zeros)
    ends = []
    for reference in (held, line):
        sim = Simulator(model, ground, *place_on_object(model, ground, height=0.0), reference=reference)
        sim.advance(0.2)
        ends.append(sim.q.copy())
    assert np.max(np.abs(ends[0] - ends[1])) < 1e-8
    assert abs(ends[0][7 + JOINT - 1] - q0[JOINT - 1]) > 0.05   # the shoulder did follow the line
