"""Posture.fmu, the posture controller (flier_model/posture.py): its references against the
kinematics of a tilted deck, zero gains = the flier's own PD hold to the bit, a slowly tilting
deck (a sole leaves full contact later than the stiff body's), and recovery after a push."""
import math

import numpy as np
import pinocchio as pin
import pytest
from test_fmu import Slave, same
from test_misuse import ERROR, Recorder

from co_sim import posture_study as study
from flier_model.objects import rpy_to_matrix
from flier_model.posture import GAINS, PostureController

ZERO_GAINS = {name: 0.0 for name, *_ in GAINS}


def _references_on(roll: float, pitch: float):
    """World rotations of both soles and of the trunk when the right sole lies on a deck tilted by
    (roll, pitch) and the joints are at the controller's gravity-aligned references (no feedback)."""
    c = PostureController()
    for name in ZERO_GAINS:
        if name != "tilt.gain":
            c.set(name, 0.0)
    c.set("platform.roll", roll)
    c.set("platform.pitch", pitch)
    assert c.initialize(0.0) == []
    q_ref = np.array([c.get(f"q_ref[{i}]") for i in range(1, 19)])
    model = c.model
    data = model.pin_model.createData()
    pin.framesForwardKinematics(model.pin_model, data, model.neutral_q(q_ref))
    R_deck = rpy_to_matrix(roll, pitch, 0.0)
    R_base = R_deck @ data.oMf[model.sole_frame_ids[0]].rotation.T   # the right sole on the deck
    left = R_base @ data.oMf[model.sole_frame_ids[1]].rotation
    return R_deck, left, R_base @ data.oMi[1].rotation


@pytest.mark.parametrize("roll, pitch", [(0.2, 0.0), (0.0, 0.2), (-0.15, 0.0), (0.0, -0.1)])
def test_gravity_aligned_references_put_both_soles_on_the_deck_and_keep_the_trunk_upright(roll, pitch):
    # Oracle: the kinematics (Pinocchio). About one axis the joint rotations of each chain add
    # (pitch: ankle; roll: the legs' parallelogram, hip roll -phi, ankle roll +phi, waist +phi),
    # so the left sole is parallel to the deck and the trunk level to round-off (1e-12 rad).
    R_deck, left, trunk = _references_on(roll, pitch)
    assert np.linalg.norm(pin.log3(left.T @ R_deck)) < 1e-12
    assert np.linalg.norm(pin.log3(trunk)) < 1e-12


def test_gravity_aligned_references_on_a_deck_tilted_about_both_axes():
    # About two axes the rotations do not commute: the soles stay parallel (both chains get the
    # same offsets, 1e-12), the trunk is off by second order, below roll x pitch (5e-3 rad here).
    R_deck, left, trunk = _references_on(0.1, -0.05)
    assert np.linalg.norm(pin.log3(left.T @ R_deck)) < 1e-12
    assert np.linalg.norm(pin.log3(trunk)[:2]) < 0.1 * 0.05


def test_the_core_refuses_bad_gains_with_the_range():
    c = PostureController()
    assert not c.set("ankle.kp", -1.0)
    assert "ankle.kp" in c.refusal and ">= 0" in c.refusal
    assert not c.set("ankle.kd", math.nan)
    assert "not finite" in c.refusal
    assert not c.set("lean.max", 2.0)
    assert "[0, 1]" in c.refusal
    assert c.initialize(0.0)  # refused while a bad value stands, with the messages
    assert not c.set("tilt.gian", 1.0) and "not an input or parameter" in c.refusal


def test_zero_gains_are_the_flier_s_own_pd_hold_to_the_bit(fmus):
    # Oracle: the same case without the controller. With every gain 0 the controller writes the
    # nominal references (the flier's q_ref), 0 and 0, so the flier's inputs never change and
    # its integration runs as alone: every flier output equal to the bit, on the tilting deck.
    alone = study.run(study.case(controller=False), stop_time=1.0)
    coupled = study.run(study.case(controller=True, gains=ZERO_GAINS), stop_time=1.0)
    names = [n for n in alone.columns if n.startswith("flier.")]
    assert len(names) > 100   # every output of the flier (116)
    for n in names:
        a, b = alone[n], coupled[n]
        assert np.array_equal(a, b, equal_nan=True), n
    # and with the controller's gains (the default), the run differs
    controlled = study.run(study.case(controller=True), stop_time=0.2)
    assert not np.array_equal(controlled["flier.q[8]"], alone["flier.q[8]"][:len(controlled.t)])


@pytest.mark.slow
def test_on_a_slowly_tilting_deck_the_soles_stay_flat_beyond_the_stiff_body_s_tilt(fmus):
    # Oracle: the stiff body's own tipping on the same deck (roll 0.03 t^2 rad). Measured: its
    # left sole goes onto its edge at roll 0.069 rad (1.52 s); the statics of a rigid body on
    # two 0.10 m soles 0.18 m apart with its mass centre 1.04 m above them put it at this order
    # (a sole's CoP reaches its edge well before the body's tips over both, 0.14 / 1.04 = 0.13).
    stiff = study.run(study.case(controller=False), stop_time=1.7)
    t_stiff = study.first_partial_contact(stiff)
    tilt_stiff = float(np.interp(t_stiff, stiff.t, study.roll_of(stiff)))
    assert 0.05 < tilt_stiff < 0.09, tilt_stiff
    # With the controller both soles stay in full contact (no contact change in the event log
    # either) to 2.5 s, roll 0.1875 rad: 2.7 times the stiff body's tilt (README: to 0.49 rad).
    held = study.run(study.case(controller=True), stop_time=2.5)
    assert held.message == "stop time reached"
    assert study.first_partial_contact(held) == np.inf
    assert study.roll_of(held)[-1] > 2.5 * tilt_stiff
    # ... and it keeps the mass centre over the soles: within 25 mm of where it stood, sideways
    # (the stiff body's has moved 75 mm when its sole tips, measured)
    assert np.max(np.abs(held["flier.com.y"] - held["flier.com.y"][0])) < 0.025
    assert abs(np.interp(t_stiff, stiff.t, stiff["flier.com.y"] - stiff["flier.com.y"][0])) > 0.04


@pytest.mark.slow
def test_on_a_slowly_pitching_deck_toes_up_the_ankles_hold_the_body_over_the_soles(fmus):
    # Oracle: the stiff body's tipping on the same deck pitching toes up (pitch -0.03 t^2 rad):
    # its mass centre stands 55 mm behind the sole centres, 65 mm in front of the heels, 1.04 m
    # up, so it tips onto the heels near 0.065 / 1.04 = 0.063 rad (measured 0.0627 rad, 1.45 s).
    stiff = study.run(study.case(controller=False, roll_ramp=0.0, pitch_ramp=study.PITCH_RAMP), stop_time=1.6)
    t_stiff = study.first_partial_contact(stiff)
    tilt_stiff = -float(np.interp(t_stiff, stiff.t, study.pitch_of(stiff)))
    assert 0.055 < tilt_stiff < 0.07, tilt_stiff
    # with the controller (ankle pitch following the deck, the lean PD and integral) no sole
    # leaves full contact to 2.4 s, 0.173 rad, and the mass centre stays within 15 mm of its
    # place fore and aft (measured 12.8 mm to 3 s)
    held = study.run(study.case(controller=True, roll_ramp=0.0, pitch_ramp=study.PITCH_RAMP), stop_time=2.4)
    assert study.first_partial_contact(held) == np.inf
    assert -study.pitch_of(held)[-1] > 2.5 * tilt_stiff
    assert np.max(np.abs(held["flier.com.x"] - held["flier.com.x"][0])) < 0.015


@pytest.mark.slow
def test_after_a_push_on_a_still_deck_the_body_is_upright_again_within_1_2_s(fmus):
    # Oracle: the stance before the push. A pulse of 8 N m s about the ankles (study.PUSH_*);
    # upright again = the mass centre within 2 mm of its place before the push and slower than
    # 5 mm/s from then on (study.recovery_time). Measured: 1.01 s with the default gains; the
    # bound 1.2 s leaves 20 % for the step and round-off. The stiff body alone oscillates
    # longer than the run (2.5 s): it is not back within those bounds.
    controlled = study.run(study.case(controller=True, roll_ramp=0.0), stop_time=2.5, push=True)
    t_up = study.recovery_time(controlled)
    assert t_up < 1.2, t_up
    moved = np.max(np.abs(controlled["flier.com.x"] - controlled["flier.com.x"][0]))
    assert moved > 0.004   # the push did move it (measured 5.6 mm)
    stiff = study.run(study.case(controller=False, roll_ramp=0.0), stop_time=2.5, push=True)
    assert study.recovery_time(stiff) > 1.5


def _fed(slave, t: float):
    """Feed Posture.fmu a body leaning and swaying (inputs as the flier would give them)."""
    slave.set("com.x", 0.006 + 0.01 * math.sin(3.0 * t))
    slave.set("com.vx", 0.03 * math.cos(3.0 * t))
    slave.set("com.z", 0.95)


def test_posture_fmu_state_is_restored_to_the_bit_and_bad_inputs_are_refused_not_fatal(fmus):
    s = Slave(fmus["Posture"]).init()
    for _ in range(5):
        _fed(s, s.t)
        s.step(0.01)
    state, t0 = s.fmu.getFMUstate(), s.t
    first = []
    for _ in range(5):   # the integral state moves: what is restored must include it
        _fed(s, s.t)
        s.step(0.01)
        first.append(s.outputs())
    s.fmu.setFMUstate(state)
    s.t = t0
    again = []
    for _ in range(5):
        _fed(s, s.t)
        s.step(0.01)
        again.append(s.outputs())
    assert all(same(a, b) for a, b in zip(first, again))
    assert first[0]["q_ref[7]"] != first[-1]["q_ref[7]"]   # the references did change
    s.close()
    # a non-finite input: an error status with the variable and the allowed values, the step
    # refused (discard), the instance alive; a valid value lets it go on
    r = Recorder(fmus["Posture"])
    r.fmu.setupExperiment(startTime=0.0)
    r.fmu.enterInitializationMode()
    r.fmu.exitInitializationMode()
    assert r.set("com.x", math.nan) == ERROR
    assert any("com.x" in m and "not finite" in m for _, m in r.log)
    assert r.status(r.fmu.doStep, currentCommunicationPoint=0.0, communicationStepSize=0.01) == 2   # fmi2Discard
    assert r.set("com.x", 0.0) == 0
    assert r.status(r.fmu.doStep, currentCommunicationPoint=0.0, communicationStepSize=0.01) == 0


@pytest.mark.slow
def test_a_larger_push_saturates_the_ankle_strategy_the_soles_rock_on_their_heels(fmus):
    # The push the sagittal hip strategy is measured on (flier_model/hip_strategy.py,
    # tests/test_hip_strategy.py): 120 N m for 0.3 s (36 N m s, 4.5 times the recovery test's).
    # Oracle: the statics of a foot rocking on its heel. The ankle axis is 0.06 m in front of the
    # heel, the foot's mass centre 0.12 m;
    # the body above the ankles (70.53 - 2 x 1.53 kg) presses each ankle down, so the ankle
    # torques that hold the feet on their heel edges total -(0.06 x 67.47 + 0.12 x 3.06) x 9.81
    # = -43.3 N m: the most the ankles can give before the soles rotate. Measured -38.2 to
    # -40.3 N m (the body's vertical acceleration and the feet's rotation on the heels); 15 %.
    r = study.run(study.case(controller=True, roll_ramp=0.0), stop_time=1.0, push=True,
                  push_torque=120.0, push_duration=0.3)
    end = study.PUSH_START + 0.3
    rocking = (r["flier.right_foot.contact"] == 2) & (r["flier.left_foot.contact"] == 2) & (r.t > end + 0.05)
    assert 0.3 < 0.01 * np.count_nonzero(rocking) < 0.6   # measured 0.42 s on the heels, after the pulse
    ankle = (r["flier.tau[7]"] + r["flier.tau[13]"])[rocking]
    limit = -(0.06 * (70.53 - 2 * 1.53) + 0.12 * 2 * 1.53) * 9.81
    assert np.all(np.abs(ankle / limit - 1.0) < 0.15), (ankle.min(), ankle.max(), limit)
    # the default push stays off the edges after the pulse's release step (only the release rocks them)
    small = study.run(study.case(controller=True, roll_ramp=0.0), stop_time=1.0, push=True)
    settled = small.t > study.PUSH_START + study.PUSH_DURATION + 0.03
    assert np.all(small["flier.right_foot.contact"][settled] == 1)
