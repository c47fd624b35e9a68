"""Posture.fmu's state with the hip strategy working: its torque tau_s is part of the state.

test_posture.py restores a state at hip.gain 0, where tau_s stays 0. Here the soles' CoP sits in
the heel margin while the mass centre moves back, so tau_s is taken up; the state is taken there,
a detour with the CoP centred lets tau_s fall back (hip.release), and the restored run must
continue as the uninterrupted one, bit for bit.
"""
from test_fmu import Slave, same

STEP = 0.01
SOLE_HALF_LENGTH = 0.12   # m: the paper humanoid's 0.24 m sole
FZ = 350.0                # N on each sole


def feed(s: Slave, heel: bool) -> None:
    """Both soles loaded; their CoP 1 cm in front of the heel edge (2 cm into the 3 cm margin) or
    at the sole centre; the mass centre moving back."""
    a = -(SOLE_HALF_LENGTH - 0.01) if heel else 0.0   # CoP ahead of the sole centre, a = -t_y / f_z
    for sole in ("right_foot", "left_foot"):
        s.set(f"{sole}.contact", 1)
        s.set(f"{sole}.fz", FZ)
        s.set(f"{sole}.ty", -a * FZ)
    s.set("com.z", 0.95)
    s.set("com.vx", -0.05)


def run(s: Slave, heel: bool, steps: int) -> list[dict]:
    out = []
    for _ in range(steps):
        feed(s, heel)
        s.step(STEP)
        out.append(s.outputs())
    return out


def test_restored_hip_strategy_torque_continues_bit_identically(fmus):
    ref = Slave(fmus["Posture"], "uninterrupted").init(**{"hip.gain": 4.0})
    run(ref, True, 5)
    at_save = ref.outputs()
    after = run(ref, False, 10)   # the demand gone: tau_s falls back with hip.release
    ref.close()
    assert at_save["hip.overshoot"] > 0.015 and at_save["hip.torque"] > 10.0
    assert after[-1]["hip.torque"] < 0.5 * at_save["hip.torque"]

    s = Slave(fmus["Posture"], "saved").init(**{"hip.gain": 4.0})
    run(s, True, 5)
    state, t = s.fmu.getFMUstate(), s.t
    run(s, False, 20)             # the detour: tau_s down to a fraction of the saved one
    s.fmu.setFMUstate(state)
    s.t = t
    assert same(s.outputs(), at_save)
    again = run(s, False, 10)
    assert all(same(a, b) for a, b in zip(again, after))
    s.close()
