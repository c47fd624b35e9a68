"""A person who balances (issue 20): Posture.fmu's extrapolated centre of mass against an
independent computation, a re-stood person's start, the stance, the tipping ramps against the
statics, and bad case keys (file:line and the fix)."""
from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
import tomllib
from scipy.spatial.transform import Rotation

from co_sim.master import run_case
from co_sim.mii import HUMANOID_TEMPLATE, mii_case
from co_sim.standing import controlled_case, flier_model_of
from flier_model import balance
from flier_model.models.paper_humanoid import STAND_POSTURE

G = 9.81
DECK = "[deck]\nx = 10.0\ny = 3.0\nz = 2.0\n"


def _controlled(fmus, person, ship=None, step=0.01):
    case = mii_case({"minutes": 1.0, "sea_state": 5, "heading_deg": 45.0, "seed": 7,
                     "deck": {"x": 10.0, "y": 3.0, "z": 2.0}, "person": person})
    template = tomllib.loads(HUMANOID_TEMPLATE.read_text())
    template["_file"] = str(HUMANOID_TEMPLATE)
    template["fmu"][0]["parameters"].update(case.ship_parameters)
    template["step"] = step
    return case, controlled_case(case, template, str(fmus["Flier"]))


def _independent_xcom(row, col):
    """Hof's XcoM relative to the deck along its gravito-inertial vertical, written out here from
    the flier's com and the deck's outputs (scipy's rotations, not flier_model.balance)."""
    def value(n):
        return row[col[n]]
    R = Rotation.from_euler("ZYX", [value("ship.platform.yaw"), value("ship.platform.pitch"),
                                    value("ship.platform.roll")])
    o = np.array([value(f"ship.platform.{a}") for a in "xyz"])
    c = np.array([value(f"flier.com.{a}") for a in "xyz"])
    vc = np.array([value(f"flier.com.v{a}") for a in "xyz"])
    w = np.array([value(f"ship.platform.w{a}") for a in "xyz"])
    d = c - o
    v = R.inv().apply(vc - np.array([value(f"ship.platform.v{a}") for a in "xyz"]) - np.cross(w, d))
    acc = (np.array([value(f"ship.platform.a{a}") for a in "xyz"])
           + np.cross(np.array([value(f"ship.platform.alpha{a}") for a in "xyz"]), d) + np.cross(w, np.cross(w, d)))
    gi = R.inv().apply(np.array([0.0, 0.0, -G]) - acc)
    r = R.inv().apply(d)
    omega0 = math.sqrt(-gi[2] / r[2])
    return r[:2] + v[:2] / omega0 + r[2] * gi[:2] / -gi[2]


def _qhull_margin(point, corners):
    """The oracle: scipy's Qhull, its facets' unit outward normals n and offsets c (n . x + c <= 0 inside)."""
    from scipy.spatial import ConvexHull
    hull = ConvexHull(np.asarray(corners, dtype=float))
    return float(-np.max(hull.equations[:, :2] @ np.asarray(point, dtype=float) + hull.equations[:, 2]))


def test_the_support_margin_is_qhulls_signed_distance_inside_and_out():
    """balance.support_margin (its own monotone-chain hull) against scipy's Qhull: random point
    sets, two parallel soles whose heel and toe corners line up (collinear hull points), points
    inside and outside; a degenerate support is refused with the reason."""
    rng = np.random.default_rng(20)
    sole = np.array([[0.2, 0.05], [0.2, -0.05], [-0.06, 0.05], [-0.06, -0.05]])
    soles = np.vstack([sole + [0.0, 0.2], sole - [0.0, 0.2]])
    cases = [(rng.normal(size=(int(rng.integers(3, 12)), 2)), rng.normal(size=2) * 1.5) for _ in range(500)]
    cases += [(soles, p) for p in ([0.0, 0.0], [0.07, 0.249], [0.3, 0.0], [-0.5, 0.4], [0.2, 0.0])]
    for corners, point in cases:
        assert balance.support_margin(point, corners) == pytest.approx(_qhull_margin(point, corners), abs=1e-12)
    assert balance.support_margin([0.0, 0.0], soles) == pytest.approx(0.06)   # the heel edge is nearest
    with pytest.raises(ValueError, match="collinear"):
        balance.support_margin([0.0, 0.0], [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]])
    with pytest.raises(ValueError, match="finite"):
        balance.support_margin([0.0, 0.0], np.vstack([soles, [math.nan, 0.0]]))
    assert math.isnan(balance.support_margin([math.nan, 0.0], soles))   # not a number: not "deep inside"


@pytest.mark.slow
def test_posture_fmu_xcom_equals_an_independent_computation_from_the_mass_centre(fmus):
    """0.3 s of the controlled humanoid in sea state 5 (through fmpy): Posture.fmu's xcom.x,
    xcom.y at each sample are Hof's XcoM of the flier's com and com velocity one sample earlier
    (Jacobi: the controller read those), to 1e-9 m."""
    _, case = _controlled(fmus, {"model": "humanoid", "fmu": str(fmus["Flier"])})
    result = run_case(case, stop_time=0.3)
    col = {n: i for i, n in enumerate(result.columns)}
    assert len(result.rows) == 31
    worst = 0.0
    for before, after in zip(result.rows[:-1], result.rows[1:]):
        xcom = np.array([after[col["posture.xcom.x"]], after[col["posture.xcom.y"]]])
        worst = max(worst, float(np.max(np.abs(xcom - _independent_xcom(before, col)))))
    assert worst < 1e-9, worst
    # and it moved: the deck's motion is in it (not a constant)
    xs = [r[col["posture.xcom.x"]] for r in result.rows]
    assert max(xs) - min(xs) > 1e-3


def test_a_restood_person_starts_with_every_sole_full_and_the_decks_velocity(fmus):
    """The controlled humanoid stood up at t = 7.3 s on the moving deck (a fresh run from there,
    as after an MII): every sole FULL, and the mass centre moving with the deck (the velocity
    field of the deck at the mass centre) to 1e-9 m/s."""
    _, case = _controlled(fmus, {"model": "humanoid", "fmu": str(fmus["Flier"])})
    result = run_case(case, start_time=7.3, stop_time=7.32)
    col = {n: i for i, n in enumerate(result.columns)}
    first = result.rows[0]
    assert first[0] == 7.3
    assert all(int(first[col[f"flier.{s}.contact"]]) == 1 for s in ("right_foot", "left_foot"))
    def value(n):
        return first[col[n]]
    d = np.array([value(f"flier.com.{a}") - value(f"ship.platform.{a}") for a in "xyz"])
    deck_v = np.array([value(f"ship.platform.v{a}") for a in "xyz"]) + np.cross(
        np.array([value(f"ship.platform.w{a}") for a in "xyz"]), d)
    vcom = np.array([value(f"flier.com.v{a}") for a in "xyz"])
    assert np.linalg.norm(deck_v) > 0.1            # the deck moves there
    assert np.max(np.abs(vcom - deck_v)) < 1e-9


def _scripted_standings(fmus, monkeypatch, margin, duration, refuse=lambda start, t: False):
    """simulate_controlled of the humanoid on a scripted master: each standing (a run_case from
    its start) samples `margin(start, t)` as Posture.fmu's xcom.margin every 10 ms, a sole off
    FULL in the first step of a standing that starts outside, and its step to t refused where
    `refuse(start, t)`."""
    import dataclasses

    from co_sim import master
    from co_sim.standing import XCOM, simulate_controlled
    from flier_model.contact import Character

    full, edge = int(Character.FULL), int(Character.EDGE)
    columns = ["t", XCOM, "flier.fallen", "flier.right_foot.contact", "flier.left_foot.contact",
               "flier.right_foot.slip", "flier.left_foot.slip"]

    def scripted(case, *, start_time=0.0, progress=None, stop_when=None, **_):
        rows, stop = [], case["stop_time"]
        for k, t in enumerate(np.round(np.arange(start_time, stop + 1e-9, case["step"]), 9)):
            if k and refuse(start_time, t):
                return master.CosimResult(columns, rows, [], False, f"stopped at t = {rows[-1][0]:.6f} s: refused")
            tips = k == 1 and margin(start_time, start_time) < 0.0
            rows.append([float(t), margin(start_time, t), 0, full, edge if tips else full, 0, 0])
            if k and stop_when(float(t), dict(zip(columns, rows[-1]))):
                return master.CosimResult(columns, rows, [], True, "stopped", stopped_at=float(t))
        return master.CosimResult(columns, rows, [], True, "stop time reached")

    monkeypatch.setattr(master, "run_case", scripted)
    case, _ = _controlled(fmus, {"model": "humanoid", "fmu": str(fmus["Flier"])})
    return simulate_controlled(dataclasses.replace(case, duration=duration), progress=False)


def test_a_fresh_standing_that_starts_outside_its_support_is_held_on_not_counted(fmus, monkeypatch):
    """The re-standing loop of `flier mii` (co_sim/standing.py) on a scripted co-simulation (the
    master's run_case replaced by rows of the XcoM margin; the physics is elsewhere in this file):
    an onset at 1.00 s; every standing from 1.00 to 1.04 s starts with its XcoM outside (and one
    of its soles tips in its first step), so the person holds on and nothing of them counts; the
    standing of 1.05 s starts inside and leaves in its first step (an onset at 1.06 s, re-stood
    there); the last standing goes to the end. Before, the standing of 1.00 s was counted on with
    no onset to end it, and an onset within a first step was counted but never re-stood."""
    def margin(start, t):
        if start < 1.0:
            return 0.05 if t < 1.0 - 1e-9 else -0.01
        if start < 1.05 - 1e-9:
            return -0.01                       # the deck's motion is past what the stance holds
        if start < 1.06 - 1e-9:
            return 0.05 if t < 1.06 - 1e-9 else -0.01
        return 0.05

    run = _scripted_standings(fmus, monkeypatch, margin, duration=1.5)
    assert [(round(m.t, 9), m.kind) for m in run.miis] == [(1.0, "xcom"), (1.06, "xcom")]
    assert [round(t, 9) for t in run.stands] == [0.0, 1.05, 1.06]
    assert "re-stood 2 times" in run.note and "held on 5 times (0.05 s in all)" in run.note, run.note
    assert run.observed == pytest.approx(1.5)


def test_a_refused_step_ends_a_standing_and_the_person_is_stood_again_there(fmus, monkeypatch):
    """A flier step refused (its integration failed: the woman's following seas at 400.13 s) ends
    that standing without an MII; the person is stood again at its last sample and the count goes
    on to the end, the refusal in `refused_at` and the note. A standing whose first step is
    refused has no sample to go on from: the run ends there, not completed."""
    run = _scripted_standings(fmus, monkeypatch, lambda start, t: 0.05, duration=1.0,
                              refuse=lambda start, t: start == 0.0 and t > 0.4 + 1e-9)
    assert run.miis == [] and [round(t, 9) for t in run.stands] == [0.0, 0.4] and run.refused_at == [0.4]
    assert run.observed == pytest.approx(1.0) and run.cosim.completed
    assert "re-stood 1 time;" in run.note and "re-stood after a refused step (stopped at t = 0.400000 s" in run.note
    run = _scripted_standings(fmus, monkeypatch, lambda start, t: 0.05, duration=1.0,
                              refuse=lambda start, t: t > 0.4 + 1e-9)
    assert run.refused_at == [0.4] and run.observed == pytest.approx(0.4) and not run.cosim.completed


def test_the_stance_at_sea_puts_the_soles_apart_level_and_the_mass_centre_midway():
    """The stance (defaults: 0.30 m between the inner edges, 7 deg toe-out): both soles in one
    plane, the gap as asked, the mass centre midway fore and aft, for the humanoid and a man."""
    for person in ({"model": "humanoid"}, {"model": "human", "stature": 1.8, "mass": 80.0, "sex": "male"}):
        case = mii_case({"minutes": 1.0, "sea_state": 3, "heading_deg": 0.0, "person": person})
        model = flier_model_of(case)
        q = balance.stance_posture(model, STAND_POSTURE)
        corners, com = balance._sole_geometry(model, q, balance.STANCE_TOE_OUT)
        n = len(model.corner_frame_ids[0])
        assert np.ptp(corners[:, 2]) < 1e-9
        assert corners[n:, 1].min() - corners[:n, 1].max() == pytest.approx(0.30, abs=1e-9)
        assert com[0] == pytest.approx(0.5 * (corners[:, 0].max() + corners[:, 0].min()), abs=1e-9)
        # the toe-out: each sole's long axis 7 deg outward of the heading
        assert q[2] == pytest.approx(STAND_POSTURE[2] - math.radians(7.0)) and q[8] == pytest.approx(math.radians(7.0))


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "co_sim.cli", *args], capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("person, line, words", [
    ('model = "block"\ncontroller = "posture"\n', 10, "the block has no joints for Posture.fmu to drive"),
    ('model = "humanoid"\ncontroller = "pid"\n', 10, 'choose "posture"'),
    ('model = "human"\nstature = 1.8\nmass = 80.0\nsex = "male"\nstance_width = 0.9\n', 13,
     "person.stance_width = 0.9 m is outside [0, 0.6] m"),
    ('model = "human"\nstature = 1.8\nmass = 80.0\nsex = "male"\n[person.posture]\n"ankle.kp" = -5.0\n', 14,
     "person.posture.ankle.kp = -5.0 is outside >= 0"),
    ('model = "humanoid"\n[person.posture]\n"ankle.kpp" = 5.0\n', 11, "is not a gain of Posture.fmu"),
    ('model = "humanoid"\ncontroller = "none"\nstance_width = 0.2\n', 11, 'set person.controller = "posture"'),
])
def test_bad_controller_keys_fail_with_file_line_and_the_fix(fmus, tmp_path, person, line, words):
    case = tmp_path / "bad.toml"
    case.write_text(f"minutes = 0.1\nsea_state = 5\nheading_deg = 45.0\n{DECK}[person]\n{person}")
    done = _cli("mii", str(case), "--quiet")
    assert done.returncode == 2, done.stderr
    assert f"{case}:{line}: " in done.stderr and words in done.stderr, done.stderr


def test_a_controller_for_a_flier_it_does_not_fit_fails_with_the_fix(fmus, tmp_path):
    case = tmp_path / "bioloid.toml"
    case.write_text(f'minutes = 0.1\nsea_state = 5\nheading_deg = 45.0\n{DECK}[person]\nmodel = "humanoid"\n'
                    f'fmu = "{fmus["Bioloid"]}"\n')
    done = _cli("mii", str(case), "--quiet")
    assert done.returncode == 2
    assert f"{case}:10: " in done.stderr and "Posture.fmu drives the paper humanoid's 18 joints" in done.stderr
    assert 'controller = "none"' in done.stderr


MAN = {"model": "human", "stature": 1.80, "mass": 80.0, "sex": "male"}


@pytest.mark.slow
@pytest.mark.parametrize("direction", ["forward", "aft", "pitch"])
def test_the_statue_tips_on_a_slow_ramp_where_its_mass_centre_is_over_the_sole_edge(fmus, direction):
    """The statue (the 1.80 m man in the ship case's feet-together stand, its stiff PD hold) on a
    slow ramp of the deck's acceleration: the force ratio at its first sole leaving FULL equals
    the statics' (the gravito-inertial vertical through the measured mass centre at the sole
    edge: distance over height, deck axes) to 5 %."""
    from co_sim.tipping import run_tipping
    (result,) = run_tipping(MAN, [direction], who=("statue",))
    assert result.sole_ratio == pytest.approx(result.predicted, rel=0.05), result
    assert 0.03 < result.sole_ratio < 0.2


@pytest.mark.slow
@pytest.mark.parametrize("direction", ["port", "roll"])
def test_the_statue_sideways_loses_its_xcom_where_its_mass_centre_is_over_the_outer_sole_edge(fmus, direction):
    """Sideways the statue's unloaded sole rolls onto its inner edge at about half the ratio
    the whole body tips at, an onset the polygon's statics do not predict; the body's own tip,
    its XcoM leaving the support, is at the statics' ratio from the mass centre measured then
    (over the downhill sole's outer edge) to 5 %."""
    from co_sim.tipping import run_tipping
    (result,) = run_tipping(MAN, [direction], who=("statue",))
    assert result.xcom_ratio == pytest.approx(result.xcom_predicted, rel=0.05), result
    assert result.sole_ratio < 0.6 * result.xcom_ratio, result  # the inner-edge onset comes first
    assert 0.08 < result.xcom_ratio < 0.2


@pytest.mark.slow
def test_the_controlled_man_tips_sideways_within_a_quarter_of_grahams_coefficient(fmus):
    """Issue 20's target for item 3, sideways: the controlled 1.80 m, 80 kg man (Posture.fmu in
    the loop, the stance at sea, the references held to first order over each step, the legs'
    frontal lean bounded by lean.frontal_max) on a slow port ramp of the deck's acceleration
    first has a sole leave FULL at a force ratio within 25 % of Graham's l/h = 0.25 (measured
    0.3033), a sole slipping at once after it (0.3035) with his XcoM still over the soles. With
    the lean unbounded (lean.frontal_max 1) the sole left FULL at 0.2755 and his XcoM with it,
    his legs leaned past 0.35 rad (the loaded hip rolled past 60 deg); with the references held
    to zero order he slipped at 0.2585 before any sole left FULL."""
    from co_sim.tipping import run_tipping
    (result,) = run_tipping(MAN, ["port"], who=("controlled",))
    assert result.sole_ratio == pytest.approx(0.25, rel=0.25), result
    assert result.slip_ratio == pytest.approx(result.sole_ratio, abs=0.005), result
    assert math.isnan(result.xcom_ratio), result


@pytest.mark.slow
def test_the_controlled_man_on_a_slowly_pitching_deck_slides_where_the_slope_is_the_friction_coefficient(fmus):
    """Past the default ramp's end (`max_ratio` 0.7): on a deck pitched slowly bow down (gravity
    alone, the force ratio tan theta) the controlled man keeps both soles FULL, his XcoM inside
    them, until he slides where tan theta = mu_s = 0.6 (the statics of a body at rest on a slope;
    measured 0.6000)."""
    import math

    from co_sim.tipping import run_tipping
    from flier_model.friction import Friction
    (result,) = run_tipping(MAN, ["pitch"], who=("controlled",), max_ratio=0.7)
    assert math.isnan(result.sole_ratio) and math.isnan(result.xcom_ratio), result
    assert result.slip_ratio == pytest.approx(Friction.static, rel=0.01), result


def test_a_person_in_the_stance_at_sea_faces_along_the_decks_x_axis():
    """The controlled person's Human.fmu is placed with initial.yaw = -soles_heading (the first
    sole's heading turned out by the stance), so the soles' mean heading and the torso face the
    deck's x axis, not 7 deg off; placed there on a deck turned by 0.4 rad they face 0.4 rad.
    Oracle: the soles' frames and the torso's x axis from Pinocchio's forward kinematics, the
    headings by atan2 here."""
    import pinocchio as pin

    from flier_model.objects import ContactObject, StillObject
    from flier_model.simulator import place_on_object
    case = mii_case({"minutes": 1.0, "sea_state": 3, "heading_deg": 0.0, "person": MAN})
    model = flier_model_of(case)
    template = tomllib.loads(HUMANOID_TEMPLATE.read_text())
    template["_file"] = str(HUMANOID_TEMPLATE)
    flier = controlled_case(case, template, "Human.fmu")["fmu"][1]["parameters"]
    joints, first_yaw = np.array(flier["initial.q"]), flier["initial.yaw"]
    assert first_yaw == pytest.approx(-math.radians(7.0), abs=0.02)   # the right sole turned out
    for deck_yaw in (0.0, 0.4):
        ground = ContactObject(StillObject(rpy=(0.0, 0.0, deck_yaw)))
        q, _ = place_on_object(model, ground, joints=joints, yaw=first_yaw)
        data = model.pin_model.createData()
        pin.framesForwardKinematics(model.pin_model, data, q)
        mean = np.sum([data.oMf[f].rotation[:, 0] for f in model.sole_frame_ids], axis=0)
        assert math.atan2(mean[1], mean[0]) == pytest.approx(deck_yaw, abs=1e-12)
        torso_x = data.oMi[1].rotation[:, 0]
        assert math.atan2(torso_x[1], torso_x[0]) == pytest.approx(deck_yaw, abs=1e-12)   # a mirror-symmetric body
        for sole in model.sole_frame_ids:   # level soles
            assert data.oMf[sole].rotation[2, 2] == pytest.approx(1.0, abs=1e-12)


@pytest.mark.slow
def test_the_controlled_man_leans_into_a_slow_forward_push_on_full_mirror_image_soles(fmus):
    """The controlled 1.80 m man (the stance at sea, Posture.fmu leaning into the gravito-inertial
    vertical) on the forward ramp of `flier tipping` to a force ratio of 0.12, through the
    master and fmpy. Oracles: a mirror-symmetric body pushed along its plane of symmetry answers
    symmetrically, so the two soles' reactions are mirror images (fx, fz, ty equal; fy, tx, tz
    opposite) to 1e-6 of the weight; its soles stay FULL and stuck well past the statue's
    feet-together tip (0.157), each sole's friction ratio |(fx, fy, tz / rho)| / fz (rho its
    torsional radius, flier_model/friction.py) below the static coefficient."""
    from co_sim import tipping
    case, model = tipping.cases(MAN)["controlled"]

    def drive(t, instances):
        for inst in instances.values():
            for name, value in tipping.deck_signals("forward", t).items():
                if name in inst.variables and inst.variables[name].causality == "input":
                    inst.set(name, value)

    def lost(t, out):   # a sole off FULL or slipping ends the run (what follows is slow and says nothing)
        return any(out[f"flier.{s}_foot.contact"] != 1 or out[f"flier.{s}_foot.slip"] != 0 for s in ("right", "left"))

    stop = tipping._time_of(0.12, tipping.RATE)
    result = run_case(case, stop_time=stop, before_step=drive, stop_when=lost)
    col = {n: i for i, n in enumerate(result.columns)}
    weight = 80.0 * G
    for row in result.rows:
        def side(s, c):
            return row[col[f"flier.{s}_foot.{c}"]]
        for c in ("fx", "fz", "ty"):
            assert side("right", c) == pytest.approx(side("left", c), abs=1e-6 * weight), (row[0], c)
        for c in ("fy", "tx", "tz"):
            assert side("right", c) == pytest.approx(-side("left", c), abs=1e-6 * weight), (row[0], c)
        assert side("right", "contact") == 1 and side("left", "contact") == 1, row[0]
        assert side("right", "slip") == 0 and side("left", "slip") == 0, row[0]
    from flier_model.contact import Character
    from flier_model.friction import Friction, torsional_radius
    sole = model.soles[0]
    rho = torsional_radius(Character.FULL, sole.length, sole.width)
    last = result.rows[-1]
    assert tipping.ratio(last[0])[0] == pytest.approx(0.12, abs=1e-3)
    fx, fy, fz, tz = (last[col[f"flier.right_foot.{c}"]] for c in ("fx", "fy", "fz", "tz"))
    assert math.hypot(fx, fy, tz / rho) / fz < Friction.static


def _assert_both_soles_flat(master_case, tilt, model=None):
    """The flier of a controlled master case (the 1.80 m man unless `model`), placed as Flier.fmu
    places it on a still deck of that tilt: every corner of both soles on the deck (gap 0 to 1e-9 m)."""
    import pinocchio as pin

    from co_sim.mii import load_mii_case
    from co_sim.standing import flier_model_of
    from flier_model.contact import corner_gaps
    from flier_model.dynamics import kinematics
    from flier_model.objects import ContactObject, StillObject
    from flier_model.simulator import place_on_object
    model = model or flier_model_of(load_mii_case(HUMANOID_TEMPLATE.parent / "mii_human_sea_state_5.toml"))
    p = master_case["fmu"][1]["parameters"]
    deck = ContactObject(StillObject(rpy=(*tilt, 0.0)))
    q, v = place_on_object(model, deck, joints=p["initial.q"], yaw=p["initial.yaw"])
    data = model.pin_model.createData()
    pin.framesForwardKinematics(model.pin_model, data, q)
    for fk in kinematics(model, data, q, v):
        assert np.max(np.abs(corner_gaps(fk, deck.motion.at(0.0)))) < 1e-9


@pytest.mark.slow
def test_the_controlled_man_leans_into_a_slow_sideways_push_on_full_stuck_soles_without_torsion(fmus):
    """The controlled 1.80 m man (the stance at sea: legs splayed, feet turned out) on the port ramp
    of `flier tipping` to a force ratio of 0.15, through the master and fmpy. Oracles: Posture.fmu's
    leg references close the chain through the deck at every sample (the two soles' relative pose
    by Pinocchio's forward kinematics of q_ref here equals the nominal posture's to 1e-9 m and rad:
    references linear in the lean miss it at second order, 5 mm and mrad at 0.1, and the hip yaw PD
    joints fight the miss as opposite torsions on the soles); both soles stay FULL and stuck, each
    sole's torsion |tz| / rho (rho its torsional radius, flier_model/friction.py) below 0.4 of its
    normal load and its friction ratio |(fx, fy, tz / rho)| / fz below the static coefficient."""
    import pinocchio as pin

    from co_sim import tipping
    from flier_model.contact import Character
    from flier_model.friction import Friction, torsional_radius
    case, model = tipping.cases(MAN)["controlled"]

    def drive(t, instances):
        for inst in instances.values():
            for name, value in tipping.deck_signals("port", t).items():
                if name in inst.variables and inst.variables[name].causality == "input":
                    inst.set(name, value)

    def lost(t, out):   # a sole off FULL or slipping ends the run (what follows is slow and says nothing)
        return any(out[f"flier.{s}_foot.contact"] != 1 or out[f"flier.{s}_foot.slip"] != 0 for s in ("right", "left"))

    stop = tipping._time_of(0.15, tipping.RATE)
    result = run_case(case, stop_time=stop, before_step=drive, stop_when=lost)
    col = {n: i for i, n in enumerate(result.columns)}
    pm, data = model.pin_model, model.pin_model.createData()

    def soles_apart(joints):   # the left sole in the right sole's frame
        pin.framesForwardKinematics(pm, data, model.neutral_q(joints))
        right, left = (data.oMf[f] for f in model.sole_frame_ids)
        return right.inverse() * left

    (stance,) = [f["parameters"]["q_nominal"] for f in case["fmu"] if f["name"] == "posture"]
    nominal = soles_apart(stance)
    sole = model.soles[0]
    rho = torsional_radius(Character.FULL, sole.length, sole.width)
    for row in result.rows:
        refs = [row[col[f"posture.q_ref[{i}]"]] for i in range(1, model.n + 1)]
        miss = pin.log6(nominal.inverse() * soles_apart(refs)).vector
        assert np.max(np.abs(miss)) < 1e-9, (row[0], miss)
        for s in ("right", "left"):
            assert row[col[f"flier.{s}_foot.contact"]] == 1 and row[col[f"flier.{s}_foot.slip"]] == 0, (row[0], s)
            fx, fy, fz, tz = (row[col[f"flier.{s}_foot.{c}"]] for c in ("fx", "fy", "fz", "tz"))
            assert abs(tz) / rho < 0.4 * fz, (row[0], s, tz, fz)
            assert math.hypot(fx, fy, tz / rho) < Friction.static * fz, (row[0], s)
    assert tipping.ratio(result.rows[-1][0])[0] == pytest.approx(0.15, abs=1e-3)


@pytest.mark.slow
def test_a_fresh_start_on_a_tilted_moving_deck_stands_without_a_start_transient(fmus):
    """The controlled man started at t = 0 of mii_human_sea_state_5.toml's sea (the deck there
    rolled 0.05 rad and pitched 0.04 rad, rolling at 0.04 rad/s), placed as the study places him
    (co_sim/standing.py: aligned with gravity on the tilted deck, posture.aligned_posture), through
    the master and fmpy. Oracles: the placed soles are both flat on the deck (every corner's gap 0
    to 1e-9 m: the alignment is closed exactly); Posture.fmu reads the alignment back, so its first
    references are the placed posture (to 1e-6 rad) and its first reference rates 0 (to 1e-9 rad/s); and the first
    half second has no impact, no slip and both soles FULL. Placed square to the deck instead, the
    alignment's motion at the start rolled the load onto the right sole (358 N to 574 N in 60 ms on
    a still deck) and tipped the left sole at 0.050 s."""
    from co_sim.humans import human_fmu
    from co_sim.mii import load_mii_case
    from co_sim.standing import controlled_case, deck_tilt_at
    case = load_mii_case(HUMANOID_TEMPLATE.parent / "mii_human_sea_state_5.toml")
    template = tomllib.loads(HUMANOID_TEMPLATE.read_text())
    template["_file"] = str(HUMANOID_TEMPLATE)
    template["fmu"][0]["parameters"].update(case.ship_parameters)
    template["step"] = case.step
    tilt = deck_tilt_at(template["fmu"][0]["parameters"], 0.0)
    assert abs(tilt[0]) > 0.03 and abs(tilt[1]) > 0.03   # the deck is tilted: the case tests something
    placed_case = controlled_case(case, template, str(human_fmu(case.human)), tilt)
    _assert_both_soles_flat(placed_case, tilt)
    result = run_case(placed_case, stop_time=0.5)
    col = {n: i for i, n in enumerate(result.columns)}
    first = result.rows[0]
    assert first[col["ship.platform.roll"]] == pytest.approx(tilt[0], abs=1e-3)
    for i in range(1, 19):
        assert first[col[f"posture.q_ref[{i}]"]] == pytest.approx(first[col[f"flier.q[{i}]"]], abs=1e-6), i
        # 1e-11 rad/s measured: the pelvis twist's central difference over converged four-bar solves
        assert first[col[f"posture.dq_ref[{i}]"]] == pytest.approx(0.0, abs=1e-9), i
    for s in ("right", "left"):
        assert first[col[f"flier.{s}_foot.contact"]] == 1
    for row in result.rows:
        assert row[col["flier.impacts"]] == 0, row[0]
        for s in ("right", "left"):
            assert row[col[f"flier.{s}_foot.contact"]] == 1 and row[col[f"flier.{s}_foot.slip"]] == 0, (row[0], s)
    assert result.rows[-1][0] == pytest.approx(0.5)


@pytest.mark.parametrize("start", [0.0, 1.15, 11.65])
def test_a_fresh_start_on_a_deck_rolled_past_the_legs_reach_is_placed_at_the_bounded_lean(fmus, start):
    """The 1.60 m woman of the people sweep started at sea state 6 in beam seas, where the deck is
    rolled -0.30 rad (t = 0), -0.367 rad (t = 1.15 s, the largest roll of the sea's first minute)
    and -0.20 rad (t = 11.65 s), through the master and fmpy. Before, her placement or
    Posture.fmu's initialisation raised past about 0.3 rad (the legs' inverse kinematics from the
    nominal posture wandered, and the splayed legs' four-bar stops closing at 0.38 rad): 4 of the
    sweep's first 5 sea-state-6 runs failed so. Oracles: the legs' frontal lean is bounded by
    lean.frontal_max (0.3 rad: her placed legs at the deck's roll are those at -0.3 to 1e-9 where
    the roll is past it), both placed soles are flat on the deck (1e-9 m), Posture.fmu reads the
    placement back (its first references the placed joints to 1e-6 rad), and 0.2 s run; at -0.20
    rad, within the stance's reach, with both soles FULL throughout (at -0.30 rad and beyond she
    does not stand: a sole goes to a corner in the first step, with or without the bound)."""
    from co_sim.humans import human_fmu
    from co_sim.standing import controlled_case, deck_tilt_at
    from flier_model import posture

    case = mii_case({"minutes": 1.0, "sea_state": 6, "heading_deg": 90.0, "seed": 7,
                     "deck": {"x": 10.0, "y": 3.0, "z": 2.0},
                     "person": {"model": "human", "stature": 1.60, "mass": 55.0, "sex": "female"}})
    template = tomllib.loads(HUMANOID_TEMPLATE.read_text())
    template["_file"] = str(HUMANOID_TEMPLATE)
    template["fmu"][0]["parameters"].update(case.ship_parameters)
    template["step"] = case.step
    tilt = deck_tilt_at(template["fmu"][0]["parameters"], start)
    assert tilt[0] < -0.19
    placed_case = controlled_case(case, template, str(human_fmu(case.human)), tilt)
    parameters = placed_case["fmu"][2]["parameters"]
    bounded = posture.aligned_posture(parameters, max(tilt[0], -0.3), tilt[1])
    if tilt[0] < -0.3:
        legs = slice(2, 14)   # the waist follows the whole roll (the trunk upright), the legs the bounded one
        assert np.max(np.abs(np.subtract(placed_case["fmu"][1]["parameters"]["initial.q"], bounded)[legs])) < 1e-9
    _assert_both_soles_flat(placed_case, tilt, flier_model_of(case))
    result = run_case(placed_case, start_time=start, stop_time=start + 0.2)
    col = {n: i for i, n in enumerate(result.columns)}
    assert result.completed and result.rows[-1][0] == pytest.approx(start + 0.2), result.message
    first = result.rows[0]
    for i in range(1, 19):
        assert first[col[f"posture.q_ref[{i}]"]] == pytest.approx(first[col[f"flier.q[{i}]"]], abs=1e-6), i
    assert all(math.isfinite(x) for row in result.rows for x in row[1:])
    for row in result.rows if tilt[0] > -0.25 else ():
        assert all(row[col[f"flier.{s}_foot.contact"]] == 1 for s in ("right", "left")), row[0]


@pytest.mark.parametrize("args, words", [(["--max-ratio", "1.5"], "--max-ratio 1.5 must be in (0, 1]"),
                                         (["--max-ratio", "0"], "--max-ratio 0.0 must be in (0, 1]"),
                                         (["--rate", "0.5"], "--rate 0.5 must be in (0, 0.2]")])
def test_bad_tipping_options_are_refused_before_any_run(args, words, capsys):
    from co_sim.cli import main

    assert main(["tipping", "--quiet", *args]) == 2
    assert words in capsys.readouterr().err
