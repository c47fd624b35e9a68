"""Posture.fmu's sagittal hip strategy (co_sim/hip_strategy.py): off at hip.gain 0 to the bit,
and on, the soles back in full contact right after the saturating push's release where the
ankle-only controller rocks on its heels for half a second."""
import math

import numpy as np

from co_sim import posture_study as study
from co_sim.posture import PostureController

HIP_ON = {"hip.gain": 4.0}          # README "Posture.fmu": the tested gain
PUSH = {"push_torque": 120.0, "push_duration": 0.3}   # the saturation test's push (tests/test_posture.py)
RELEASE = study.PUSH_START + 0.3    # s: the push ends


def _not_full(r) -> np.ndarray:
    return (r["flier.right_foot.contact"] != 1) | (r["flier.left_foot.contact"] != 1)


def test_at_zero_hip_gain_nothing_of_the_hip_strategy_reaches_the_outputs():
    # Oracle: the same core with the hip strategy's parameters and inputs set to other values.
    # With hip.gain 0 its branch is not entered, so every output is equal to the bit whatever
    # the other hip parameters and the reaction inputs (the ankle-only controller of before).
    def outputs(hip_params: dict, reactions: float):
        c = PostureController()
        for name, value in hip_params.items():
            assert c.set(name, value), c.refusal
        c.set("com.x", 0.01)
        c.set("com.vx", -0.05)
        c.set("com.z", 0.95)
        assert c.initialize(0.0) == []
        rows = []
        for k in range(5):
            for sole in ("right_foot", "left_foot"):
                c.set(f"{sole}.fz", 300.0 * reactions)
                c.set(f"{sole}.ty", 40.0 * reactions)   # CoP 0.13 m behind: past the heel margin
            c.set("dq[5]", reactions)
            c.set("com.x", 0.01 - 0.005 * k)
            assert c.step(0.01 * k, 0.01) == []
            rows.append({n: c.get(n) for n in c.port if c.port[n].causality == "output"})
        return rows
    base = outputs({"hip.gain": 0.0}, 1.0)
    other = outputs({"hip.gain": 0.0, "hip.kp": 5.0, "hip.ankle": 3.0, "hip.margin": 0.1, "hip.max": 7.0,
                     "hip.release": 0.01}, 2.0)
    assert all(a[n] == b[n] for a, b in zip(base, other) for n in a)
    # and on, the same inputs do reach the references and torques
    on = outputs({"hip.gain": 4.0}, 1.0)
    assert on[-1]["tau_ff[5]"] != base[-1]["tau_ff[5]"] and on[-1]["hip.torque"] > 0.0


def test_with_the_hip_strategy_the_soles_are_full_again_right_after_the_saturating_push(fmus):
    # Oracle: the ankle-only controller on the same push, and the foot statics of the release.
    # The push is an ankle torque (posture_study), so its end is a step of -120 N m in the ankle
    # torques: it moves the soles' CoP back by 120 N m / (m g = 692 N) = 0.17 m at once, more
    # than the 0.065 m between the stance's CoP and the heels, so no controller that acts after
    # the release can keep the soles flat at that instant; what the hips can do is bring them
    # back. Measured: ankle-only rocks on the heels from 0.388 s to 0.87 s (0.48 s of it after
    # the release); with the hip strategy the soles are off full contact 0.40-0.47 s only and full
    # to the end. Bounds: ankle-only at least 0.35 s, the hips at most 0.12 s (0.07 s measured
    # plus 5 steps of 10 ms for sampling).
    ankle = study.run(study.case(controller=True, roll_ramp=0.0), stop_time=1.2, push=True, **PUSH)
    hips = study.run(study.case(controller=True, roll_ramp=0.0, gains=HIP_ON), stop_time=1.2, push=True, **PUSH)
    assert 0.01 * np.count_nonzero(_not_full(ankle) & (ankle.t >= RELEASE)) > 0.35
    off = _not_full(hips)
    assert 0.01 * np.count_nonzero(off) <= 0.12
    assert not np.any(off[hips.t > RELEASE + 0.12])         # full from 0.52 s to the end
    assert hips.message == "stop time reached" and np.all(hips["flier.fallen"] == 0)
    # the mechanism: hip extension (> 0, the trunk driven back, the legs forward) while the CoP
    # was at the heels, the trunk back by less than 0.1 rad (measured 0.057 rad)
    assert np.max(hips["posture.hip.torque"]) > 20.0
    assert np.min(hips["flier.base.pitch"]) > -0.1


def test_a_larger_push_with_the_hip_strategy_does_not_fall_and_rocks_no_longer(fmus):
    # Oracle: the ankle-only controller. 140 N m for 0.3 s lifts the heels already when the push
    # starts (the CoP 0.2 m forward at once, past the toes): measured off full contact 0.68 s
    # with the hips, 0.69 s ankle-only, neither falls. Without the gate on the mass centre's
    # direction (README) the hips bent the trunk into this toe phase and the body fell: 10 % more
    # rocking than ankle-only would already show that kind of harm.
    push = {"push_torque": 140.0, "push_duration": 0.3}
    ankle = study.run(study.case(controller=True, roll_ramp=0.0), stop_time=1.6, push=True, **push)
    hips = study.run(study.case(controller=True, roll_ramp=0.0, gains=HIP_ON), stop_time=1.6, push=True, **push)
    assert np.all(hips["flier.fallen"] == 0) and np.all(ankle["flier.fallen"] == 0)
    t_ankle, t_hips = (0.01 * np.count_nonzero(_not_full(r)) for r in (ankle, hips))
    assert t_ankle > 0.5 and t_hips < 1.1 * t_ankle, (t_ankle, t_hips)
    assert math.isfinite(float(np.max(np.abs(hips["flier.com.x"])))) and np.max(np.abs(hips["flier.base.pitch"])) < 0.1
