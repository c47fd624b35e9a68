"""People in the operability study: a humanoid MII run ends at the fall, a person given by
stature, mass and sex (Human.fmu built once and cached) in `flier mii`, and people as a sweep
dimension of `flier sweep` (issue 11)."""
import csv
import json
import zipfile
from pathlib import Path

import pytest

from co_sim import humans
from co_sim.cli import main
from co_sim.mii import load_mii_case, simulate_humanoid
from flier_model.spatial import GRAVITY

DECK = '[deck]\nx = 10.0\ny = 3.0\nz = 2.0\n'


def read_csv(path: Path) -> list[dict]:
    with open(path) as fh:
        return list(csv.DictReader(fh))


def simulated(mii_csv: Path) -> list[tuple]:
    return [(float(r["t"]), r["kind"], r["where"]) for r in read_csv(mii_csv) if r["source"].startswith("simulated")]


def lost_full_support(events_csv: Path, flier: str = "flier") -> list[float]:
    """The times both soles were FULL (1) and one left it, from the master's event table (its own
    record of the contact changes, at the FMU's exact event times): the tipping onsets."""
    contact = {f"{flier}.right_foot.contact": 1, f"{flier}.left_foot.contact": 1}
    lost = []
    for e in read_csv(events_csv):
        if e["signal"] in contact and e["before"] != "":
            was_full = all(v == 1 for v in contact.values())
            contact[e["signal"]] = int(e["after"])
            if was_full and int(e["after"]) != 1:
                lost.append(float(e["t"]))
    return lost


@pytest.fixture
def fresh_humans(tmp_path, monkeypatch):
    """An empty Human.fmu cache, and a count of the builds into it."""
    from fmu_src import build
    builds = []
    real = build.build_human

    def counting(*args, **kw):
        builds.append(args[:3])
        return real(*args, **kw)

    monkeypatch.setattr(humans, "HUMANS", tmp_path / "humans")
    monkeypatch.setattr(build, "build_human", counting)
    return builds


@pytest.mark.slow
def test_humanoid_mii_run_stops_at_the_fall_with_the_counts_of_the_full_run(fmus, tmp_path, capsys):
    """Sea state 6, beam seas: the humanoid (Flier.fmu) falls at 1.00 s. `flier mii` stops the
    co-simulation at that sample and says so; run on to 1.01 s without the stop it counts the
    same MIIs (the count ends at the fall either way) from the same outputs (the first 1.00 s of
    both runs are the same steps of the same FMUs: equal to results.csv's 12 digits). 45 to 60 s
    of wall: 17 s for the first 1.00 s, twice, then one more 10 ms step of the body hitting the
    deck, the slow part the stop saves (measured: 1.00 to 1.02 s take 25 s of wall)."""
    case = tmp_path / "fall.toml"
    case.write_text(f'minutes = {1.01 / 60!r}\nsea_state = 6\nheading_deg = 90.0\nseed = 7\n{DECK}'
                    f'[person]\nmodel = "humanoid"\nfmu = "{fmus["Flier"]}"\ncontroller = "none"\n')
    assert main(["mii", str(case), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "fell at t = 1.00 s" in printed and "the simulation stopped there (1.00 of 1.01 s)" in printed
    results = read_csv(tmp_path / "out" / "results.csv")
    assert float(results[-1]["t"]) == pytest.approx(1.0, abs=1e-12)        # the stop's sample is the last
    assert [int(r["flier.fallen"]) for r in results][-2:] == [0, 1]         # ... and the first with fallen = 1
    stopped = simulated(tmp_path / "out" / "mii.csv")
    assert stopped[-1][1:] == ("fall", "body")

    full = simulate_humanoid(load_mii_case(case), progress=False, stop_at_fall=False)
    assert full.stopped_at is None and full.cosim.rows[-1][0] == pytest.approx(1.01, abs=1e-12)
    assert len(full.cosim.rows) == len(results) + 1                         # it went on, a step of 10 ms
    assert len(full.miis) == len(stopped) >= 3                              # a tip and slides before the fall
    for m, (t, kind, where) in zip(full.miis, stopped):
        assert (m.kind, m.where) == (kind, where) and abs(m.t - t) < 1e-9   # mii.csv's 9 decimals
    assert full.observed == pytest.approx(1.0, abs=1e-12)
    for row, written in zip(full.cosim.rows, results):                      # the same run up to the stop
        for name, x in zip(full.cosim.columns, row):
            assert float(written[name]) == pytest.approx(x, rel=1e-11, abs=1e-12, nan_ok=True), (row[0], name)


@pytest.mark.slow
def test_flier_mii_runs_a_human_built_once_for_its_stature_mass_and_sex(fmus, fresh_humans, tmp_path, capsys):
    """A 1.60 m, 55 kg woman, 2 s of sea state 5 in beam seas through `flier mii` (about 5 s of
    wall with the build): Human.fmu is built for her into the cache and reused by the next run;
    the tipping MIIs are the master's own events where full support was lost, and the FMU's
    body mass is hers (energy.potential / (g com.z): exact to round-off, 1e-9)."""
    case = tmp_path / "her.toml"
    case.write_text(f'minutes = {2 / 60!r}\nsea_state = 5\nheading_deg = 90.0\nseed = 7\n{DECK}'
                    '[person]\nmodel = "human"\nstature = 1.60\nmass = 55\nsex = "female"\ncontroller = "none"\n')
    out = tmp_path / "out"
    assert main(["mii", str(case), "--out", str(out), "--quiet"]) == 0
    assert "person human female 1.6 m 55 kg" in capsys.readouterr().out
    assert fresh_humans == [(1.6, 55.0, "female")]
    fmu = humans.HUMANS / "female-1.6m-55.0kg" / "Human.fmu"
    with zipfile.ZipFile(fmu) as z:
        spec = json.loads(z.read("resources/human_model.json"))
    assert (spec["height"], spec["mass"], spec["sex"]) == (1.6, 55.0, "female")

    tips = [t for t, kind, _ in simulated(out / "mii.csv") if kind == "tip"]
    assert tips and tips == pytest.approx(lost_full_support(out / "events.csv"), abs=1e-6)  # events.csv: 6 decimals
    results = read_csv(out / "results.csv")
    assert float(results[-1]["t"]) == pytest.approx(2.0)
    masses = [float(r["flier.energy.potential"]) / (GRAVITY * float(r["flier.com.z"]))
              for r in results if abs(float(r["flier.com.z"])) > 0.3]
    assert len(masses) > 100 and max(abs(m - 55.0) for m in masses) < 1e-9 * 55.0

    assert main(["mii", str(case), "--out", str(out), "--quiet"]) == 0      # the cached FMU: no second build
    assert fresh_humans == [(1.6, 55.0, "female")]
    (fmu.parent / "sources.sha256").write_text("built from other sources\n")  # stale: built again
    assert humans.human_fmu(load_mii_case(case).human) == fmu and len(fresh_humans) == 2


@pytest.mark.parametrize("person, words", [
    ('model = "human"\nstature = 2.5\nmass = 80\nsex = "male"',
     "person.stature = 2.5 m is outside the model's 1 to 2.3 m"),
    ('model = "human"\nstature = 1.8\nmass = -3\nsex = "male"',
     "person.mass = -3 kg is outside the model's 20 to 250 kg"),
    ('model = "human"\nstature = 1.8\nmass = 80\nsex = "other"', "person.sex = 'other' is not one of male, female"),
    ('model = "human"\nstature = 1.8\nmass = 80', "needs person.sex"),
    ('model = "human"\nstature = 1.8\nmass = 80\nsex = "male"\nhalf_width = 0.2',
     "person.half_width is not a key of the human"),
    ('model = "human"\nstature = 1.8\nmass = 80\nsex = "male"\nfmu = "x.fmu"', "person.fmu is not a key of the human"),
    ('model = "block"\nstature = 1.8', "are the human's: set person.model = \"human\""),
    ('model = "human"\nstature = nan\nmass = 80\nsex = "male"', "person.stature = nan must be finite"),
])
def test_bad_people_stop_flier_mii_with_the_file_the_problem_and_exit_2(person, words, fresh_humans, tmp_path, capsys):
    case = tmp_path / "bad.toml"
    case.write_text(f'minutes = 0.1\nsea_state = 5\nheading_deg = 0.0\n{DECK}[person]\n{person}\n')
    assert main(["mii", str(case), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"{case}: " in err and words in err, err
    assert fresh_humans == []                                               # refused before any build


@pytest.mark.slow
def test_flier_sweep_runs_people_as_a_dimension_built_once_each(fmus, fresh_humans, tmp_path, capsys, monkeypatch):
    """Two people (1.60 m / 55 kg woman, 1.90 m / 95 kg man), sea state 5, beam seas, 2 s each:
    `flier sweep --serial` builds each Human.fmu once before the runs (the runs find them built),
    writes the people's parameters as columns, one polar panel per person, and each row's counts
    are those `flier mii` gives for the same case (the same run). Then on Dask (2 workers) with the
    project's cache: the same rows, and no worker rebuilds an FMU. About 45 s of wall."""
    people = ('[{ model = "human", stature = 1.60, mass = 55.0, sex = "female", controller = "none" },\n'
              ' { model = "human", stature = 1.90, mass = 95.0, sex = "male", controller = "none", tolerance = 1e-6,'
              ' platform_hold = 3 }]')
    sweep_file = tmp_path / "people.toml"
    sweep_file.write_text(f'minutes = {2 / 60!r}\nsea_states = [5]\nheadings_deg = [90.0]\nseeds = [7]\n'
                          f'persons = {people}\ndecks = [{{ x = 10.0, y = 3.0, z = 2.0 }}]\nworkers = 2\n')
    out = tmp_path / "sweep"
    from co_sim import mii
    real_run = mii.run_mii
    monkeypatch.setattr(mii, "run_mii", lambda case, **kw: fresh_humans.append("run") or real_run(case, **kw))
    assert main(["sweep", str(sweep_file), "--serial", "--out", str(out), "--quiet"]) == 0
    assert "2 runs, 2 ok, 0 failed" in capsys.readouterr().out
    # both built once, before the first run (not once per run, not by the runs)
    assert fresh_humans[2:] == ["run", "run"]
    assert sorted(fresh_humans[:2]) == [(1.6, 55.0, "female"), (1.9, 95.0, "male")]
    rows = read_csv(out / "sweep.csv")
    assert [(r["person"], r["person.stature"], r["person.mass"], r["person.sex"]) for r in rows] == [
        ("human female 1.6 m 55 kg", "1.6", "55", "female"), ("human male 1.9 m 95 kg", "1.9", "95", "male")]
    assert [(r["person.tolerance"], r["person.platform_hold"]) for r in rows] == [("1e-10", "2"), ("1e-06", "3")]
    assert all(r["status"] == "ok" and float(r["observed_s"]) > 0 for r in rows)

    case = tmp_path / "her.toml"   # the sweep's first point as a case file of its own
    case.write_text(f'minutes = {2 / 60!r}\nsea_state = 5\nheading_deg = 90.0\nseed = 7\n{DECK}'
                    '[person]\nmodel = "human"\nstature = 1.60\nmass = 55.0\nsex = "female"\ncontroller = "none"\n')
    assert main(["mii", str(case), "--out", str(tmp_path / "her"), "--quiet"]) == 0
    tips = [m for m in simulated(tmp_path / "her" / "mii.csv") if m[1] == "tip"]
    assert float(rows[0]["simulated_tips_per_min"]) == pytest.approx(len(tips) / 2.0 * 60.0, rel=1e-5) and tips
    # her episodes, grouped here from mii.csv's times (the gap 2 s: a later MII within it is the same episode)
    times = sorted(m[0] for m in simulated(tmp_path / "her" / "mii.csv"))
    episodes = 1 + sum(1 for a, b in zip(times[:-1], times[1:]) if b - a > 2.0)
    assert float(rows[0]["simulated_episodes_per_min"]) == pytest.approx(episodes / 2.0 * 60.0, rel=1e-5)
    assert len(fresh_humans) == 5                                           # the two builds, three runs

    from PIL import Image

    from co_sim.sweep import build_humans, load_sweep, run_sweep, write_sweep
    monkeypatch.undo()   # the project's cache from here: what the Dask workers (other processes) read
    spec = load_sweep(sweep_file)
    built = {p: p.stat().st_mtime_ns for p in build_humans(spec)}          # the cache the workers read
    on_dask = run_sweep(spec, progress=False)
    assert {p: p.stat().st_mtime_ns for p in built} == built               # nobody built them again
    assert all(r["status"] == "ok" for r in on_dask), [(r["person"], r.get("error")) for r in on_dask]
    keys = ["person", "simulated_tips_per_min", "simulated_slides_per_min", "first_tip_s", "status"]
    assert [[f"{r[k]:.6g}" if isinstance(r[k], float) else str(r[k]) for k in keys] for r in on_dask] == \
        [[r[k] for k in keys] for r in rows]
    one = write_sweep([r for r in on_dask if r["person.sex"] == "female"], tmp_path / "one")["plot"]
    assert Image.open(out / "sweep.png").height > 1.6 * Image.open(one).height   # a row of panels per person


def test_the_shipped_people_sweep_and_human_case_check_without_building(fresh_humans):
    from co_sim.sweep import grid, load_sweep, person_columns
    spec = load_sweep(Path(__file__).resolve().parent.parent / "co_sim" / "sweeps" / "operability_people.toml")
    points = grid(spec)
    # issue 20's grid: sea states 3-6, headings 0-180 deg, two people, 10-minute exposures
    assert len(points) == 4 * 5 * 2 and sorted(spec["sea_states"]) == [3, 4, 5, 6] and spec["minutes"] == 10.0
    assert min(spec["headings_deg"]) == 0.0 and max(spec["headings_deg"]) == 180.0
    assert {person_columns(p, spec)["person"] for p in points} == {"human female 1.6 m 55 kg", "human male 1.9 m 95 kg"}
    # the statue beside them: the same grid and people, without the controller
    statue = load_sweep(Path(__file__).resolve().parent.parent / "co_sim" / "sweeps" / "operability_people_statue.toml")
    statue_points = grid(statue)
    without_controller = [{**p, "person": {k: v for k, v in p["person"].items() if k != "controller"}}
                          for p in statue_points]
    assert without_controller == points
    assert {p["person"]["controller"] for p in statue_points} == {"none"}
    case = load_mii_case(Path(__file__).resolve().parent.parent / "co_sim" / "cases" / "mii_human_sea_state_5.toml")
    assert case.person_label == "human male 1.8 m 80 kg" and case.fmu is None
    assert fresh_humans == []                                               # checking builds nothing
