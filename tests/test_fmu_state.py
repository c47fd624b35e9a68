"""FMU state round trips through fmpy on the built Flier.fmu, each against an uninterrupted run.

An FMU state (fmi2GetFMUstate) is everything the FMU is: the simulation and the variables'
values, inputs included (FMI 2.0, 2.1.8). So after a detour with other inputs, restoring the
state must bring back the outputs and the inputs and continue bit for bit; a serialised state
must do the same in a fresh instance and in a fresh process. Bit-identical is the right
criterion: the same code on the same machine, the same arithmetic in the same order.

The last test runs the FMU from its packed sources in a process where the project is not
importable, against the library run in this process.
"""
import json
import math
import subprocess
import sys
from dataclasses import replace

import pytest
from child_host import project_hidden
from test_fmu import PAPER_CONTACT, Slave, same  # the paper demonstration with its no-slip soles

from flier_model.cosim import CoSimFlier, soft_contact_of
from flier_model.ports import PLATFORM_SIGNALS
from flier_model.scenarios import scenario

DT = 1e-3
T_CHANGE = 0.1    # the original input schedule: q_ref[5] (right hip pitch) + 0.05 rad from here on, held
HIP, HIP_CHANGE = "q_ref[5]", 0.05
T_SAVE = 0.2      # the state is taken here: full-sole contact, 55 ms after the touch-down (0.145 s)
AFTER = 100       # steps compared after T_SAVE (to 0.3 s); no input changes there
DETOUR = 50       # steps of the detour with other inputs
ROLL = {"roll.amplitude": 0.02, "roll.period": 0.4, "roll.phase": -2 * math.pi * T_SAVE / 0.4}  # 0 at T_SAVE


def original_step(s: Slave) -> None:
    """One step of the original input schedule (platform still at the world origin)."""
    if abs(s.t - T_CHANGE) < 1e-9:
        s.set(HIP, s.get(HIP) + HIP_CHANGE)
    s.step(DT)


def first_difference(got: list[dict], want: list[dict]):
    """(step, name, got, want) of the first output not bit-identical, or None."""
    for k, (a, b) in enumerate(zip(got, want)):
        if not same(a, b):
            name = next(n for n in b if not (a.get(n) == b[n] or (a.get(n) != a.get(n) and b[n] != b[n])))
            return k, name, a.get(name), b[name]
    return None if len(got) == len(want) else (min(len(got), len(want)), "length", len(got), len(want))


def continue_run(s: Slave, steps: int = AFTER) -> list[dict]:
    out = []
    for _ in range(steps):
        s.step(DT)
        out.append(s.outputs())
    return out


@pytest.fixture(scope="module")
def reference(fmus):
    """The uninterrupted run (no state calls): outputs at T_SAVE and after every later step."""
    s = Slave(fmus["Flier"], "uninterrupted").init(**PAPER_CONTACT)
    while s.t < T_SAVE - 1e-9:
        original_step(s)
    at_save = s.outputs()
    after = continue_run(s)
    s.close()
    # full-sole contact after the touch-down (a corner first, then the sole slaps flat: 4 impacts)
    assert at_save["right_foot.contact"] == 1 and at_save["impacts"] >= 1
    return at_save, after


@pytest.fixture(scope="module")
def saved(fmus, reference):
    """Another instance run the same way to T_SAVE, its state taken and serialised there."""
    s = Slave(fmus["Flier"], "saved").init(**PAPER_CONTACT)
    hip = s.get(HIP)
    while s.t < T_SAVE - 1e-9:
        original_step(s)
    state = s.fmu.getFMUstate()
    d = {"slave": s, "state": state, "blob": s.fmu.serializeFMUstate(state), "t": s.t,
         "outputs": s.outputs(), "inputs": {n: s.get(n) for n, v in s.vars.items() if v.causality == "input"}}
    assert same(d["outputs"], reference[0])  # two instances, one schedule: the same run
    assert d["inputs"][HIP] == hip + HIP_CHANGE  # the state carries a non-default input
    yield d
    s.close()


def test_restore_after_a_detour_with_other_inputs_continues_bit_identically(fmus, reference, saved):
    """Take the state, step on with other joint references and a rolling platform (the signals
    of a PlatformMotion FMU), restore: outputs and inputs are those of T_SAVE again, and the run
    continues bit-identically to the uninterrupted one, whether the master sets the original
    inputs again or leaves them to the state."""
    s, state = saved["slave"], saved["state"]
    platform = Slave(fmus["PlatformMotion"], "platform").init(**ROLL)
    while platform.t < T_SAVE - 1e-9:
        platform.step(DT)
    assert abs(platform.get("platform.roll")) < 1e-12 and platform.get("platform.wx") > 0.3  # rolls from level
    s.set("q_ref[6]", s.get("q_ref[6]") + 0.3)     # right knee
    s.set("q_ref[15]", s.get("q_ref[15]") - 0.5)   # right shoulder
    for _ in range(DETOUR):
        for name in PLATFORM_SIGNALS:
            s.set(name, platform.get(name))
        s.step(DT)
        platform.step(DT)
    detour, ref = s.outputs(), reference[1][DETOUR - 1]
    # the detour went elsewhere (else the test proves nothing): measured 0.22 rad of knee and
    # 0.015 rad of torso roll apart after 50 ms
    assert abs(detour["q[6]"] - ref["q[6]"]) > 1e-3 and abs(detour["base.roll"] - ref["base.roll"]) > 1e-4
    platform.close()

    for reset_inputs in (False, True):
        s.fmu.setFMUstate(state)
        s.t = saved["t"]
        assert same(s.outputs(), saved["outputs"])  # the outputs of T_SAVE, before any step
        assert {n: s.get(n) for n in saved["inputs"]} == saved["inputs"]  # the inputs too
        if reset_inputs:  # a master that sets its (original) inputs again before stepping
            for name, x in saved["inputs"].items():
                s.set(name, x)
        assert first_difference(continue_run(s), reference[1]) is None


def test_serialised_state_restored_into_a_fresh_instance_continues_bit_identically(fmus, reference, saved):
    """A new instance, only instantiated, given the serialised bytes: it is at T_SAVE with the
    state's inputs (q_ref[5] changed at 0.1 s, not the default) and continues as the original."""
    f = Slave(fmus["Flier"], "fresh")
    f.fmu.setFMUstate(f.fmu.deSerializeFMUstate(saved["blob"]))
    f.t = saved["t"]
    assert same(f.outputs(), saved["outputs"])
    assert {n: f.get(n) for n in saved["inputs"]} == saved["inputs"]
    assert first_difference(continue_run(f), reference[1]) is None
    f.close()


# A child interpreter in which the project is not importable (no working tree on the path, the
# editable install's finder removed): Flier.fmu must run from the sources packed in it.
HIDDEN = """
import json, math
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
path = {path!r}
md = read_model_description(path)
var = {{v.name: v for v in md.modelVariables}}
outputs = [v for v in md.modelVariables if v.causality == "output"]
d = extract(path)
fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="child")
fmu.instantiate()

def read(variables):
    return {{v.name: (fmu.getInteger if v.type == "Integer" else fmu.getReal)([v.valueReference])[0]
            for v in variables}}
"""


def run_child(fmus, tmp_path, body: str) -> dict:
    """Run HIDDEN + body in a fresh interpreter; the body writes `result` (JSON) to result.json."""
    script = project_hidden(str(fmus["Flier"].parent.parent)) + HIDDEN.format(path=str(fmus["Flier"])) + body + """
result["from_packed_sources"] = sys.modules["flier_model"].__file__.startswith(str(d))
json.dump(result, open("result.json", "w"))
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    result = json.loads((tmp_path / "result.json").read_text())
    assert result.pop("from_packed_sources") is True
    return result


def test_serialised_state_restored_in_a_fresh_process_continues_bit_identically(fmus, tmp_path, reference, saved):
    """The bytes written to a file, read by another Python process (which has only the FMU's
    packed sources) and restored into its instance: the continuation is bit-identical (floats
    cross as JSON, whose repr round-trips doubles exactly)."""
    (tmp_path / "state.bin").write_bytes(saved["blob"])
    result = run_child(fmus, tmp_path, f"""
fmu.setFMUstate(fmu.deSerializeFMUstate(open("state.bin", "rb").read()))
result = {{"restored": read(outputs), "inputs": read([var[n] for n in {list(saved['inputs'])!r}]), "after": []}}
t = {saved['t']!r}
for _ in range({AFTER}):
    fmu.doStep(currentCommunicationPoint=t, communicationStepSize={DT!r})
    t += {DT!r}
    result["after"].append(read(outputs))
""")
    assert same(result["restored"], saved["outputs"])
    assert result["inputs"] == saved["inputs"]
    assert first_difference(result["after"], reference[1]) is None


T_LIBRARY = 0.3   # s: flight, the touch-down at 0.145 s and 155 ms of full-sole contact


def test_fmu_from_its_packed_sources_in_another_process_reproduces_the_library(fmus, tmp_path):
    """Flier.fmu with its default inputs (held: a still platform, the posture's references) and
    the paper's no-slip contact (friction.model = 0, as the library's demonstration) run
    in a process that cannot import the project, against scenario("paper-drop") run by the
    library in this process with the FMU's soft contact, every output at every 1 ms for 0.3 s:
    bit-identical.

    Why bit-identical: with held inputs the FMU's communication points do not restart the
    integration (Simulator.set_inputs), so FMU and library take the same integrator steps and
    read the same dense output at the same instants, with the same code (the packed copy) and
    libraries. The communication points are therefore given as k * 1 ms exactly, the library's
    sample times: a master that adds up 1 ms steps reaches times a few ulps off (0.1 + 0.001 x
    200 != 0.3), and the outputs then differ by that (measured 1e-15 m, 7e-13 relative)."""
    steps = int(round(T_LIBRARY / DT))
    result = run_child(fmus, tmp_path, f"""
fmu.setupExperiment(startTime=0.0)
fmu.enterInitializationMode()
fmu.setInteger([var["friction.model"].valueReference], [0])
fmu.exitInitializationMode()
result = {{"rows": []}}
for k in range({steps}):
    t, t_next = k * {DT!r}, (k + 1) * {DT!r}  # the library's sample times, exactly
    fmu.doStep(currentCommunicationPoint=t, communicationStepSize=t_next - t)
    result["rows"].append(read(outputs))
""")
    drop = scenario("paper-drop")  # with the soft contact the FMU always has: the same physics
    library = replace(drop, soft=soft_contact_of(drop.model, CoSimFlier(drop.model).values)).run(
        dt=DT, t_end=T_LIBRARY, progress=False)
    assert len(library.rows) == steps + 1 and len(result["rows"]) == steps
    assert [e.kind for e in library.events] == ["impact"]
    assert result["rows"][-1]["events"] == 1 and result["rows"][-1]["event.time"] == library.events[0].t
    names = set(result["rows"][0]) & set(library.rows[0])
    assert len(names) > 90  # every output but the FMU-only ones (events, impacts, platform_wrench.*)
    # in flight the library's ZMP and CoP are NaN; the FMU's outputs stay finite (0) and say so by zmp.valid = 0
    in_flight = [math.isnan(r["zmp.x"]) for r in library.rows[1:]]
    assert any(in_flight) and [r["zmp.valid"] == 0 for r in result["rows"]] == in_flight
    rows = [{n: 0.0 if flight and n.startswith(("zmp.", "cop.")) else r[n] for n in names}
            for r, flight in zip(library.rows[1:], in_flight)]
    assert first_difference([{n: r[n] for n in names} for r in result["rows"]], rows) is None
