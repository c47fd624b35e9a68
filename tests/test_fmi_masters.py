"""What any FMI master needs from the FMUs (issue 21), through fmpy, the hosts in child processes:
every Real output finite from initialisation on, a host that exits with live instances exits 0,
the compiled kernel whatever FMU is loaded first, outputs declared independent of the inputs
(and they are), the integrator's tolerance logged and the default given explicitly the default.

Oracles: the FMI 2.0 contract (finite reals, ModelStructure's meaning of dependencies="", the
status codes), the host's exit code seen from outside, the library's own event and impact
record, and which file the process loaded its kernel from.
"""
import json
import math
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from child_host import project_hidden
from fmpy import read_model_description
from test_misuse import OK, Recorder

from flier_model.cosim import CoSimFlier
from flier_model.models import paper_humanoid
from flier_model.models.paper_humanoid import DEMO_DROP_HEIGHT, DEMO_POSTURE
from flier_model.simulator import Settings

FMUS = ("Flier", "Bioloid", "PlatformMotion", "ShipDeck", "Boat", "Posture")

# A child host that cannot import the project from the checkout: the FMUs bring their own copy.
ISOLATED = """
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

def load(path, name):
    md = read_model_description(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=name)
    fmu.instantiate()
    return md, fmu

def start(fmu):
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
"""


def run_child(script: str, fmus, tmp_path, env=None, timeout=600) -> subprocess.CompletedProcess:
    code = project_hidden(str(Path(fmus["Flier"]).parent.parent)) + ISOLATED + textwrap.dedent(script)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout,
                          cwd=tmp_path, env=env)


# -- 1. every Real output finite at every step --------------------------------------------------
FINITE = """
import json, math
paths = json.loads({paths!r})
report = {{}}
for name, path in paths.items():
    md, fmu = load(path, name)
    reals = [v for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    ints = {{v.name: v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Integer"}}
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    rows = [fmu.getReal([v.valueReference for v in reals])]  # the initial unknowns
    fmu.exitInitializationMode()
    h, steps = (0.005, 60) if name == "Flier" else (0.01, 10)
    flags = []
    for k in range(steps + 1):
        if k:
            fmu.doStep(currentCommunicationPoint=(k - 1) * h, communicationStepSize=h)
        rows.append(fmu.getReal([v.valueReference for v in reals]))
        if name == "Flier":
            counts = fmu.getInteger([ints["zmp.valid"], ints["events"], ints["impacts"]])
            named = dict(zip([v.name for v in reals], rows[-1]))
            flags.append([k * h, *counts, named["zmp.x"], named["event.time"], named["impact.time"]])
    bad = sorted({{v.name for row in rows for v, x in zip(reals, row) if not math.isfinite(x)}})
    report[name] = {{"bad": bad, "flags": flags}}
print("REPORT" + json.dumps(report))
"""


@pytest.mark.slow
def test_every_real_output_of_every_fmu_is_finite_from_initialisation_on(fmus, tmp_path):
    """The paper drop through its flight (to 0.145 s), impacts and contact (0.3 s), and every
    other FMU for 0.1 s: no Real output is ever NaN or infinite; in flight `zmp.valid` = 0 and
    the points hold 0, `event.time` and `impact.time` hold the start time while their counts are
    0, and the first impact's time is the library's (0.145191357 s, test_fmu.py)."""
    paths = json.dumps({name: str(fmus[name]) for name in FMUS})
    proc = run_child(FINITE.format(paths=paths), fmus, tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    report = json.loads(proc.stdout.split("REPORT", 1)[1])
    assert {name: r["bad"] for name, r in report.items()} == {name: [] for name in FMUS}
    flags = report["Flier"]["flags"]
    flight = [f for f in flags if f[0] < 0.145]
    assert flight and all(valid == 0 and zmp_x == 0.0 for _, valid, _, _, zmp_x, _, _ in flight)
    assert all(impact_time == 0.0 for _, _, _, impacts, _, _, impact_time in flags if impacts == 0)
    assert all(event_time == 0.0 for _, _, events, _, _, event_time, _ in flags if events == 0)
    contact = [f for f in flags if f[3] > 0]
    assert contact and all(f[1] == 1 for f in contact)
    assert abs(contact[0][6] - 0.145191357) < 1e-9


def test_the_core_says_when_the_zmp_is_defined():
    """The library's snapshot keeps NaN in flight (its result tables); the FMU core holds 0 and
    says so with zmp.valid, and gives the library's ZMP once supported."""
    core = CoSimFlier(paper_humanoid(q_reference=DEMO_POSTURE), initial_height=DEMO_DROP_HEIGHT, support=1)
    assert core.initialize(0.0) == []
    assert core.get("zmp.valid") == 0 and core.get("zmp.x") == 0.0 and core.get("impact.time") == 0.0
    for k in range(20):
        assert core.step(0.01 * k, 0.01) == []
    assert core.get("zmp.valid") == 1 and core.get("impacts") >= 1
    from flier_model.results import snapshot
    snap = snapshot(core.model, core.model.pin_model.createData(), core.sim.reached(), core.sim.contacts, core.sim.soft)
    assert core.get("zmp.x") == snap["zmp.x"] and math.isfinite(snap["zmp.x"])


# -- 2. a host that exits with live instances ----------------------------------------------------
# The exit handler of a C master (OMSimulator's): fmi2Terminate and fmi2FreeInstance on a live
# instance from the C library's atexit, after the Python host has been finalised.
LATE_EXIT_HANDLER = r"""
#include <stdio.h>
#include <stdlib.h>
typedef int (*terminate_fn)(void *);
typedef void (*free_fn)(void *);
static terminate_fn terminate_instance;
static free_fn free_instance;
static void *component;
static void late(void)
{
    int status = terminate_instance(component);
    free_instance(component);
    printf("LATE TERMINATE %d\n", status);
    fflush(stdout);
}
void arm(void *terminate, void *free, void *c)
{
    terminate_instance = (terminate_fn)terminate;
    free_instance = (free_fn)free;
    component = c;
    atexit(late);
}
"""

LIVE_AT_EXIT = """
import ctypes, sys
instances = []
for name, path in ({paths}):
    md, fmu = load(path, name)
    start(fmu)
    fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
    instances.append(fmu)
if {handler!r}:
    shim = ctypes.CDLL({handler!r})
    fmu = instances[-1]
    address = lambda f: ctypes.cast(f, ctypes.c_void_p).value
    shim.arm.argtypes = [ctypes.c_void_p] * 3
    shim.arm(address(fmu.dll.fmi2Terminate), address(fmu.dll.fmi2FreeInstance), fmu.component)
print("EXITING", len(instances), flush=True)
"""


@pytest.mark.parametrize("late_handler", [False, True], ids=["plain-exit", "c-atexit-after-finalisation"])
def test_a_host_that_exits_with_live_instances_exits_0(fmus, tmp_path, late_handler):
    """Live instances of two FMUs at exit: the host exits 0; a C exit handler that terminates and
    frees an instance after Python is finalised gets fmi2Error (3) and a line on stderr."""
    handler = ""
    if late_handler:
        compiler = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
        # the project needs a C compiler anyway (`flier build` compiles the FMI layer), so none is a failure here
        assert compiler, "no C compiler for the exit-handler shim: install gcc or set CC"
        handler = str(tmp_path / "late_exit.so")
        (tmp_path / "late_exit.c").write_text(LATE_EXIT_HANDLER)
        subprocess.run([compiler, "-shared", "-fPIC", str(tmp_path / "late_exit.c"), "-o", handler], check=True)
    paths = repr([("deck", str(fmus["PlatformMotion"])), ("flier", str(fmus["Flier"]))])
    proc = run_child(LIVE_AT_EXIT.format(paths=paths, handler=handler), fmus, tmp_path)
    assert proc.returncode == 0, (proc.returncode, proc.stdout, proc.stderr)
    assert "EXITING 2" in proc.stdout
    if late_handler:
        assert "LATE TERMINATE 3" in proc.stdout, proc.stdout + proc.stderr
        assert "fmi2Terminate (instance 'flier'): refused with fmi2Error" in proc.stderr, proc.stderr


# -- 3. the compiled kernel whatever the load order -----------------------------------------------
KERNEL_AFTER_ANOTHER_FMU = """
import sys
deck_md, deck = load({deck!r}, "deck")
md, flier = load({flier!r}, "flier")
start(deck)
start(flier)
for k in range(20):
    deck.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
    flier.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
kernel = sys.modules["flier_model.kernel"]
print("FLIER_MODEL", sys.modules["flier_model"].__file__)
print("KERNEL", kernel._LIB._name if kernel._LIB is not None else None)
print("FLIER_DIR", flier.unzipDirectory)
"""


def test_flier_after_another_fmu_runs_with_its_prebuilt_kernel_without_compiling(fmus, tmp_path):
    """PlatformMotion.fmu first (Python then imports its flier_model, which has no kernel), then
    Flier.fmu, with a fresh kernel cache and no compiler: the kernel is Flier.fmu's own."""
    bin_dir = tmp_path / "bin"  # python only: no compiler to be found on PATH
    bin_dir.mkdir()
    (bin_dir / "python").symlink_to(sys.executable)
    env = {k: v for k, v in os.environ.items() if k not in ("CC", "CXX", "FLIER_KERNEL")}
    env.update(PATH=str(bin_dir), XDG_CACHE_HOME=str(tmp_path / "cache"), HOME=str(tmp_path))
    script = KERNEL_AFTER_ANOTHER_FMU.format(deck=str(fmus["PlatformMotion"]), flier=str(fmus["Flier"]))
    proc = run_child(script, fmus, tmp_path, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = dict(line.split(" ", 1) for line in proc.stdout.splitlines() if " " in line)
    assert "not available" not in proc.stderr, proc.stderr
    assert "flier_model" in lines["FLIER_MODEL"] and not lines["FLIER_MODEL"].startswith(lines["FLIER_DIR"])
    assert lines["KERNEL"].startswith(lines["FLIER_DIR"]) and "/prebuilt/" in lines["KERNEL"], lines
    assert not (tmp_path / "cache" / "flier").exists()  # nothing compiled


# -- 4. outputs declared independent of the inputs, and they are ----------------------------------
@pytest.mark.slow
def test_outputs_declare_no_input_dependency_and_setting_inputs_after_a_step_changes_no_output(fmus):
    for name in FMUS:
        md = read_model_description(str(fmus[name]))
        knowns = {v.name for v in md.modelVariables if v.causality in ("input", "parameter")}
        assert md.outputs and all(u.dependencies == [] for u in md.outputs), name
        assert all({v.name for v in u.dependencies} == knowns for u in md.initialUnknowns), name
        s = Recorder(fmus[name])
        s.fmu.setupExperiment(startTime=0.0)
        s.fmu.enterInitializationMode()
        s.fmu.exitInitializationMode()
        for k in range(3):
            s.fmu.doStep(currentCommunicationPoint=0.01 * k, communicationStepSize=0.01)
        outputs = [v.name for v in md.modelVariables if v.causality == "output"]
        before = {n: s.get(n) for n in outputs}
        inputs = [v for v in md.modelVariables if v.causality == "input"]
        for v in inputs:
            value = 1 if v.type == "Integer" else 0.01 + 0.5 * float(v.start or 0.0)
            assert s.set(v.name, value) == OK, (name, v.name, s.last())
        assert inputs or name in ("PlatformMotion", "ShipDeck")
        assert {n: s.get(n) for n in outputs} == before, name
        s.fmu.doStep(currentCommunicationPoint=0.03, communicationStepSize=0.01)
        if inputs:  # the inputs were taken: the next step sees them
            assert {n: s.get(n) for n in outputs} != before, name


# -- 5. the tolerance ---------------------------------------------------------------------------
def test_the_default_tolerance_given_explicitly_is_the_default_to_the_bit():
    core = CoSimFlier(paper_humanoid(q_reference=DEMO_POSTURE))
    assert core.set_tolerance(Settings.rtol) is None
    assert core.settings == Settings() and core.settings.atol == 1e-11
    assert core.set_tolerance(1e-6) is None and (core.settings.rtol, core.settings.atol) == (1e-6, 1e-7)


@pytest.mark.parametrize("tolerance, words", [(None, "rtol = 1e-10, atol = 1e-11 (the default"),
                                              (1e-4, "rtol = 0.0001, atol = 1e-05 (fmi2SetupExperiment's")])
def test_the_tolerance_in_use_is_logged_at_initialisation(fmus, tolerance, words):
    s = Recorder(fmus["Flier"])
    s.fmu.setDebugLogging(loggingOn=True, categories=[])
    if tolerance is None:
        s.fmu.setupExperiment(startTime=0.0)
    else:
        s.fmu.setupExperiment(tolerance=tolerance, startTime=0.0)
    s.fmu.enterInitializationMode()
    s.fmu.exitInitializationMode()
    logged = [m for status, m in s.log if "integrator tolerance" in m]
    assert len(logged) == 1 and words in logged[0], s.log


# -- 7. a platform whose positions move without their derivatives ----------------------------------
def _deck_signals(h: float, steps: int, sea_state: dict) -> list[dict]:
    """The ShipDeck core's 18 outputs at every communication point (consistent by construction:
    analytic JONSWAP components and their derivatives)."""
    from flier_model.platforms import ShipDeck

    deck = ShipDeck()
    for name, value in sea_state.items():
        assert deck.set(name, value), deck.refusal
    assert deck.initialize(0.0) == []
    out = [dict(deck.values)]
    for k in range(steps):
        assert deck.step(k * h, h) == []
        out.append(dict(deck.values))
    return out


@pytest.mark.parametrize("h", [0.001, 0.01, 0.1])
def test_a_consistent_deck_is_never_flagged_and_one_without_derivatives_is(h):
    from flier_model.platform_consistency import inconsistencies

    rows = _deck_signals(h, int(round(3.0 / h)), {})
    assert all(inconsistencies(a, b, h) == [] for a, b in zip(rows[:-1], rows[1:]))
    frozen = [{**r, **{f"platform.{n}": 0.0 for n in ("vx", "vy", "vz", "wx", "wy", "wz", "ax", "ay", "az",
                                                       "alphax", "alphay", "alphaz")}} for r in rows]
    found = {m.split(" (", 1)[0] for a, b in zip(frozen[:-1], frozen[1:]) for m in inconsistencies(a, b, h)}
    assert found == {"the platform's position", "the platform's orientation"}


def _drive_flier(fmus, motion):
    """Flier.fmu on a platform whose inputs are motion(t) -> {input: value}, 10 steps of 0.01 s:
    the statuses of the steps and the warnings logged."""
    s = Recorder(fmus["Flier"])
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    s.fmu.exitInitializationMode()
    statuses = []
    for k in range(10):
        t = 0.01 * k
        for name, value in motion(t).items():
            assert s.set(name, value) == OK
        statuses.append(s.fmu.fmi2DoStep(s.fmu.component, t, 0.01, 1))  # the status (fmpy's doStep drops it)
    return statuses, [m for status, m in s.log if status == 1]


def heave(t, derivatives=True):
    w, amplitude = 2 * math.pi, 0.05
    out = {"platform.z": amplitude * math.sin(w * t)}
    if derivatives:
        out["platform.vz"] = amplitude * w * math.cos(w * t)
        out["platform.az"] = -amplitude * w * w * math.sin(w * t)
    return out


def roll(t):
    return {"platform.roll": 0.1 * math.sin(2 * math.pi * t)}


@pytest.mark.parametrize("motion, words", [
    (lambda t: heave(t, derivatives=False), "position (platform.x, platform.y, platform.z)"),
    (roll, "orientation (platform.roll, platform.pitch, platform.yaw)"),
])
def test_a_platform_moving_without_its_derivatives_is_warned_about_once_by_name(fmus, motion, words):
    statuses, warnings = _drive_flier(fmus, motion)
    assert len(warnings) == 1 and words in warnings[0], warnings
    assert statuses.count(1) == 1 and set(statuses) == {0, 1}  # fmi2Warning once, the steps ran


def test_a_heaving_platform_with_its_derivatives_is_not_warned_about(fmus):
    statuses, warnings = _drive_flier(fmus, heave)
    assert warnings == [] and set(statuses) == {0}


# -- 9. the small items ----------------------------------------------------------------------------
def test_an_absurd_initial_height_is_refused_with_its_range():
    from flier_model.cosim import MAX_INITIAL_HEIGHT

    core = CoSimFlier(paper_humanoid(q_reference=DEMO_POSTURE))
    assert not core.set("initial.height", 1e308)
    assert "outside its range" in core.refusal and f"{MAX_INITIAL_HEIGHT:g}" in core.refusal, core.refusal
    assert core.set("initial.height", MAX_INITIAL_HEIGHT)


@pytest.mark.parametrize("text, words", [
    ("minutes = 1\nsea_state = 9\nheading_deg = 0\n", "sea_state must be one of"),
    ("minutes = -1.0\nsea_state = 5\nheading_deg = 0\n", "minutes = -1.0 is out of range"),
])
def test_an_mii_case_message_names_the_file_and_the_problem(tmp_path, text, words):
    from co_sim.mii import load_mii_case

    case = tmp_path / "my_case.toml"
    case.write_text(text)
    with pytest.raises(ValueError) as caught:
        load_mii_case(case)
    assert str(caught.value).startswith(f"{case}: ") and words in str(caught.value), caught.value
    assert "required" not in str(caught.value)


def test_the_fmus_are_ordinary_files(fmus):
    umask = os.umask(0)
    os.umask(umask)
    for name, path in fmus.items():
        assert Path(path).stat().st_mode & 0o777 == 0o666 & ~umask, name


def test_a_human_fmu_names_its_person_and_a_rebuild_for_another_says_so(tmp_path, capsys):
    from fmu_src.build import build_human

    first = build_human(1.6, 55.0, "female", tmp_path)
    assert "female of 1.6 m and 55 kg" in read_model_description(str(first)).description
    assert capsys.readouterr().err == ""
    build_human(1.6, 55.0, "female", tmp_path)  # the same person again: nothing to say
    assert capsys.readouterr().err == ""
    second = build_human(1.8, 80.0, "male", tmp_path)
    err = capsys.readouterr().err
    assert "replacing" in err and "female of 1.6 m and 55 kg" in err and "male of 1.8 m and 80 kg" in err
    assert "male of 1.8 m and 80 kg" in read_model_description(str(second)).description


# -- 8. flier build says what it does while the kernel compiles -------------------------------------
def test_a_kernel_compile_is_announced_with_the_time_elapsed(monkeypatch, capsys):
    import time

    from flier_model.kernel import build as kernel_build
    from fmu_src.build import compile_kernel_with_progress

    def slow_compile():  # stands for the minutes of g++
        time.sleep(2.5)
        return Path("flier_kernel-test.so")

    monkeypatch.setattr(kernel_build, "find_library", lambda: None)
    assert compile_kernel_with_progress(slow_compile) == Path("flier_kernel-test.so")
    err = capsys.readouterr().err
    assert "compiling the evaluation kernel" in err and "about 4 minutes" in err
    assert "compiling the kernel: 00:02 elapsed" in err, err
    monkeypatch.setattr(kernel_build, "find_library", lambda: Path("found.so"))
    assert compile_kernel_with_progress(lambda: Path("found.so")) == Path("found.so")
    assert capsys.readouterr().err == ""  # nothing to compile: nothing said


# -- 6. a user's own pythonfmu platform, with this project's FMI layer -------------------------------
USER_DECK = '''
import math

import numpy as np  # noqa: F401 (a real deck's imports: with them pythonfmu's own binary aborted 8 of 100 exits)
import scipy.linalg  # noqa: F401
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class HeaveDeck(Fmi2Slave):
    """A deck in heave, z = amplitude sin(2 pi t / period), written as pythonfmu's docs teach."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.amplitude, self.period, self.t = 0.05, 2.0, 0.0
        self.register_variable(Real("amplitude", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("period", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        w = lambda: 2 * math.pi / self.period
        for name, f in (("platform.z", lambda: self.amplitude * math.sin(w() * self.t)),
                        ("platform.vz", lambda: self.amplitude * w() * math.cos(w() * self.t)),
                        ("platform.az", lambda: -self.amplitude * w() ** 2 * math.sin(w() * self.t))):
            self.register_variable(Real(name, causality=Fmi2Causality.output, getter=f))

    def do_step(self, current_time, step_size):
        self.t = current_time + step_size
        return True
'''

USER_HOST = """
import math, sys
md, fmu = load({path!r}, "deck")
vr = {{v.name: v.valueReference for v in md.modelVariables}}
fmu.setupExperiment(startTime=0.0)
fmu.enterInitializationMode()
fmu.setReal([vr["amplitude"]], [0.1])
fmu.exitInitializationMode()
for k in range(10):
    fmu.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
z = fmu.getReal([vr["platform.z"]])[0]
assert abs(z - 0.1 * math.sin(math.pi * 0.1)) < 1e-15, z
if {free}:
    fmu.terminate()
    fmu.freeInstance()
print("Z", z)
"""


@pytest.mark.slow
def test_a_user_platform_built_with_platform_survives_100_host_exits(fmus, tmp_path):
    """`flier build --platform deck.py` packs a pythonfmu-style class with this project's layer:
    its binary is ours, it runs (z = A sin(2 pi t / T) to round-off), and 100 hosts (child
    processes, two at a time) that exit with the instance live or freed all exit 0."""
    import zipfile
    from concurrent.futures import ThreadPoolExecutor

    script = tmp_path / "deck.py"
    script.write_text(USER_DECK)
    built = subprocess.run([sys.executable, "-m", "co_sim.cli", "build", "--platform", str(script),
                            "--dest", str(tmp_path / "out")], capture_output=True, text=True, timeout=300)
    assert built.returncode == 0, built.stdout + built.stderr
    fmu = tmp_path / "out" / "HeaveDeck.fmu"
    with zipfile.ZipFile(fmu) as z:
        binary = z.read("binaries/linux64/HeaveDeck.so")
    with zipfile.ZipFile(fmus["PlatformMotion"]) as z:
        assert binary == z.read("binaries/linux64/PlatformMotion.so")  # the project's layer, not pythonfmu's

    def host(k):
        return run_child(USER_HOST.format(path=str(fmu), free=k % 2 == 0), fmus, tmp_path, timeout=120)

    with ThreadPoolExecutor(max_workers=2) as pool:
        runs = list(pool.map(host, range(100)))
    failed = [(k, r.returncode, r.stderr[-500:]) for k, r in enumerate(runs)
              if r.returncode != 0 or "Z " not in r.stdout]
    assert failed == [], failed


# -- 10. the system description as an SSP 1.0 package ----------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("name, initialization", [("heave", "ordered"), ("boat_two_way", "rounds")])
def test_the_ssp_package_runs_in_libcosim_with_the_fmpy_masters_numbers(fmus, tmp_path, name, initialization):
    """`flier cosim --export-ssp CASE` writes SystemStructure.ssd, the FMUs and the .ssp archive;
    libcosim runs the package (FMUs, connections, parameter values and step all from it) with the
    fmpy master's numbers, to the round-off test_osp.py allows (the two-way boat in libcosim's
    initialisation, as there)."""
    pytest.importorskip("libcosimpy")
    import zipfile

    from test_osp import CASES, SAME_SCHEME, STOP, _deviation

    from co_sim.master import load_case, run_case
    from co_sim.osp import run_in_libcosim

    out = tmp_path / name
    written = subprocess.run([sys.executable, "-m", "co_sim.cli", "cosim", str(CASES / f"{name}.toml"),
                              "--export-ssp", "--out", str(out), "--stop-time", str(STOP)],
                             capture_output=True, text=True, timeout=300)
    assert written.returncode == 0, written.stdout + written.stderr
    case = load_case(CASES / f"{name}.toml")
    with zipfile.ZipFile(out / f"{name}.ssp") as z:
        assert "SystemStructure.ssd" in z.namelist()
        assert sorted(n for n in z.namelist() if n.startswith("resources/")) == sorted(
            {f"resources/{Path(spec['path']).name}" for spec in case["fmu"]})
    ssp = run_in_libcosim(out, progress=False)
    fmpy = run_case(case, stop_time=STOP, progress=False, initialization=initialization)
    worst, where = _deviation(ssp, fmpy, case)
    assert worst < SAME_SCHEME, (worst, where)
    if initialization == "rounds":  # libcosim ran its own initialisation: the master's ordered one differs
        ordered = run_case(case, stop_time=STOP, progress=False)
        assert _deviation(ssp, ordered, case)[0] > 1e-4


def test_a_user_slaves_mistakes_are_errors_with_messages_and_its_log_reaches_the_master(tmp_path, monkeypatch):
    from fmu_src.user_slave import ERROR, UserSlave

    (tmp_path / "deck.py").write_text(USER_DECK.replace("        self.t = current_time + step_size\n",
                                                        "        self.t = current_time + step_size\n"
                                                        "        self.log('stepped')\n"))
    monkeypatch.syspath_prepend(str(tmp_path))
    import deck

    s = UserSlave(deck.HeaveDeck(instance_name="deck"))
    assert s.fmi_setup_experiment(0, 0.0, 0.0, 0, 0.0) == 0 and s.fmi_do_step(0.0, 0.5, 0) == 0
    status, values = s.fmi_get("Real", [999])
    assert status == ERROR and values == [0.0]
    assert s.fmi_set("Real", [2], [1.0]) == ERROR  # platform.z is an output: no setter
    messages = s.fmi_messages()
    assert [m[2] for m in messages if m[0] == 0] == ["stepped"]
    assert [m[0] for m in messages].count(ERROR) == 2 and all("modelDescription.xml" in m[2] for m in messages if m[0])
    assert s.fmi_get("Real", [2]) == (0, [pytest.approx(0.05 * math.sin(math.pi * 0.5), abs=1e-15)])
    assert s.fmi_reset() == ERROR and "instantiate a new one" in s.fmi_messages()[-1][2]
