"""The master's tolerance reaches Flier.fmu's integrator (fmi2SetupExperiment), through fmpy.

Oracle: convergence. The paper demonstration's state after its flight, impacts and contact
motion (0.3 s), run at tolerances 1e-5, 1e-7, 1e-9 and at the default 1e-10 (the reference): each
looser tolerance moves the state, and the distance from the reference falls with the tolerance.
A bad tolerance is refused with the range and the instance stays usable.
"""
import math
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from test_misuse import ERROR, OK, Recorder

from co_sim.master import CaseError, load_case, run_case
from flier_model.cosim import TOLERANCE_RANGE

ROOT = Path(__file__).resolve().parent.parent
PAPER_CASE = ROOT / "co_sim" / "cases" / "paper_drop.toml"


def final_state(fmus, tolerance, tmp_path):
    case = load_case(PAPER_CASE)
    if tolerance is not None:
        case["tolerance"] = tolerance
    result = run_case(case, stop_time=0.3, out_dir=tmp_path / f"tol{tolerance}", progress=False)
    assert result.completed, result.message
    col = {n: i for i, n in enumerate(result.columns)}
    names = [n for n in result.columns if n.startswith(("flier.base.", "flier.q["))]
    return np.array([result.rows[-1][col[n]] for n in names]), result.rows[-1][col["flier.impacts"]]


def test_the_case_tolerance_reaches_the_integrator_and_the_error_falls_with_it(fmus, tmp_path):
    md = read_model_description(str(fmus["Flier"]))
    assert float(md.defaultExperiment.tolerance) == 1e-10  # declared: the default it runs with
    reference, impacts = final_state(fmus, None, tmp_path)
    same, _ = final_state(fmus, 1e-10, tmp_path)
    assert np.array_equal(same, reference)  # the default, given explicitly: the same run to the bit
    errors = {}
    for tol in (1e-5, 1e-7, 1e-9):
        state, n = final_state(fmus, tol, tmp_path)
        assert n == impacts  # the same hybrid history
        errors[tol] = float(np.max(np.abs(state - reference)))  # m and rad
    # Applied: every looser tolerance moves the state above round-off (about 1e-14 here).
    # Converging: each 100 times tighter is at least 3 times closer (measured: 8.5 and 700
    # times; the global error is not proportional to the tolerance where events and the contact
    # projection set it). Bounded: within 10 x tolerance of the reference (measured 1e-3 x).
    assert all(err > 1e-13 for err in errors.values()), errors
    assert errors[1e-5] > 3 * errors[1e-7] > 9 * errors[1e-9], errors
    assert all(err < 10 * tol for tol, err in errors.items()), errors


@pytest.mark.parametrize("tolerance", [-1.0, 0.0, 1e-2, math.nan, 1e-15])
def test_a_bad_tolerance_is_refused_with_the_range_and_a_good_one_then_works(fmus, tolerance):
    s = Recorder(fmus["Flier"])
    assert s.status(s.fmu.setupExperiment, tolerance=tolerance, startTime=0.0) == ERROR
    lo, hi = TOLERANCE_RANGE
    assert "tolerance" in s.log[-1][1] and f"[{lo:g}, {hi:g}]" in s.log[-1][1], s.log
    assert s.status(s.fmu.setupExperiment, tolerance=1e-8, startTime=0.0) == OK  # not a dead instance
    s.fmu.enterInitializationMode()
    s.fmu.exitInitializationMode()
    assert s.status(s.fmu.doStep, currentCommunicationPoint=0.0, communicationStepSize=1e-3) == OK
    s.fmu.terminate()
    s.fmu.freeInstance()


def test_a_case_with_a_bad_tolerance_says_what_is_wrong(fmus, tmp_path):
    case = load_case(PAPER_CASE)
    for bad, words in ((-1e-6, "'tolerance' must be a number > 0"), ("tight", "'tolerance' must be a number > 0"),
                       (1e-2, "outside [1e-12, 0.0001]")):
        case["tolerance"] = bad
        with pytest.raises(CaseError) as err:
            run_case(case, stop_time=0.01, progress=False)
        assert words in str(err.value), str(err.value)


def _mii_case(tmp_path, name, person):
    case = tmp_path / f"{name}.toml"
    case.write_text("minutes = 0.03\nsea_state = 5\nheading_deg = 90.0\nseed = 7\n"
                    "[deck]\nx = 10.0\ny = 3.0\nz = 2.0\n[person]\n" + person)
    return case


@pytest.mark.slow
def test_an_mii_case_runs_the_humanoid_at_its_tolerance_and_counts_the_same(fmus, tmp_path, capsys):
    """The humanoid in beam seas, sea state 5, 1.8 s (tips from 0.08 s): at tolerance 1e-6 the
    same MIIs as at the default, each within 1e-6 s (the pose differs by about 1e-10 m, B2); with
    ROS34PW2 (person.integrator, the FMU's parameter) the same as DOP853's at 1e-6; with the
    third-order platform hold (person.platform_hold) the same within 1e-4 s."""
    import csv

    from co_sim.cli import main

    runs = {}
    for name, person in (("default", 'model = "humanoid"\ncontroller = "none"\n'),
                         ("loose", 'model = "humanoid"\ncontroller = "none"\ntolerance = 1e-6\n'),
                         ("implicit", 'model = "humanoid"\ncontroller = "none"\ntolerance = 1e-6\n'
                                      'integrator = "rosenbrock"\n'),
                         ("smooth", 'model = "humanoid"\ncontroller = "none"\ntolerance = 1e-6\n'
                                    'platform_hold = 3\n')):
        assert main(["mii", str(_mii_case(tmp_path, name, person)), "--out", str(tmp_path / name), "--quiet"]) == 0
        with open(tmp_path / name / "mii.csv", newline="") as fh:
            runs[name] = [(float(r["t"]), r["kind"], r["where"]) for r in csv.DictReader(fh)
                          if r["source"].startswith("simulated")]
    assert runs["default"], "the case must tip for the comparison to mean anything"
    finals = {}
    for name in runs:  # the master's record of the run: the tolerance reached the FMU
        with open(tmp_path / name / "results.csv", newline="") as fh:
            last = list(csv.DictReader(fh))[-1]
        finals[name] = np.array([float(v) for k, v in last.items() if k.startswith(("flier.base.", "flier.q["))])
    # ROS34PW2's run against DOP853's at 1e-6; the third-order hold's (the deck's motion itself
    # moves, by about 1e-7 m between samples, and the tipping body takes that to 1.7e-5 in its pose)
    for name, other, dx, dt in (("loose", "default", 1e-6, 1e-6), ("implicit", "loose", 1e-6, 1e-6),
                                ("smooth", "loose", 1e-4, 1e-4)):
        moved = float(np.max(np.abs(finals[name] - finals[other])))
        assert 0.0 < moved < dx, (name, moved)  # applied (not the other's run to the bit), and small (m, rad)
        assert [m[1:] for m in runs[name]] == [m[1:] for m in runs[other]]
        assert all(abs(a[0] - b[0]) < dt for a, b in zip(runs[name], runs[other])), (name, runs)
    for person, words in (('model = "humanoid"\ntolerance = 1e-2\n', "outside [1e-12, 0.0001]"),
                          ('model = "block"\ntolerance = 1e-6\n', "the block is simulated by the library"),
                          ('model = "humanoid"\nintegrator = "euler"\n', "choose one of 'dop853', 'rosenbrock', "),
                          ('model = "block"\nintegrator = "auto"\n', "the block is simulated by the library"),
                          ('model = "humanoid"\nplatform_hold = 4\n', "person.platform_hold = 4: give 2"),
                          ('model = "block"\nplatform_hold = 3\n', "the block is simulated by the library")):
        capsys.readouterr()
        assert main(["mii", str(_mii_case(tmp_path, "bad", person)), "--quiet"]) == 2
        assert words in capsys.readouterr().err
