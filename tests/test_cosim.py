"""Platforms, the master and its cases, URDF FMUs and URDF export."""
import csv
import math
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from fmpy.validation import validate_fmu
from test_fmu import Slave

from co_sim.master import CaseError, load_case, run_case
from flier_model.models import example_robot_data_file, paper_humanoid
from flier_model.platforms import Boat, PlatformMotion, ShipDeck, jonswap

CASES = ("paper_drop", "heave", "ship_sea_state_5", "boat_two_way")


def _derivative_check(core_factory, params, t_values, tol):
    """Platform velocities and accelerations are the time derivatives of pose and velocity."""
    core = core_factory()
    for k, v in params.items():
        assert core.set(k, v)
    assert core.initialize(0.0) == []
    h = 1e-5
    for t in t_values:
        s0, sp, sm = core.signals(t), core.signals(t + h), core.signals(t - h)
        for a, da in zip(("x", "y", "z", "vx", "vy", "vz", "wx", "wy", "wz"),
                         ("vx", "vy", "vz", "ax", "ay", "az", "alphax", "alphay", "alphaz")):
            fd = (sp[f"platform.{a}"] - sm[f"platform.{a}"]) / (2 * h)
            assert fd == pytest.approx(s0[f"platform.{da}"], abs=tol), (t, a)
        # angular velocity from the rotation matrices
        from flier_model.objects import rpy_to_matrix

        def rotation(s):
            return rpy_to_matrix(s["platform.roll"], s["platform.pitch"], s["platform.yaw"])

        W = (rotation(sp) - rotation(sm)) / (2 * h) @ rotation(s0).T
        assert np.allclose([W[2, 1], W[0, 2], W[1, 0]], [s0["platform.wx"], s0["platform.wy"], s0["platform.wz"]],
                           atol=tol)


def test_platform_motion_signals_are_consistent():
    params = {"z.amplitude": 0.05, "z.period": 2.0, "x.ramp": 0.3, "roll.amplitude": 0.1, "roll.period": 3.0,
              "pitch.amplitude": 0.05, "pitch.period": 5.0, "pitch.phase": 0.4, "yaw.ramp": 0.02}
    _derivative_check(PlatformMotion, params, [0.3, 1.7, 4.2], 1e-6)


def test_ship_deck_signals_are_consistent_and_the_spectrum_has_its_hs():
    _derivative_check(ShipDeck, {"seed": 3}, [0.5, 12.0, 40.0], 1e-5)
    omega = np.linspace(0.05, 10.0, 200000)
    m0 = np.trapezoid(jonswap(omega, 3.25, 9.7, 3.3), omega)
    assert 4 * math.sqrt(m0) == pytest.approx(3.25, rel=0.01)  # Hs = 4 sqrt(m0)
    deck = ShipDeck()
    deck.set("components", 400)
    assert deck.initialize(0.0) == []
    t = np.arange(0.0, 3000.0, 0.5)
    eta = np.array([deck.elevation(x) for x in t])
    assert 4 * eta.std() == pytest.approx(3.25, rel=0.1)


@pytest.mark.slow
def test_boat_settles_under_a_constant_push_where_the_spring_says():
    boat = Boat()
    assert boat.initialize(0.0) == []
    boat.set("wrench.fz", -700.0)
    for k in range(3000):
        assert boat.step(k * 0.001, 0.001) == []
    assert boat.get("platform.z") == pytest.approx(-700.0 / 40000.0, rel=1e-6)
    assert abs(boat.get("platform.az")) < 1e-6


def test_platform_parameters_are_checked():
    deck = ShipDeck()
    assert not deck.set("Hs", -1.0) and "outside its range (allowed: >= 0 m)" in deck.problems["Hs"]
    assert not deck.set("Tp", 0.0) and "Tp" in deck.problems
    assert deck.initialize(0.0) != []
    assert not PlatformMotion().set("z.period", float("nan"))


def test_platform_fmus_through_fmpy(fmus):
    for name in ("PlatformMotion", "ShipDeck", "Boat"):
        s = Slave(fmus[name]).init()
        for _ in range(10):
            s.step(0.01)
        assert all(math.isfinite(s.get(f"platform.{a}")) for a in ("z", "vz", "az", "roll", "wx"))
        state = s.fmu.getFMUstate()
        s.step(0.01)
        after = s.get("platform.z")
        s.fmu.setFMUstate(state)
        s.t -= 0.01
        s.step(0.01)
        assert s.get("platform.z") == after
        s.close()


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES)
def test_each_case_runs_through_the_master(fmus, case, tmp_path):
    result = run_case(f"co_sim/cases/{case}.toml", stop_time=0.25, out_dir=tmp_path, progress=False)
    assert result.completed, result.message
    with open(result.paths["results"]) as fh:
        rows = list(csv.DictReader(fh))
    step = load_case(f"co_sim/cases/{case}.toml")["step"]
    assert len(rows) == round(0.25 / step) + 1 and "flier.zmp.x" in rows[0] and "flier.right_foot.contact" in rows[0]
    assert result.paths["events"].is_file()
    if case == "paper_drop":
        touch = [e for e in result.events if e[1] == "flier.right_foot.contact" and e[3] == 1]
        assert touch and abs(touch[0][0] - math.sqrt(2 * 0.1034 / 9.81)) < 1e-9
    if case == "heave":
        z = np.array([float(r["deck.platform.z"]) for r in rows])
        fz = np.array([float(r["flier.right_foot.fz"]) + float(r["flier.left_foot.fz"]) for r in rows])
        assert np.ptp(z) > 0.01 and np.all(fz > 0)


@pytest.mark.slow
def test_two_way_boat_sinks_under_the_fliers_weight(fmus, tmp_path):
    result = run_case("co_sim/cases/boat_two_way.toml", stop_time=2.0, out_dir=tmp_path, progress=False)
    assert result.completed, result.message
    col = result.columns.index("boat.platform.z")
    z_end = result.rows[-1][col]
    weight = paper_humanoid().total_mass * 9.81
    assert z_end == pytest.approx(-weight / 40000.0, rel=0.05)
    push = result.rows[-1][result.columns.index("flier.platform_wrench.fz")]
    assert push == pytest.approx(-weight, rel=0.05)


def test_bad_case_files_are_refused_with_a_reason(tmp_path):
    with pytest.raises(CaseError, match="does not exist"):
        load_case(tmp_path / "none.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("stop_time = 1\n")
    with pytest.raises(CaseError, match="missing 'step'"):
        load_case(bad)
    bad.write_text('stop_time = 1\nstep = 0.01\n[[fmu]]\nname = "a"\npath = "build/Nope.fmu"\n')
    with pytest.raises(CaseError, match="build it with `flier build`"):
        run_case(bad, progress=False)
    proc = subprocess.run([sys.executable, "-m", "co_sim.cli", "cosim", str(bad)], capture_output=True, text=True)
    assert proc.returncode == 2 and "does not exist" in proc.stderr


@pytest.mark.slow
def test_urdf_fmu_builds_validates_and_stands(tmp_path):
    urdf = example_robot_data_file("talos_data/robots/talos_reduced.urdf")
    proc = subprocess.run([sys.executable, "-m", "co_sim.cli", "build", "--urdf", str(urdf), "--dest", str(tmp_path),
                           "--sole", "right_foot:right_sole_link:0.21:0.138",
                           "--sole", "left_foot:left_sole_link:0.21:0.138"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    path = tmp_path / "TalosReduced.fmu"
    assert validate_fmu(str(path)) == []
    s = Slave(path).init(**{f"k[{j}]": 2000.0 for j in range(1, 33)}, **{f"b[{j}]": 50.0 for j in range(1, 33)})
    for _ in range(20):
        s.step(0.005)
    assert s.get("right_foot.contact") == 1 and s.get("left_foot.contact") == 1
    assert abs(s.get("zmp.x") - s.get("cop.x")) < 1e-9
    s.close()


def test_export_urdf_round_trip(tmp_path):
    out = tmp_path / "h.urdf"
    proc = subprocess.run([sys.executable, "-m", "co_sim.cli", "export-urdf", "paper_humanoid", str(out)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    pm = pin.buildModelFromUrdf(str(out), pin.JointModelFreeFlyer())
    ours = paper_humanoid().pin_model
    assert pm.nv == ours.nv and sum(i.mass for i in pm.inertias) == pytest.approx(70.53)
    # same inertia matrix in the reference posture, after matching joints by name
    q = pin.neutral(pm)
    H = pin.crba(pm, pm.createData(), q)
    H0 = pin.crba(ours, ours.createData(), pin.neutral(ours))
    assert np.allclose(np.triu(H)[:6, :6], np.triu(H0)[:6, :6], atol=1e-9)


@pytest.mark.slow
def test_the_slippery_rolling_deck_case_shows_a_sole_sliding(fmus, tmp_path):
    """rolling_deck_slippery.toml (roll 0.25 rad / 8 s, mu 0.2 / 0.15) through the master: the body
    tips onto its soles' edges and a sole slides (its `slip` output goes to 1 with a slip speed),
    never through the deck (no sole corner, no sphere deeper than the soft penetration scale)."""
    result = run_case("co_sim/cases/rolling_deck_slippery.toml", stop_time=0.6, out_dir=tmp_path, progress=False)
    assert result.completed, result.message
    col = {name: k for k, name in enumerate(result.columns)}
    slipping = [r for r in result.rows if r[col["flier.left_foot.slip"]] == 1 or r[col["flier.right_foot.slip"]] == 1]
    assert slipping, "no sole slid"
    speeds = [max(r[col["flier.left_foot.slip_speed"]], r[col["flier.right_foot.slip_speed"]]) for r in slipping]
    assert max(speeds) > 1e-3
    edges = [r for r in result.rows if 2 in (r[col["flier.left_foot.contact"]], r[col["flier.right_foot.contact"]])]
    assert edges and edges[0][0] < slipping[0][0]  # it tipped onto an edge first
    assert max(r[col["flier.soft.penetration"]] for r in result.rows) < 0.0038


def test_event_rows_take_the_exact_time_only_from_within_the_step():
    """A contact change with an event inside the step is logged at the event's exact time; one
    without (a compliant sole's contact follows the corners its spheres touch, and the FMU's
    event.time is the last rigid event's, long past) at the step's end, never at a stale time."""
    from co_sim.master import _event_rows

    columns = ["t", "f.right_foot.contact", "f.event.time", "f.impacts", "f.impact.time"]
    exact = _event_rows(columns, [1.00, 1, 0.5, 0, math.nan], [1.01, 2, 1.0042, 0, math.nan])
    assert exact == [(1.0042, "f.right_foot.contact", 1, 2)]
    stale = _event_rows(columns, [7.00, 2, 5.37, 0, math.nan], [7.01, 3, 5.37, 0, math.nan])
    assert stale == [(7.01, "f.right_foot.contact", 2, 3)]
    first = _event_rows(columns, None, [0.0, 1, math.nan, 0, math.nan])
    assert [r[0] for r in first] == [0.0, 0.0]
