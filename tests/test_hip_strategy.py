"""Posture.fmu's sagittal hip strategy (flier_model/hip_strategy.py): off at hip.gain 0 to the bit,
and on, the soles back in full contact right after the saturating push's release where the
ankle-only controller rocks on its heels for half a second."""
import math

import numpy as np
import pytest

from co_sim import hip_study
from co_sim import posture_study as study
from flier_model.posture import PostureController

HIP_ON = {"hip.gain": 4.0}          # README "Posture.fmu": the tested gain
PUSH = {"push_torque": 120.0, "push_duration": 0.3}   # the saturation test's push (tests/test_posture.py)
RELEASE = study.PUSH_START + 0.3    # s: the push ends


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


@pytest.mark.slow
def test_with_the_hip_strategy_the_saturating_push_rocks_the_soles_a_third_as_long(fmus):
    # Oracle: the ankle-only controller on the same push, and the foot statics of the release.
    # The push is an ankle torque (posture_study), so its end is a step of -120 N m in the ankle
    # torques: it moves the soles' CoP back by 120 N m / (m g = 692 N) = 0.17 m at once, more
    # than the 0.065 m between the stance's CoP and the heels, so no controller that acts after
    # the release keeps the soles flat at that instant; the hips shorten the rocking after it.
    # Measured (co_sim/hip_study.py): ankle-only off full contact 0.49 s (0.388-0.87 s, on both
    # heels); with the hip strategy 0.16 s (0.40-0.56 s), full from then on. Bounds: ankle-only
    # more than 0.35 s after the release; the hips at most half the ankle-only time, and full
    # from 0.65 s (0.09 s after the measured last, 9 communication steps) to the end.
    ankle = study.run(study.case(controller=True, roll_ramp=0.0), stop_time=1.2, push=True, **PUSH)
    hips = study.run(study.case(controller=True, roll_ramp=0.0, gains=HIP_ON), stop_time=1.2, push=True, **PUSH)
    t_ankle = 0.01 * np.count_nonzero(hip_study.not_full(ankle))
    assert 0.01 * np.count_nonzero(hip_study.not_full(ankle) & (ankle.t >= RELEASE)) > 0.35
    off = hip_study.not_full(hips)
    assert 0.01 * np.count_nonzero(off) <= 0.5 * t_ankle, (0.01 * np.count_nonzero(off), t_ankle)
    assert not np.any(off[hips.t > 0.65])
    assert hips.message == "stop time reached" and np.all(hips["flier.fallen"] == 0)
    # the mechanism: hip extension (> 0: the trunk driven back, the legs forward) while the CoP
    # is at the heels, the trunk back by less than 0.1 rad (measured 0.044 rad)
    assert np.max(hips["posture.hip.torque"]) > 20.0
    assert np.min(hips["flier.base.pitch"]) > -0.1


@pytest.mark.slow
def test_a_larger_push_with_the_hip_strategy_rocks_less_and_does_not_fall(fmus):
    # Oracle: the ankle-only controller. 180 N m for 0.3 s lifts the heels already at the push's
    # start (the CoP 0.26 m forward at once, past the toes) and then rocks the soles on the heels.
    # Measured (co_sim/hip_study.py, 4 s): ankle-only off full contact 2.01 s, to 2.42 s; with
    # the hip strategy 0.84 s, to 1.20 s; neither falls. Here to 1.6 s: ankle-only 1.32 s off
    # and still rocking at the end (bound: more than 1 s), the hips 0.84 s, 0.64 times as long
    # (bound 0.7: the 10 ms sampling of contact changes, 5 steps), full from 1.3 s (1.20 s
    # measured). The fault this guards against, planted once: without the capture-point bound on
    # the ankle relief (README) the soles rocked 1.25 s here (and 0.39 s on the 120 N m push);
    # with hip.release 0.3 s as well the body fell on this push.
    push = {"push_torque": 180.0, "push_duration": 0.3}
    ankle = study.run(study.case(controller=True, roll_ramp=0.0), stop_time=1.6, push=True, **push)
    hips = study.run(study.case(controller=True, roll_ramp=0.0, gains=HIP_ON), stop_time=1.6, push=True, **push)
    assert np.all(hips["flier.fallen"] == 0) and np.all(ankle["flier.fallen"] == 0)
    t_ankle, t_hips = (0.01 * np.count_nonzero(hip_study.not_full(r)) for r in (ankle, hips))
    assert t_ankle > 1.0 and hip_study.not_full(ankle)[-1]
    assert t_hips < 0.7 * t_ankle, (t_ankle, t_hips)
    assert not np.any(hip_study.not_full(hips)[hips.t > 1.3])
    assert math.isfinite(float(np.max(np.abs(hips["flier.com.x"])))) and np.max(np.abs(hips["flier.base.pitch"])) < 0.1


def test_a_hip_extension_torque_moves_the_soles_cop_forward(fmus):
    # The sign the law is built on, through the FMUs: +30 N m of tau_ff on each hip pitch joint
    # (extension: the thighs swing back relative to the pelvis) for 0.1 s on the standing body
    # (the ankle-only controller, the flier's stiff hip PD). Oracle: the statics bound. Were the
    # whole 60 N m passed to the ground through the stiff legs, the CoP would move forward by
    # 60 / (m g = 692 N) = 87 mm; part of it turns the trunk back instead. Measured: 21 mm
    # forward at most (cop.x 12.3 -> 33.1 mm), the trunk pitched back (-0.008 rad by 0.2 s).
    from co_sim.master import run_case

    def pulse(t, instances):
        if 0.1 - 1e-9 <= t < 0.2 - 1e-9:
            for j in (5, 11):
                name = f"tau_ff[{j}]"
                instances["flier"].set(name, instances["posture"].get([name])[0] + 30.0)

    r = run_case(study.case(controller=True, roll_ramp=0.0), stop_time=0.25, before_step=pulse)
    rows = np.array([[float(x) for x in row] for row in r.rows])
    col = {n: i for i, n in enumerate(r.columns)}
    t, cop, pitch = rows[:, 0], rows[:, col["flier.cop.x"]], rows[:, col["flier.base.pitch"]]
    before = cop[np.searchsorted(t, 0.1 - 1e-9)]
    shift = np.max(cop[(t > 0.1) & (t <= 0.2)]) - before
    assert 0.01 < shift < 0.087, shift
    assert np.min(pitch[t <= 0.25]) < -0.004
