"""The paper's demonstration (Sec. 7) through the library and the CLI."""
import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from flier_model.scenarios import scenario


@pytest.fixture(scope="module")
def demo():
    return scenario("paper-drop").run(dt=0.005, progress=False)


def test_demo_goes_through_the_papers_phase_sequence(demo):
    changes = [e for e in demo.events if e.sole == "right_foot" and e.kind in ("impact", "to-edge", "to-corner")]
    first, second, third = changes[:3]
    assert (first.kind, first.before.name, first.after.name) == ("impact", "NONE", "FULL")
    assert first.t == pytest.approx(np.sqrt(2 * 0.1034 / 9.81), abs=1e-9)
    assert (second.kind, second.after.name, second.detail["edge"]) == ("to-edge", "EDGE", "left")
    assert (third.kind, third.after.name, third.detail["corner"]) == ("to-corner", "CORNER", "front_left")
    assert not [e for e in demo.events if e.t < third.t and e not in (first, second, third)]
    assert not [e for e in demo.events if e.sole == "left_foot"]  # no support under the left foot
    # the end: pivoting on its front-left corner, the sole is dragged along the support, which the
    # paper's no-slip contact cannot do (paper-fall goes on from there with soft contact)
    assert demo.stop_reason.startswith("contact cannot continue without sliding"), demo.stop_reason
    assert demo.events[-1].kind == "stop" and demo.events[-1].before.name == "CORNER"


def test_demo_full_sole_phase_zmp_equals_cop_and_moves(demo):
    full = [r for r in demo.rows if r["right_foot.contact"] == 1]
    assert len(full) > 50
    zmp = np.array([[r["zmp.x"], r["zmp.y"]] for r in full])
    cop = np.array([[r["cop.x"], r["cop.y"]] for r in full])
    assert np.max(np.abs(zmp - cop)) < 1e-9
    assert np.ptp(zmp[:, 0]) > 0.05 and np.ptp(zmp[:, 1]) > 0.03  # it wanders
    edge = [r for r in demo.rows if r["right_foot.contact"] == 2]
    rotation = np.array([r["right_foot.rotation"] for r in edge])
    assert rotation[0] < 0.01 and rotation[-1] > 0.2 and np.all(np.diff(rotation) > -1e-9)


def test_demo_impact_impulse_is_of_the_papers_magnitude(demo):
    vertical = demo.impacts[0].sole_impulses["right_foot"][0][2]
    assert 20.0 < vertical < 40.0  # the paper's Table 1: 27.5154 N s (see README for why they differ)


def test_cli_writes_csv_and_event_log(tmp_path):
    out = tmp_path / "drop"
    proc = subprocess.run([sys.executable, "-m", "co_sim.cli", "simulate", "paper-drop", "--t-end", "0.3",
                           "--out", str(out), "--quiet"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    with open(out / "results.csv") as fh:
        rows = list(csv.DictReader(fh))
    header = rows[0].keys()
    for name in ("t", "base.z", "base.roll", "q[1]", "dq[18]", "tau[18]", "zmp.x", "cop.y", "com.z",
                 "right_foot.contact", "right_foot.fz", "right_foot.rotation", "left_foot.m", "energy.kinetic"):
        assert name in header
    assert len(rows) == 301
    with open(out / "events.csv") as fh:
        events = list(csv.DictReader(fh))
    assert events[0]["kind"] == "impact" and events[0]["after"] == "FULL"
    assert json.loads((out / "impacts.json").read_text())["impacts"][0]["impulse_world"][2] > 20


def test_cli_bad_arguments_exit_non_zero():
    proc = subprocess.run([sys.executable, "-m", "co_sim.cli", "simulate", "paper-drop", "--dt", "-1", "--quiet"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "dt must be finite and > 0" in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "co_sim.cli", "simulate", "nonsense"], capture_output=True, text=True)
    assert proc.returncode != 0 and "invalid choice" in proc.stderr
