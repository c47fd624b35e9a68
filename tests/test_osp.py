"""The Open Simulation Platform export (`flier cosim --export-osp`) run in libcosim against the
fmpy master, the errors for what OSP cannot express, and the FMUs' outputs in initialisation
mode that libcosim relies on."""
import math
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from test_fmu import Slave

from co_sim.master import CaseError, load_case, run_case
from co_sim.osp import FILE_NAME, OSP_NAMESPACE, OspExportError, _typed, columns, deviation, export_osp, run_in_libcosim
from flier_model.models.paper_humanoid import DEMO_DROP_HEIGHT
from flier_model.ports import PLATFORM_SIGNALS

ROOT = Path(__file__).resolve().parent.parent
CASES = ROOT / "co_sim" / "cases"
STOP = 0.1   # s, 100 steps of 1 ms: the first transient of every coupling, about 4 s per run here
# Agreement of two runs of one scheme: every output within 1e-9 of the largest value of its unit
# in the run (1e-9 m of the 1.4 m the torso stands, 7e-7 N of the 690 N weight). The masters'
# communication points differ by round-off only (k*h in the fmpy master, k*1e6 ns*1e-9 in
# libcosim: at most 5.6e-17 s here), which restarts the integrator at points an ulp apart;
# measured 1.8e-11 in both cases (the moment of the soles' reactions about the platform, the
# forces 2.6e-9 N of 347 N). A missed input, parameter or initialisation step moves the outputs
# by 1e-4 of their scale or more (the boat case below: 0.21).
SAME_SCHEME = 1e-9
Q = f"{{{OSP_NAMESPACE}}}"


def _deviation(osp, fmpy, case) -> tuple[float, str]:
    assert osp.completed and fmpy.completed, (osp.message, fmpy.message)
    assert len(osp.rows) == len(fmpy.rows) - 1 == round(STOP / case["step"])  # fmpy's also has t = 0
    assert np.max(np.abs(columns(osp)["t"] - columns(fmpy)["t"])) < 1e-15  # the same points, to round-off
    return deviation(osp, fmpy, case)


@pytest.mark.slow
def test_heave_in_libcosim_agrees_with_the_fmpy_master_to_round_off(fmus, tmp_path):
    """One-way coupling (deck -> flier): both masters step Jacobi (every input of a step is an
    output at the step's start) and initialise alike, since the deck's outputs do not depend on
    the flier. Same scheme, same numbers."""
    case = load_case(CASES / "heave.toml")
    xml = export_osp(case, out_dir=tmp_path, stop_time=STOP)
    osp = run_in_libcosim(xml, progress=False)
    fmpy = run_case(case, stop_time=STOP, progress=False)
    worst, name = _deviation(osp, fmpy, case)
    assert worst < SAME_SCHEME, (worst, name)
    a = columns(osp)
    assert a["flier.right_foot.fz"].min() > 300.0  # standing, both soles flat throughout:
    assert set(a["flier.right_foot.contact"]) == set(a["flier.left_foot.contact"]) == {1.0}
    assert np.ptp(a["deck.platform.z"]) > 0.01  # and the deck heaves under it (0.05 sin(pi t))


@pytest.mark.slow
def test_two_way_boat_in_libcosim_agrees_with_the_master_in_libcosims_initialisation(fmus, tmp_path):
    """Two-way coupling (boat <-> flier). libcosim initialises in N rounds of "read every
    connected output, set every input" in initialisation mode before any FMU exits, so the
    boat starts loaded by the flier's weight (the flier computes its reaction there: an initial
    unknown), and the flier starts on a deck accelerating at -F/m. The fmpy master's default
    initialises the boat first, unloaded. With the master's initialization="rounds" (libcosim's
    scheme) they agree to round-off; with the default they differ by the measured transient."""
    case = load_case(CASES / "boat_two_way.toml")
    xml = export_osp(case, out_dir=tmp_path, stop_time=STOP)
    osp = run_in_libcosim(xml, progress=False)
    worst, name = _deviation(osp, run_case(case, stop_time=STOP, progress=False, initialization="rounds"), case)
    assert worst < SAME_SCHEME, (worst, name)
    ordered = run_case(case, stop_time=STOP, progress=False)
    worst, name = _deviation(osp, ordered, case)
    assert worst > 0.1, (worst, name)  # measured 0.21: the soles' fx, 2.3 N of 11 N; com.z 3.8e-5 m
    a, b = columns(osp), columns(ordered)
    assert np.max(np.abs(a["flier.com.z"] - b["flier.com.z"])) == pytest.approx(3.8e-5, rel=0.05)
    with pytest.raises(ValueError, match="initialization = 'iterated': give one of ordered, rounds"):
        run_case(case, stop_time=STOP, initialization="iterated")


@pytest.mark.slow
def test_the_export_says_what_the_case_says_and_libcosim_checks_it_against_its_schema(fmus, tmp_path):
    case = load_case(CASES / "heave.toml")
    run = subprocess.run([sys.executable, "-m", "co_sim.cli", "cosim", "--export-osp", CASES / "heave.toml",
                          "--out", tmp_path, "--stop-time", "0.5"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    path = tmp_path / FILE_NAME
    root = ET.parse(path).getroot()
    assert root.get("version") == "0.1"
    assert [root.find(Q + t).text for t in ("StartTime", "EndTime", "BaseStepSize", "Algorithm")] == \
        ["0.0", "0.5", "0.001", "fixedStep"]
    sims = {s.get("name"): s for s in root.iter(Q + "Simulator")}
    for spec in case["fmu"]:  # sources relative to the file, as libcosim resolves them
        assert (tmp_path / sims[spec["name"]].get("source")).resolve() == Path(spec["path"])
        values = {iv.get("variable"): (iv[0].tag[len(Q):], float(iv[0].get("value")))
                  for iv in sims[spec["name"]].iter(Q + "InitialValue")}
        assert values == {k: ("Integer" if isinstance(v, int) else "Real", v) for k, v in spec["parameters"].items()}
    flier = {iv.get("variable"): float(iv[0].get("value")) for iv in sims["flier"].iter(Q + "InitialValue")}
    assert flier["initial.q[6]"] == 0.1 and flier["k[15]"] == 20.0 and len(flier) == 2 + 4 * 18  # "stand" twice, k, b
    pairs = [tuple((v.get("simulator"), v.get("name")) for v in c) for c in root.iter(Q + "VariableConnection")]
    assert pairs == [(("deck", s), ("flier", s)) for s in PLATFORM_SIGNALS]  # "platform.*", all 18
    # libcosim validates the file against its schema when it loads it: a planted fault is refused
    text = path.read_text()
    (tmp_path / "bad").mkdir()
    bad = tmp_path / "bad" / FILE_NAME
    bad.write_text(text.replace("<BaseStepSize>", "<Bogus>1</Bogus><BaseStepSize>").replace('source="', 'source="../'))
    with pytest.raises(RuntimeError, match="element 'Bogus' is not allowed|Validation of .* failed"):
        run_in_libcosim(bad, stop_time=0.001)
    bad.write_text(text.replace('"z.period"', '"z.periodic"').replace('source="', 'source="../'))
    with pytest.raises(RuntimeError, match="No such variable: deck:z.periodic"):
        run_in_libcosim(bad, stop_time=0.001)


def _case(tmp_path, fmus, body: str, step: float = 0.001) -> Path:
    path = tmp_path / "case.toml"
    path.write_text(f'stop_time = 0.01\nstep = {step!r}\n[[fmu]]\nname = "boat"\npath = "{fmus["Boat"]}"\n'
                    f'[[fmu]]\nname = "flier"\npath = "{fmus["Flier"]}"\n' + body)
    return path


@pytest.mark.slow
@pytest.mark.parametrize("body, step, message", [
    ('[fmu.parameters]\n"initial.height" = nan\n', 0.001, "parameter 'initial.height' = nan: not a finite number"),
    ("[fmu.parameters]\nsupport = 3000000000\n", 0.001,
     "parameter 'support' = 3000000000: outside OSP's Integer range"),
    ('[[connection]]\nfrom = "flier.fallen"\nto = "boat.wrench.fz"\n', 0.001,
     "connection flier.fallen -> boat.wrench.fz: joins an output of type Integer to an input of type Real"),
    ("", 1.5e-10, "step = 1.5e-10 s is not a whole number of nanoseconds"),
])
def test_what_osp_cannot_express_is_an_error_naming_it(fmus, tmp_path, body, step, message):
    """Each of these the fmpy master runs (or at least accepts: it converts an Integer output to
    a Real input); OSP cannot say it, so the export fails with the name and the reason, and the
    CLI exits with 2."""
    path = _case(tmp_path, fmus, body, step)
    load_case(path)  # the master takes it
    with pytest.raises(OspExportError) as err:
        export_osp(path, out_dir=tmp_path / "osp")
    assert message in str(err.value), str(err.value)
    assert not (tmp_path / "osp" / FILE_NAME).exists()
    run = subprocess.run([sys.executable, "-m", "co_sim.cli", "cosim", "--export-osp", path, "--out",
                          tmp_path / "osp"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and message.split(":")[0] in run.stderr, run.stderr


def test_stop_time_between_steps_and_typed_values():
    with pytest.raises(OspExportError, match="not a whole number of steps of 0.001 s.*stop time such as 0.01"):
        export_osp(CASES / "heave.toml", out_dir="/nonexistent-never-written", stop_time=0.0105)
    # No project FMU has String, Boolean or Enumeration variables; the typed forms the schema takes:
    assert _typed("stand", "String", "p") == "stand" and _typed(True, "Boolean", "p") == "true"
    with pytest.raises(OspExportError,
                       match="p is an Enumeration: OSP's initial values are Real, Integer, Boolean, String"):
        _typed(1, "Enumeration", "p")


def _same_outputs(after: dict, before: dict) -> None:
    assert list(after) == list(before)
    np.testing.assert_array_equal(list(after.values()), list(before.values()))  # bit-identical, NaN = NaN


def test_outputs_in_initialisation_mode_are_those_the_initialised_fmu_gives(fmus):
    """Outputs are initial unknowns (initial="calculated"): in initialisation mode the FMU
    computes them from the values set so far (FMI 2.0), as libcosim expects when it propagates
    initial values before any FMU exits. Oracles: the heave's analytic velocity, the drop
    height, and the outputs after fmi2ExitInitializationMode."""
    deck = Slave(fmus["PlatformMotion"]).setup(**{"z.amplitude": 0.05, "z.period": 2.0})
    assert deck.get("platform.vz") == pytest.approx(0.05 * 2 * math.pi / 2.0, rel=1e-15)
    before = deck.outputs()
    deck.start()
    _same_outputs(deck.outputs(), before)
    flier = Slave(fmus["Flier"]).setup()
    z_demo = flier.get("base.z")
    flier.set("initial.height", 0.2)  # read again: computed anew from the values set now
    assert flier.get("base.z") - z_demo == pytest.approx(0.2 - DEMO_DROP_HEIGHT, abs=1e-12)
    before = flier.outputs()
    flier.start()
    _same_outputs(flier.outputs(), before)
    for s in (deck, flier):
        s.fmu.terminate()
        s.fmu.freeInstance()


def test_an_initialisation_the_fmu_refuses_is_an_error_with_its_reason_not_a_dead_host(fmus, tmp_path):
    """friction.kinetic > friction.static: the flier refuses fmi2ExitInitializationMode. The fmpy
    master raises CaseError with the FMU's reason; libcosim throws inside a worker thread of its
    initialisation, which ends its process (std::terminate), so run_in_libcosim runs it in a
    child and raises RuntimeError with libcosim's message (the FMU's reason)."""
    path = tmp_path / "case.toml"
    path.write_text(f'stop_time = 0.01\nstep = 0.001\n[[fmu]]\nname = "flier"\npath = "{fmus["Flier"]}"\n'
                    '[fmu.parameters]\n"friction.static" = 0.3\n"friction.kinetic" = 0.4\n')
    reason = "friction.kinetic = 0.4 exceeds friction.static = 0.3"
    with pytest.raises(CaseError, match=reason):
        run_case(path, progress=False)
    with pytest.raises(RuntimeError, match=f"libcosim ended its process .*Model error: .*{reason}"):
        run_in_libcosim(export_osp(path, out_dir=tmp_path), progress=False, log_level="FATAL")


@pytest.mark.slow
def test_the_cli_runs_the_master_in_libcosims_initialisation(fmus, tmp_path):
    """`flier cosim CASE --initialization rounds` is run_case(..., initialization="rounds"): the
    boat's first rows equal, and unlike the default's (the boat starts loaded)."""
    case = CASES / "boat_two_way.toml"
    run = subprocess.run([sys.executable, "-m", "co_sim.cli", "cosim", case, "--stop-time", "0.002", "--quiet",
                          "--initialization", "rounds", "--out", tmp_path], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    rows = np.genfromtxt(tmp_path / "results.csv", delimiter=",", names=True, deletechars="")
    for scheme, same in (("rounds", True), ("ordered", False)):
        ref = columns(run_case(case, stop_time=0.002, progress=False, initialization=scheme))
        written = rows["boat.platform.az"][1:]  # the CSV's 12 significant digits
        assert np.allclose(written, ref["boat.platform.az"], rtol=1e-11, atol=0) == same, scheme
    bad = subprocess.run([sys.executable, "-m", "co_sim.cli", "cosim", case, "--initialization", "iterated"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "give one of ordered, rounds" in bad.stderr
