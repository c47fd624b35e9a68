"""Human.fmu stands by itself at its defaults (issue 20): 2 s on a deck heaving 5 cm (2 s period)
and rolling (4 s period), through the master and fmpy, with no controller and no parameter set.

Oracles, independent of the contact logic that reports `<sole>.contact`: the statics bound (the
centre of pressure, transformed into deck axes with the deck's own outputs, inside the convex hull
of the soles' corners as they stand at t = 0, from the library's forward kinematics) and Hof's
condition (the extrapolated centre of mass inside that hull). The planted fault: the same run
with the paper's Table 3 gains (its 70.5 kg robot's, which do not hold a person) loses full
contact. The roll amplitude, 0.03 rad, stays under the statue's static limit (0.069 rad for the
paper humanoid's stance; at 0.05 rad the 1.80 m, 80 kg man's unloaded sole leaves full contact
for a moment, measured at 0.62 s, and at 0.1 rad both soles end on edges: no gains of a passive
body hold a tilt past the stance's geometry, which is Posture.fmu's job, docs/human.md)."""
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from flier_model import balance
from flier_model.models import paper_humanoid
from flier_model.models.human import human_model
from flier_model.models.paper_humanoid import STAND_POSTURE

ROLL_AMPLITUDE = 0.03    # rad, 4 s period
HEAVE_AMPLITUDE = 0.05   # m, 2 s period
PEOPLE = [(1.80, 80.0, "male"), (1.60, 55.0, "female"), (1.95, 100.0, "male")]
FULL = 1


def build_human(dest, height, mass, sex):
    proc = subprocess.run([sys.executable, "-m", "co_sim.cli", "build", "--human", "--height", str(height),
                           "--mass", str(mass), "--sex", sex, "--dest", str(dest)],
                          capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr
    return dest / "Human.fmu"


def deck_run(human_fmu, platform_fmu, parameters: str = ""):
    from co_sim.master import run_case

    case = {"description": "a person on a heaving, rolling deck", "stop_time": 2.0, "step": 0.01,
            "fmu": [{"name": "deck", "path": str(platform_fmu),
                     "parameters": {"z.amplitude": HEAVE_AMPLITUDE, "z.period": 2.0,
                                    "roll.amplitude": ROLL_AMPLITUDE, "roll.period": 4.0}},
                    {"name": "person", "path": str(human_fmu), "parameters": parameters or {}}],
            "connection": [{"from": "deck", "to": "person", "variables": "platform.*"}]}
    result = run_case(case, progress=False)
    assert result.completed, result.message
    return [dict(zip(result.columns, row)) for row in result.rows]


def sole_hull_in_deck(model, com_at_start):
    """The soles' corners (deck axes, x y) standing in "stand", placed by the mass centre the FMU
    reports at t = 0 (the deck is then level at its origin: deck axes are world axes)."""
    pm = model.pin_model
    data = pm.createData()
    q = model.neutral_q(np.array(STAND_POSTURE))
    pin.framesForwardKinematics(pm, data, q)
    com = pin.centerOfMass(pm, data, q)
    corners = np.array([data.oMf[f].translation - com for ids in model.corner_frame_ids for f in ids])
    return corners[:, :2] + np.asarray(com_at_start[:2])


def platform_of(row):
    return {k[len("deck."):]: v for k, v in row.items() if k.startswith("deck.platform.")}


def check_stands(rows, model):
    com0 = [rows[0][f"person.com.{a}"] for a in "xyz"]
    hull = sole_hull_in_deck(model, com0)
    worst_cop, worst_xcom = np.inf, np.inf
    for row in rows:
        assert row["person.right_foot.contact"] == FULL and row["person.left_foot.contact"] == FULL, \
            f"a sole left full contact at t = {row['t']:.2f} s"
        platform = platform_of(row)
        R = balance.rpy_to_matrix(platform["platform.roll"], platform["platform.pitch"], platform["platform.yaw"])
        origin = np.array([platform[f"platform.{a}"] for a in "xyz"])
        # the CoP lies on the deck: its world z is the deck's surface there, found from x, y and the deck plane
        cop_xy = np.array([row["person.cop.x"], row["person.cop.y"]])
        normal = R[:, 2]
        z = origin[2] - (normal[0] * (cop_xy[0] - origin[0]) + normal[1] * (cop_xy[1] - origin[1])) / normal[2]
        cop_deck = R.T @ (np.array([*cop_xy, z]) - origin)
        worst_cop = min(worst_cop, balance.support_margin(cop_deck[:2], hull))
        com = [row[f"person.com.{a}"] for a in "xyz"]
        vcom = [row[f"person.com.v{a}"] for a in "xyz"]
        xcom, _ = balance.extrapolated_com(com, vcom, platform)
        worst_xcom = min(worst_xcom, balance.support_margin(xcom, hull))
    assert rows[-1]["person.fallen"] == 0
    assert worst_cop > 0.0, f"the centre of pressure left the soles by {-worst_cop:.4f} m"
    assert worst_xcom > 0.0, f"the extrapolated mass centre left the soles by {-worst_xcom:.4f} m"
    return worst_cop, worst_xcom


@pytest.fixture(scope="module")
def platform_fmu(fmus):
    return fmus["PlatformMotion"]


@pytest.mark.slow
@pytest.mark.parametrize("height, mass, sex", PEOPLE)
def test_human_fmu_stands_at_its_defaults_on_a_heaving_rolling_deck(height, mass, sex, tmp_path, platform_fmu):
    """Both soles FULL for 2 s, the CoP and the XcoM inside the soles, nothing but the soles touching."""
    rows = deck_run(build_human(tmp_path, height, mass, sex), platform_fmu)
    cop_margin, xcom_margin = check_stands(rows, human_model(height, mass, sex))
    print(f"{height} m {mass} kg {sex}: least CoP margin {cop_margin:.4f} m, XcoM margin {xcom_margin:.4f} m")


def test_the_paper_humanoids_gains_do_not_hold_a_person(tmp_path, platform_fmu):
    """The planted fault: Table 3's gains (the paper humanoid's defaults) in the 1.80 m, 80 kg man."""
    robot = paper_humanoid()
    gains = {f"k[{j}]": float(robot.k[j - 1]) for j in range(1, 19)}
    gains |= {f"b[{j}]": float(robot.b[j - 1]) for j in range(1, 19)}
    rows = deck_run(build_human(tmp_path, 1.80, 80.0, "male"), platform_fmu, gains)
    with pytest.raises(AssertionError, match="a sole left full contact"):
        check_stands(rows, human_model(1.80, 80.0, "male"))
