"""MIIs: Graham's estimator, the rigid block's exact tipping condition, the simulated block on
ShipDeck, the counter from a flier's outputs, `flier mii`, and sweeps on Dask."""
import csv
import math
import sys

import numpy as np
import pytest

from co_sim.cli import main
from co_sim.mii import Mii, count_from_outputs, mii_case, run_mii, simulate_block
from co_sim.operability import (
    SEA_STATES,
    ShipDeckMotion,
    StandingBlock,
    block_crossings,
    block_ratios,
    deck_motion,
    graham_crossings,
    graham_ratios,
    sea_state,
    ship_deck,
)
from flier_model.objects import rpy_to_matrix


def ship_in(number: int, heading_deg: float, **extra):
    st = sea_state(number)
    return ship_deck({"Hs": st.hs, "Tp": st.tp, "heading": math.radians(heading_deg), "seed": 7, **extra})


def test_sea_state_table_is_the_nato_one_and_shipdeck_defaults_are_sea_state_5():
    # STANAG 4154 / Bales (1983) open-ocean North Atlantic: Hs the middle of each state's range
    assert [(s.hs, s.tp) for s in SEA_STATES.values()] == [(0.88, 7.5), (1.88, 8.8), (3.25, 9.7), (5.0, 12.4)]
    for s in SEA_STATES.values():
        assert s.hs_range[0] < s.hs < s.hs_range[1]
    defaults = ship_deck({})
    assert (defaults.values["Hs"], defaults.values["Tp"]) == (SEA_STATES[5].hs, SEA_STATES[5].tp)
    with pytest.raises(ValueError, match="sea_state must be one of"):
        sea_state(9)


def test_deck_motion_equals_shipdeck_signals_at_every_instant():
    # the vectorised record and the library object motion against ShipDeck's own per-instant
    # evaluation (a second implementation of the same sums); round-off only (1e-12)
    ship = ship_in(5, 45.0, **{"deck.x": -20.0, "deck.y": -4.0, "deck.z": 6.0})
    times = np.array([0.0, 3.3, 17.9, 123.4])
    m = deck_motion(ship, times)
    motion = ShipDeckMotion(ship)
    for i, t in enumerate(times):
        s = ship.signals(t)
        R = rpy_to_matrix(s["platform.roll"], s["platform.pitch"], s["platform.yaw"])
        world = {k: np.array([s[f"platform.{k}{a}"] for a in ("x", "y", "z")]) for k in ("a", "w", "alpha", "v")}
        world["p"] = np.array([s["platform.x"], s["platform.y"], s["platform.z"]])
        for got, want in ((m.a[i], R.T @ world["a"]), (m.w[i], R.T @ world["w"]), (m.alpha[i], R.T @ world["alpha"])):
            assert np.max(np.abs(got - want)) < 1e-12
        kin = motion.at(t)
        for name, got in (("p", kin.p), ("v", kin.v), ("w", kin.w), ("a", kin.a), ("alpha", kin.alpha)):
            assert np.max(np.abs(got - world[name])) < 1e-12, name
        assert np.max(np.abs(kin.R - R)) < 1e-15


def test_exact_block_criterion_linearises_to_grahams_estimator_for_a_slender_block():
    # For l << h and vanishing motion the block's exact ratio -cop/h must equal Graham's
    # LFE/VFE to first order: scaling the sea down by 10 scales the ratios by 10 and their
    # difference (the neglected sin/cos, centripetal and gyroscopic terms, all second order)
    # by 100, so the relative difference must drop 10-fold (asserted > 8-fold: the two
    # scales' remainders differ by higher orders). A wrong inertia term (h/2 instead of h/3,
    # or the deck point instead of the mass centre) is first order and would not drop at all.
    slender = StandingBlock(half_width=1e-6, half_length=1e-6)
    t = np.arange(0.0, 120.0, 0.05)
    for heading in (30.0, 60.0):  # both axes at once
        rel = []
        for hs in (1e-2, 1e-3):
            ship = ship_deck({"Hs": hs, "Tp": 9.7, "heading": math.radians(heading), "seed": 3})
            g, e = graham_ratios(ship, t), block_ratios(ship, t, slender)
            rel.append([np.max(np.abs(e[a] - g[a])) / np.max(np.abs(g[a])) for a in ("lateral", "longitudinal")])
        ratio = np.array(rel[0]) / np.array(rel[1])
        assert np.all(ratio > 8.0), ratio
        # and the block's own l^2/(3h) phi'' term is first order: with Graham's l/h = 0.25 the
        # difference does not drop with the sea, it stays at (l^2/3h) phi''/VFE
        person = StandingBlock()
        ship = ship_deck({"Hs": 1e-3, "Tp": 9.7, "heading": math.radians(heading), "seed": 3})
        m = deck_motion(ship, t)
        d = block_ratios(ship, t, person)["lateral"] - graham_ratios(ship, t)["lateral"]
        extra = -(person.half_width ** 2 / (3 * person.height)) * m.roll_acc / 9.81
        assert np.max(np.abs(d - extra)) < 1e-3 * np.max(np.abs(extra))


@pytest.mark.slow
@pytest.mark.parametrize("sea, heading, seconds", [(6, 90.0, 110.0), (5, 0.0, 80.0)])
def test_simulated_block_tips_where_its_exact_condition_crosses_and_near_grahams(sea, heading, seconds):
    # The stiff block (library, no-slip sole, no controller) on the exact deck motion: every
    # simulated tipping onset (FULL -> EDGE/CORNER) is a crossing of the exact CoP condition,
    # and every crossing while the block stood in full contact is a simulated onset. Tolerance
    # 1e-6 s: the onset is the root of the simulator's CoP margin on the dense output at rtol
    # 1e-8 (measured 1e-9 s apart; rtol 1e-10 moves it by 1e-9 s), and the exact crossing is
    # refined to 1e-12 s; a wrong inertia or gravity term in either moves it by milliseconds.
    ship = ship_in(sea, heading)
    block = StandingBlock()
    run = simulate_block(ship, block, seconds, progress=False)
    tips = [m for m in run.miis if m.kind == "tip"]
    exact = block_crossings(ship, seconds, block)
    assert len(tips) >= 2, "the case must tip (choose a rougher sea)"
    for tip in tips:
        nearest = min(exact, key=lambda c: abs(c.t - tip.t))
        assert abs(nearest.t - tip.t) < 1e-6, (tip, nearest)
        assert nearest.side == tip.where
    # standing intervals: from each (re)stand to the next tip
    standing = [(s, min([m.t for m in tips if m.t >= s] + [seconds])) for s in run.stands]
    expected = [c for c in exact if any(a <= c.t <= b + 1e-6 for a, b in standing)]
    assert len(expected) == len(tips)
    # Graham's crossings: each exact one has Graham's within the time the estimator's error
    # takes to cross: |rho_exact - rho_G| / |d rho_G / dt| at the crossing (first order), x2
    # for the curvature over that shift; or none, where Graham's ratio peaks short of l/h by
    # less than that error (a grazing wave one criterion counts and the other does not).
    graham = graham_crossings(ship, seconds)
    h = 1e-4
    for c in exact:
        axis = "lateral" if c.side in ("port", "starboard") else "longitudinal"
        e_ = block_ratios(ship, np.array([c.t]), block)[axis][0]
        g_ = graham_ratios(ship, np.array([c.t - h, c.t, c.t + h]))[axis]
        error, slope = abs(e_ - g_[1]), abs(g_[2] - g_[0]) / (2 * h)
        near = [x for x in graham if x.side == c.side and abs(x.t - c.t) < 1.0]
        if near:
            assert abs(near[0].t - c.t) <= 2 * error / slope + 1e-9, (c, near[0], error, slope)
        else:
            window = np.arange(c.t - 1.0, c.t + 1.0, 1e-3)
            peak = np.max(np.abs(graham_ratios(ship, window)[axis]))
            assert peak > block.thresholds[axis] - 2 * error


def test_counter_from_outputs_tips_slides_and_stops_at_the_fall():
    cols = ["t", "f.right_foot.contact", "f.right_foot.slip", "f.left_foot.contact", "f.left_foot.slip",
            "f.fallen", "f.event.time"]
    nan = float("nan")
    rows = [[0.0, 1, 0, 1, 0, 0, nan],
            [0.1, 2, 0, 1, 0, 0, 0.0537],   # right sole onto an edge inside the step: tip at 0.0537
            [0.2, 2, 0, 2, 0, 0, 0.15],     # still tipped: no new MII
            [0.3, 1, 0, 1, 0, 0, 0.25],     # both flat again
            [0.4, 1, 1, 1, 0, 0, 0.25],     # a slide (no event time inside the step: at the sample)
            [0.5, 3, 1, 1, 1, 0, 0.47],     # a tip while sliding; no new slide
            [0.6, 0, 0, 2, 0, 1, 0.58],     # fallen: counting stops here
            [0.7, 1, 0, 1, 0, 1, 0.65]]
    run = count_from_outputs(cols, rows, prefix="f.")
    assert run.miis == [Mii(0.0537, "tip", "right_foot EDGE"), Mii(0.4, "slide", "right_foot"),
                        Mii(0.47, "tip", "right_foot CORNER"), Mii(0.6, "fall", "body")]
    assert run.observed == pytest.approx(0.6) and "fell at t = 0.60 s" in run.note
    assert run.rate("tip") == pytest.approx(2 / 0.6 * 60)
    with pytest.raises(ValueError, match="no f.left_foot.slip"):
        count_from_outputs(cols[:4], [r[:4] for r in rows], prefix="f.")


@pytest.mark.slow
def test_flier_mii_cli_writes_table_and_plot_and_refuses_bad_cases(tmp_path, capsys):
    case = tmp_path / "c.toml"
    case.write_text('minutes = 0.75\nsea_state = 6\nheading_deg = 90.0\nseed = 7\n[deck]\nx = 10.0\ny = 3.0\n'
                    'z = 2.0\n[person]\nmodel = "block"\n')
    assert main(["mii", str(case), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "simulated tipping MIIs" in out and "Graham tipping MIIs" in out
    with open(tmp_path / "out" / "mii.csv") as fh:
        table = list(csv.DictReader(fh))
    sources = {r["source"] for r in table}
    assert {"simulated block", "graham", "exact block criterion"} <= sources
    graham = [r for r in table if r["source"] == "graham"]
    ship = ship_in(6, 90.0)
    assert len(graham) == len(graham_crossings(ship, 45.0)) > 0
    assert (tmp_path / "out" / "mii.png").stat().st_size > 10000
    for text, message in (('minutes = 1\nheading_deg = 0\n', "give sea_state"),
                          ('minutes = 1\nsea_state = 9\nheading_deg = 0\n', "sea_state must be one of"),
                          ('minutes = 1\nsea_state = 5\nheading_deg = 0\nspeed = 3\n', "unknown key 'speed'"),
                          ('minutes = 1\nsea_state = 5\nheading_deg = 0\n[ship]\n"roll.period" = -1\n',
                           "roll.period = -1 was refused"),
                          ('minutes = 1\nsea_state = 5\nheading_deg = nan\n', "must be finite"),
                          ('minutes = 1\nsea_state = 5\nheading_deg = 0\n[person]\nmodel = "robot"\n',
                           "choose one of block, humanoid"),
                          ('minutes = [1\n', "not valid TOML")):
        case.write_text(text)
        assert main(["mii", str(case), "--quiet"]) == 2
        assert message in capsys.readouterr().err


@pytest.mark.slow
def test_dask_workers_run_the_projects_modules_after_an_fmu_was_loaded_here(tmp_path, monkeypatch):
    """A host that loaded one of the FMUs in-process has the FMU's resource folder (copies of
    the project's packages) first on sys.path, and spawned workers inherit it: the sweep's
    workers must still import the project's co_sim (planted: a resource folder whose co_sim's
    run_point says where it came from)."""
    from co_sim import sweep
    fake = tmp_path / "resources"
    (fake / "co_sim").mkdir(parents=True)
    (fake / "slavemodule.txt").write_text("Fake\n")  # what marks an FMU's resource folder
    (fake / "co_sim" / "__init__.py").write_text("")
    (fake / "co_sim" / "sweep.py").write_text(
        'def run_point(point, sweep):\n    return {"status": "failed", "error": "co_sim from an FMU\'s resources"}\n')
    monkeypatch.syspath_prepend(str(fake))
    spec = sweep.check_sweep({"minutes": 0.05, "sea_states": [6], "headings_deg": [90.0], "seeds": [7],
                              "persons": ["block"], "workers": 1})
    (row,) = sweep.run_sweep(spec, progress=False)
    assert row["status"] == "ok", row.get("error")
    assert sys.path[0] == str(fake)  # this process's path as it was


@pytest.mark.slow
def test_sweep_on_dask_equals_serial_and_reports_a_failed_run(tmp_path, monkeypatch):
    from co_sim import mii, sweep
    spec = sweep.check_sweep({"minutes": 0.1, "sea_states": [6], "headings_deg": [60.0, 90.0], "seeds": [7],
                              "persons": ["block"], "workers": 2})
    on_dask = sweep.run_sweep(spec, progress=False)
    serial = sweep.run_sweep(spec, progress=False, serial=True)
    keys = ["simulated_tips_per_min", "graham_per_min", "exact_block_per_min", "status"]
    assert [[r[k] for k in keys] for r in on_dask] == [[r[k] for k in keys] for r in serial]
    assert [r["heading_deg"] for r in on_dask] == [60.0, 90.0]
    assert serial[1]["simulated_tips_per_min"] > 0  # beam seas tip the block at 5.55 s: a count to compare
    assert [r["simulated_xcom_per_min"] for r in serial] == ["", ""]  # no Posture.fmu measures it: not 0
    # the same on a running scheduler given by its address (here a cluster started apart)
    from dask.distributed import LocalCluster
    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=":0") as cluster:
        remote = sweep.run_sweep({**spec, "scheduler": cluster.scheduler_address}, progress=False)
    assert [[r[k] for k in keys] for r in remote] == [[r[k] for k in keys] for r in serial]
    # a run that fails is a row with its parameters and the error; the others go on
    real = mii.run_mii

    def failing(case, **kw):
        if abs(case.ship_parameters["heading"] - math.radians(60.0)) < 1e-12:
            raise RuntimeError("planted failure")
        return real(case, **kw)

    monkeypatch.setattr(mii, "run_mii", failing)
    rows = sweep.run_sweep(spec, progress=False, serial=True)
    assert rows[0]["status"] == "failed" and "planted failure" in rows[0]["error"] and rows[0]["heading_deg"] == 60.0
    assert rows[1]["status"] == "ok"
    paths = sweep.write_sweep(rows, tmp_path)
    with open(paths["table"]) as fh:
        table = list(csv.DictReader(fh))
    assert [r["status"] for r in table] == ["failed", "ok"]
    assert paths["plot"].stat().st_size > 10000
    with pytest.raises(ValueError, match="sea_state must be one of"):
        sweep.check_sweep({"sea_states": [2]})


@pytest.mark.slow
def test_humanoid_case_runs_the_fmus_on_the_case_sea_and_counts_their_contact_events(fmus):
    # 3 s of the humanoid (Flier.fmu + ShipDeck.fmu through the master, about 45 s of wall):
    # the ship FMU moves as the case's sea state, heading, seed and deck point say (its roll
    # against ShipDeckMotion of those parameters: 1e-12 rad, the same sums), and the counted
    # tipping onsets are the master's own contact-change events where full support was lost
    case = mii_case({"minutes": 0.05, "sea_state": 5, "heading_deg": 45.0, "seed": 7,
                     "deck": {"x": 10.0, "y": 3.0, "z": 2.0},
                     "person": {"model": "humanoid", "fmu": str(fmus["Flier"]), "controller": "none"}})
    run = run_mii(case, progress=False).simulated
    result = run.cosim
    col = {name: i for i, name in enumerate(result.columns)}
    motion = ShipDeckMotion(ship_in(5, 45.0, **{"deck.x": 10.0, "deck.y": 3.0, "deck.z": 2.0}))
    for row in result.rows[::50]:
        kin = motion.at(row[0])
        assert abs(row[col["ship.platform.z"]] - kin.p[2]) < 1e-12
        assert np.max(np.abs(rpy_to_matrix(row[col["ship.platform.roll"]], row[col["ship.platform.pitch"]], 0.0)
                             - kin.R)) < 1e-12
    contact = {name: 1 for name in ("flier.right_foot.contact", "flier.left_foot.contact")}
    lost = []
    for t, name, old, new in result.events:
        if name in contact:
            was_full = all(v == 1 for v in contact.values())
            contact[name] = new
            if was_full and new != 1:
                lost.append(t)
    tips = [m.t for m in run.miis if m.kind == "tip"]
    assert tips == lost and len(tips) >= 1
    assert run.observed == pytest.approx(3.0)


def test_an_interrupted_sweep_keeps_the_rows_it_finished(tmp_path, monkeypatch):
    """`flier sweep` writes each row as it finishes (sweep.partial.csv): interrupted at its
    second run (planted), the first run's row is on disk; a whole sweep leaves only its table."""
    from co_sim import mii
    from co_sim.cli import main

    spec = tmp_path / "two.toml"
    spec.write_text('minutes = 0.05\nsea_states = [6]\nheadings_deg = [0.0, 90.0]\nseeds = [7]\npersons = ["block"]\n')
    out = tmp_path / "out"
    real, calls = mii.run_mii, []

    def interrupted(case, **kw):
        calls.append(case)
        if len(calls) == 2:
            raise KeyboardInterrupt  # what a user's Ctrl-C or a killed run leaves
        return real(case, **kw)

    monkeypatch.setattr(mii, "run_mii", interrupted)
    with pytest.raises(KeyboardInterrupt):
        main(["sweep", str(spec), "--serial", "--out", str(out), "--quiet"])
    with open(out / "sweep.partial.csv", newline="") as fh:
        kept = list(csv.DictReader(fh))
    assert [(r["heading_deg"], r["status"]) for r in kept] == [("0", "ok")]
    monkeypatch.setattr(mii, "run_mii", real)
    assert main(["sweep", str(spec), "--serial", "--out", str(out), "--quiet"]) == 0
    assert (out / "sweep.csv").is_file() and not (out / "sweep.partial.csv").exists()


def test_miis_within_the_episode_gap_of_the_one_before_are_one_episode():
    """MiiRun.episodes: an MII more than EPISODE_GAP (2 s) after the one before starts an episode,
    whatever the kinds (a wave's tip, slide and XcoM onset are one), in time order; the rate is
    per minute observed."""
    from co_sim.mii import EPISODE_GAP, Mii, MiiRun

    assert EPISODE_GAP == 2.0
    times = [(5.0, "xcom"), (1.0, "tip"), (1.5, "slide"), (3.6, "tip"), (20.0, "fall"), (22.0, "tip")]
    run = MiiRun([Mii(t, kind, "") for t, kind in times], observed=30.0, duration=30.0)
    assert [[m.t for m in e] for e in run.episodes()] == [[1.0, 1.5], [3.6, 5.0], [20.0, 22.0]]
    assert run.episode_rate() == pytest.approx(6.0)
    assert len(run.episodes(gap=0.1)) == 6 and MiiRun([], 60.0, 60.0).episodes() == []


def test_a_sweep_row_names_the_numerics_its_person_ran_at():
    """A run's count depends on the FMU's numerics (docs/operability-people.md), so a sweep's row
    names them (the case's, else the FMU's defaults) and they are part of the run's point: a sweep
    resumed at other numerics runs its points again. The block has none (blank)."""
    from co_sim.sweep import check_sweep, grid, parameter_columns, point_key
    from flier_model.cosim import DEFAULT_PLATFORM_HOLD
    from flier_model.simulator import Settings

    man = {"model": "human", "stature": 1.8, "mass": 80.0, "sex": "male"}
    sweep = check_sweep({"persons": [{**man, "tolerance": 1e-6, "platform_hold": 3}, man, "block"],
                         "headings_deg": [0.0]})
    rows = [parameter_columns(point, sweep) for point in grid(sweep)]
    numerics = [(r["person.tolerance"], r["person.integrator"], r["person.platform_hold"]) for r in rows]
    assert numerics == [(1e-6, "dop853", 3), (Settings.rtol, Settings.integrator, DEFAULT_PLATFORM_HOLD), ("", "", "")]
    assert point_key(rows[0]) != point_key(rows[1])


def test_a_resumed_sweep_runs_only_what_is_missing(tmp_path, monkeypatch):
    """`flier sweep --resume`: interrupted at its second run (planted), the sweep resumed runs the
    second and third points only, keeps the first's row as it was written, and its table equals
    the table of the whole sweep run at once (the counts and parameters; not the walls)."""
    from co_sim import mii
    from co_sim.cli import main

    spec = tmp_path / "three.toml"
    spec.write_text('minutes = 0.05\nsea_states = [6]\nheadings_deg = [0.0, 45.0, 90.0]\nseeds = [7]\n'
                    'persons = ["block"]\n')
    real, calls = mii.run_mii, []

    def counted(case, **kw):
        calls.append(round(math.degrees(case.ship_parameters["heading"]), 9))
        if counted.interrupt and len(calls) == 2:
            raise KeyboardInterrupt  # what a user's Ctrl-C or a killed run leaves
        return real(case, **kw)
    counted.interrupt = True

    monkeypatch.setattr(mii, "run_mii", counted)
    out = tmp_path / "parts"
    with pytest.raises(KeyboardInterrupt):
        main(["sweep", str(spec), "--serial", "--out", str(out), "--quiet"])
    counted.interrupt, calls[:] = False, []
    assert main(["sweep", str(spec), "--serial", "--out", str(out), "--quiet", "--resume"]) == 0
    assert calls == [45.0, 90.0]
    assert main(["sweep", str(spec), "--serial", "--out", str(tmp_path / "whole"), "--quiet"]) == 0

    def table(folder):
        with open(folder / "sweep.csv", newline="") as fh:
            return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(fh)]
    assert table(out) == table(tmp_path / "whole")
    assert [r["heading_deg"] for r in table(out)] == ["0", "45", "90"]
