"""Case files a user can write: paths relative to the case file, events in time order, vectors,
scalars and named postures, and malformed files refused with file:line, what is wrong and the fix."""
import csv
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from fmpy import read_model_description

import co_sim.master as master
from co_sim.master import CaseError, load_case, run_case

ROOT = Path(__file__).resolve().parent.parent
G = 9.81
# The standing posture the shipped cases wrote out before (knees bent 0.1 rad), q1..q18
STAND = [0.0, 0.0, 0.0, 0.0, -0.05, 0.1, -0.05, 0.0, 0.0, 0.0, -0.05, 0.1, -0.05, 0.0, 0.0, 0.0, 0.0, 0.0]


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "co_sim.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


def _starts(fmu: Path, family: str) -> list[float]:
    """The FMU's own start values of family[1..n], from its modelDescription."""
    v = {x.name: x for x in read_model_description(str(fmu)).modelVariables}
    n = sum(1 for name in v if name.startswith(family + "["))
    return [float(v[f"{family}[{i}]"].start) for i in range(1, n + 1)]


# -- paths -------------------------------------------------------------------------------------
def test_a_relative_path_is_relative_to_the_case_file_and_runs_from_another_directory(fmus, tmp_path):
    case_dir, elsewhere = tmp_path / "case", tmp_path / "elsewhere"
    (case_dir / "fmus").mkdir(parents=True)
    elsewhere.mkdir()
    shutil.copy(fmus["Flier"], case_dir / "fmus" / "MyFlier.fmu")
    (case_dir / "drop.toml").write_text('stop_time = 0.05\nstep = 0.001\n'
                                        '[[fmu]]\nname = "me"\npath = "fmus/MyFlier.fmu"\n')
    proc = _cli("cosim", "../case/drop.toml", "--out", "out", "--quiet", cwd=elsewhere)
    assert proc.returncode == 0, proc.stderr
    with open(elsewhere / "out" / "results.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 51 and "me.zmp.x" in rows[0]


def test_the_case_folder_comes_before_the_working_directory(fmus, tmp_path, monkeypatch):
    case_dir, cwd = tmp_path / "case", tmp_path / "cwd"
    for d in (case_dir, cwd):
        (d / "fmus").mkdir(parents=True)
    shutil.copy(fmus["Flier"], case_dir / "fmus" / "X.fmu")
    shutil.copy(fmus["Bioloid"], cwd / "fmus" / "X.fmu")
    shutil.copy(fmus["Bioloid"], cwd / "fmus" / "OnlyHere.fmu")
    (case_dir / "c.toml").write_text('stop_time = 0.01\nstep = 0.001\n[[fmu]]\nname = "a"\npath = "fmus/X.fmu"\n'
                                     '[[fmu]]\nname = "b"\npath = "fmus/OnlyHere.fmu"\n')
    monkeypatch.chdir(cwd)
    case = load_case(case_dir / "c.toml")
    assert case["fmu"][0]["path"] == str((case_dir / "fmus" / "X.fmu").resolve())
    assert case["fmu"][1]["path"] == str((cwd / "fmus" / "OnlyHere.fmu").resolve())


def test_the_shipped_cases_find_the_built_fmus_from_any_directory(fmus, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for name in ("paper_drop", "heave", "ship_sea_state_5", "boat_two_way"):
        case = load_case(ROOT / "co_sim" / "cases" / f"{name}.toml")
        for spec in case["fmu"]:
            assert Path(spec["path"]).parent == (ROOT / "build").resolve(), (name, spec["path"])


def test_a_missing_user_fmu_says_which_paths_were_tried(tmp_path, monkeypatch):
    case_dir, cwd = tmp_path / "case", tmp_path / "cwd"
    case_dir.mkdir()
    cwd.mkdir()
    case = case_dir / "c.toml"
    case.write_text('stop_time = 0.01\nstep = 0.001\n\n[[fmu]]\nname = "robot"\npath = "models/Robot.fmu"\n')
    monkeypatch.chdir(cwd)
    with pytest.raises(CaseError) as info:
        load_case(case)
    msg = str(info.value)
    assert msg.startswith(f"{case}:6: ")          # the line of `path`
    assert str(case_dir / "models" / "Robot.fmu") in msg and str(cwd / "models" / "Robot.fmu") in msg
    assert "relative to the case file's folder" in msg and "flier build" not in msg
    proc = _cli("cosim", case, cwd=cwd)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and "models/Robot.fmu" in proc.stderr


def test_a_missing_project_fmu_says_build_it_or_where_it_is(fmus, tmp_path, monkeypatch):
    case = tmp_path / "c.toml"
    case.write_text('stop_time = 0.01\nstep = 0.001\n[[fmu]]\nname = "f"\npath = "build/Flier.fmu"\n')
    monkeypatch.chdir(tmp_path)
    # built: the message gives the path to write, and that path works
    with pytest.raises(CaseError, match=r"c\.toml:5: .*one of the project's FMUs, built at") as info:
        load_case(case)
    suggested = str(info.value).split("write path = ")[1].strip("'")
    case.write_text(case.read_text().replace("build/Flier.fmu", suggested))
    assert load_case(case)["fmu"][0]["path"] == str(fmus["Flier"].resolve())
    # not built (a project without build/)
    case.write_text('stop_time = 0.01\nstep = 0.001\n[[fmu]]\nname = "f"\npath = "build/Flier.fmu"\n')
    monkeypatch.setattr(master, "ROOT", tmp_path / "project")
    with pytest.raises(CaseError, match=r"c\.toml:5: .*build it with `flier build`"):
        load_case(case)


# -- events --------------------------------------------------------------------------------------
def test_events_are_in_time_order_across_instances_within_one_step(fmus, tmp_path):
    """Two fliers dropped from 0.1034 m and 0.1 m touch down within the same 10 ms step; the one
    listed first touches later (free fall: t = sqrt(2 h / g))."""
    case = tmp_path / "two.toml"
    case.write_text(f'stop_time = 0.16\nstep = 0.01\n[[fmu]]\nname = "high"\npath = "{fmus["Flier"].as_posix()}"\n'
                    f'[[fmu]]\nname = "low"\npath = "{fmus["Flier"].as_posix()}"\n'
                    'parameters = { "initial.height" = 0.1 }\n')
    t_high, t_low = math.sqrt(2 * 0.1034 / G), math.sqrt(2 * 0.1 / G)
    assert 0.14 < t_low < t_high < 0.15                 # one communication step
    result = run_case(case, out_dir=tmp_path / "out", progress=False)
    assert result.completed, result.message
    times = [e[0] for e in result.events]
    assert times == sorted(times)
    touch = [(e[0], e[1]) for e in result.events if e[1].endswith("right_foot.contact") and e[3] == 1]
    assert [name for _, name in touch] == ["low.right_foot.contact", "high.right_foot.contact"]
    assert touch[0][0] == pytest.approx(t_low, abs=1e-9) and touch[1][0] == pytest.approx(t_high, abs=1e-9)
    with open(result.paths["events"]) as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["t"]) for r in rows] == sorted(float(r["t"]) for r in rows)
    assert [r["signal"] for r in rows] == [e[1] for e in result.events]
    proc = _cli("cosim", case, "--out", tmp_path / "cli", "--quiet")
    assert proc.returncode == 0, proc.stderr
    printed = [float(line.split("t=")[1].split()[0]) for line in proc.stdout.splitlines() if line.startswith("  t=")]
    assert len(printed) == len(times) and printed == sorted(printed)


# -- vectors, scalars, postures -------------------------------------------------------------------
def test_vectors_scalars_and_postures_expand_to_the_explicit_values(fmus, tmp_path):
    tau = [0.5 * i for i in range(1, 19)]
    case = tmp_path / "c.toml"
    case.write_text(f'stop_time = 0.01\nstep = 0.001\n[[fmu]]\nname = "f"\npath = "{fmus["Flier"].as_posix()}"\n'
                    '[fmu.parameters]\n"k[15]" = 20.0\nk = 3000\n"initial.q" = "demo"\nq_ref = "stand"\n'
                    f'tau_ff = {tau}\ninitial.dq = 0.25\n'
                    f'[[fmu]]\nname = "b"\npath = "{fmus["Bioloid"].as_posix()}"\n'
                    'parameters = { "initial.q" = "stand", q_ref = "stand" }\n')
    params = load_case(case)["fmu"]
    expected = {f"k[{i}]": (20.0 if i == 15 else 3000.0) for i in range(1, 19)}
    # the FMU's default: demo
    expected |= {f"initial.q[{i}]": q for i, q in enumerate(_starts(fmus["Flier"], "initial.q"), 1)}
    expected |= {f"q_ref[{i}]": q for i, q in enumerate(STAND, 1)}
    expected |= {f"tau_ff[{i}]": x for i, x in enumerate(tau, 1)}
    expected |= {f"initial.dq[{i}]": 0.25 for i in range(1, 19)}
    assert params[0]["parameters"] == expected
    assert all(type(v) is float for v in params[0]["parameters"].values())
    stance = _starts(fmus["Bioloid"], "initial.q")                                # the Bioloid's default stance
    assert params[1]["parameters"] == {f"{f}[{i}]": q for f in ("initial.q", "q_ref") for i, q in enumerate(stance, 1)}


@pytest.mark.parametrize("name", ["heave", "ship_sea_state_5", "boat_two_way"])
def test_the_shipped_cases_set_exactly_the_values_they_wrote_out_before(fmus, name):
    """Before, each standing case listed initial.q, q_ref (the standing posture), k[1..14] = 3000
    and b[1..14] = 60 one by one and left k, b[15..18] at the FMU's Table 3 defaults."""
    case = load_case(ROOT / "co_sim" / "cases" / f"{name}.toml")
    flier = {"initial.height": 0.0, "support": 3}
    flier |= {f"initial.q[{i}]": q for i, q in enumerate(STAND, 1)} | {f"q_ref[{i}]": q for i, q in enumerate(STAND, 1)}
    flier |= {f"k[{i}]": 3000.0 for i in range(1, 15)} | {f"b[{i}]": 60.0 for i in range(1, 15)}
    k0, b0 = _starts(fmus["Flier"], "k"), _starts(fmus["Flier"], "b")
    flier |= {f"k[{i}]": k0[i - 1] for i in range(15, 19)} | {f"b[{i}]": b0[i - 1] for i in range(15, 19)}
    other = {"heave": {"z.amplitude": 0.05, "z.period": 2.0},
             "ship_sea_state_5": {"Hs": 3.25, "Tp": 9.7, "gamma": 3.3, "heading": 0.785398, "seed": 7,
                                  "components": 60},
             "boat_two_way": {"mass": 300.0, "stiffness": 40000.0, "damping": 4000.0}}[name]
    if name == "ship_sea_state_5":  # the case sets friction on: the soles slide, then the body falls
        flier["friction.model"] = 1
    got = {spec["name"]: spec["parameters"] for spec in case["fmu"]}
    assert got["flier"] == flier
    assert type(got["flier"]["support"]) is int
    assert [p for n, p in got.items() if n != "flier"] == [other]


# -- malformed case files ---------------------------------------------------------------------------
BASE = '''description = "malformed on purpose"
stop_time = 0.01
step = 0.001

[[fmu]]
name = "deck"
path = "{deck}"
parameters = {{ "z.amplitude" = 0.05, "z.period" = 2.0 }}

[[fmu]]
name = "flier"
path = "{flier}"
[fmu.parameters]
"initial.height" = 0.0
"initial.q" = "stand"
k = [3000.0, 3000.0, 3000.0, 3000.0, 3000.0, 3000.0,
     3000.0, 3000.0, 3000.0, 3000.0, 3000.0, 3000.0,
     3000.0, 3000.0, 20.0, 20.0, 20.0, 20.0]
support = 3

[[connection]]
from = "deck"
to = "flier"
variables = "platform.*"
'''

MALFORMED = [  # (old text, new text, line, what the message must say)
    ("stop_time = 0.01", "stop_tme = 0.01", 2, "unknown key 'stop_tme' (did you mean 'stop_time'?)"),
    ("step = 0.001", 'step = "1ms"', 3, "'step' must be a number > 0 (seconds), got '1ms'; write e.g. step = 0.001"),
    ('name = "flier"', 'nmae = "flier"', 11,
     "unknown key 'nmae' (did you mean 'name'?); the keys of an [[fmu]] are name, path, parameters"),
    ('"z.period" = 2.0', '"z.perod" = 2.0', 8,
     "'z.perod' is not a parameter or input of PlatformMotion.fmu (did you mean 'z.period'"),
    ('"initial.q" = "stand"', '"initial.q" = "stnad"', 15,
     "unknown posture of paper_humanoid (did you mean 'stand'?); its postures are demo, stand"),
    ("20.0, 20.0, 20.0, 20.0]", "20.0, 20.0, 20.0]", 16,
     "'k' has 17 values, but Flier.fmu has k[1..18]; give 18 numbers"),
    ('"initial.height" = 0.0', '"inital.q[1]" = 0.0', 14, "(did you mean 'initial.q[1]'"),
    ('"initial.height" = 0.0', '"initial.height" = "low"', 14, "'initial.height' is a number (m), got 'low'"),
    ('"initial.height" = 0.0', '"zmp.x" = 0.0', 14, "'zmp.x' is an output of Flier.fmu, not a parameter or input"),
    ('"initial.height" = 0.0', '"initial.q[19]" = 0.0', 14, "no such element, Flier.fmu has initial.q[1..18]"),
    ('"initial.height" = 0.0', 'k = "stand"', 14, "k is not a family of joint angles"),
    ("support = 3", "support = 2.5", 19, "'support' is an integer, got 2.5"),
    ('variables = "platform.*"', 'variable = "platform.*"', 24, "unknown key 'variable' (did you mean 'variables'?)"),
    ('to = "flier"', 'to = "fleir"', 23,
     "'to' = 'fleir' is not an instance; the instances are deck, flier (did you mean 'flier'?)"),
]


def _base(fmus) -> str:
    return BASE.format(deck=fmus["PlatformMotion"].as_posix(), flier=fmus["Flier"].as_posix())


def test_the_malformed_base_is_well_formed(fmus, tmp_path):
    case = tmp_path / "ok.toml"
    case.write_text(_base(fmus))
    assert len(load_case(case)["fmu"][1]["parameters"]) == 1 + 18 + 18 + 1


@pytest.mark.parametrize("old, new, line, hint", MALFORMED, ids=[m[1].split("=")[0].strip() or m[1] for m in MALFORMED])
def test_a_malformed_case_names_file_line_problem_and_fix(fmus, tmp_path, old, new, line, hint):
    text = _base(fmus)
    assert text.count(old) == 1
    if new.startswith("k = "):           # k is already set in the base: drop that one
        text = text.replace("k = [3000.0, 3000.0, 3000.0, 3000.0, 3000.0, 3000.0,\n"
                            "     3000.0, 3000.0, 3000.0, 3000.0, 3000.0, 3000.0,\n"
                            "     3000.0, 3000.0, 20.0, 20.0, 20.0, 20.0]\n", "")
    case = tmp_path / "bad.toml"
    case.write_text(text.replace(old, new))
    with pytest.raises(CaseError) as info:
        load_case(case)
    msg = str(info.value)
    assert msg.startswith(f"{case}:{line}: "), msg
    assert hint in msg, msg


def test_flier_cosim_refuses_a_malformed_case_without_a_traceback(fmus, tmp_path):
    case = tmp_path / "bad.toml"
    case.write_text(_base(fmus).replace("step = 0.001", 'step = "1ms"'))
    proc = _cli("cosim", case, "--out", tmp_path / "out")
    assert proc.returncode == 2
    assert proc.stderr.startswith(f"flier: error: {case}:3: 'step' must be a number") and "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()
