"""The FMUs through fmpy: validation, the interface contract, stepping, state, bad input."""
import subprocess
import sys

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from flier_model.cosim import CoSimFlier
from flier_model.models import paper_humanoid
from flier_model.models.paper_humanoid import DEMO_DROP_HEIGHT, DEMO_POSTURE

FMUS = ("Flier", "Bioloid", "PlatformMotion", "ShipDeck", "Boat", "Posture")
PAPER_CONTACT = {"friction.model": 0}  # the paper's no-slip soles, as the library's demonstration


class Slave:
    """A small fmpy wrapper: variables by name, messages collected."""

    def __init__(self, path, name="inst"):
        self.md = read_model_description(str(path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.dir = extract(str(path))
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.messages = []
        self.fmu.instantiate(loggingOn=True)
        self.t = 0.0

    def setup(self, **params):
        """Into initialisation mode, with these parameters (and inputs) set."""
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for k, v in params.items():
            self.set(k, v)
        return self

    def start(self):
        self.fmu.exitInitializationMode()
        self.t = 0.0
        return self

    def init(self, **params):
        return self.setup(**params).start()

    def set(self, name, value):
        v = self.vars[name]
        if v.type == "Integer":
            self.fmu.setInteger([v.valueReference], [int(value)])
        else:
            self.fmu.setReal([v.valueReference], [float(value)])

    def get(self, name):
        v = self.vars[name]
        return (self.fmu.getInteger if v.type == "Integer" else self.fmu.getReal)([v.valueReference])[0]

    def outputs(self):
        names = [n for n, v in self.vars.items() if v.causality == "output"]
        return {n: self.get(n) for n in names}

    def step(self, h):
        self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=h)
        self.t += h

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def same(a: dict, b: dict) -> bool:
    """Bit-identical outputs, NaN equal to NaN."""
    return a.keys() == b.keys() and all(a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]) for k in a)


def test_every_fmu_validates_and_declares_its_capabilities(fmus):
    assert set(fmus) == set(FMUS)
    for name, path in fmus.items():
        assert validate_fmu(str(path)) == [], name
        md = read_model_description(str(path))
        cs = md.coSimulation
        assert cs.canHandleVariableCommunicationStepSize and cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
        outputs = [v for v in md.modelVariables if v.causality == "output"]
        assert len(md.initialUnknowns) == len(outputs) == len(md.outputs)


def test_flier_interface_contract_names(fmus):
    names = {v.name for v in read_model_description(str(fmus["Flier"])).modelVariables}
    n = 18
    expected = [f"platform.{s}" for s in ("x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz", "wx", "wy", "wz",
                                          "ax", "ay", "az", "alphax", "alphay", "alphaz")]
    for j in range(1, n + 1):
        expected += [f"q_ref[{j}]", f"dq_ref[{j}]", f"tau_ff[{j}]", f"k[{j}]", f"b[{j}]", f"initial.q[{j}]",
                     f"initial.dq[{j}]", f"q[{j}]", f"dq[{j}]", f"tau[{j}]"]
    expected += ["initial.height", "initial.x", "initial.y", "initial.yaw", "support", "restitution",
                 "base.x", "base.y", "base.z", "base.roll", "base.pitch", "base.yaw",
                 "com.x", "com.y", "com.z", "com.vx", "com.vy", "com.vz", "zmp.x", "zmp.y", "cop.x", "cop.y",
                 "impacts", "impact.time", "impulse.x", "impulse.y", "impulse.z", "energy.kinetic", "energy.potential"]
    for foot in ("right_foot", "left_foot"):
        expected += [f"{foot}.{s}" for s in ("contact", "m", "fx", "fy", "fz", "tx", "ty", "tz", "rotation")]
    expected += [f"platform_wrench.{s}" for s in ("fx", "fy", "fz", "tx", "ty", "tz")]
    assert not set(expected) - names


def _drop_events(path, steps):
    """Run Flier.fmu through the steps; return the exact event times and the state at 0.5 and 1.0 s."""
    s = Slave(path).init(**PAPER_CONTACT)
    events, states, seen = [], {}, 0
    for h in steps:
        s.step(h)
        if s.get("events") != seen:
            seen = s.get("events")
            events.append(s.get("event.time"))
        for tc in (0.5, 1.0):
            if abs(s.t - tc) < 1e-12:
                states[tc] = np.array([s.get("base.z"), s.get("base.roll"), s.get("q[6]"), s.get("zmp.x")])
    s.close()
    return events, states


def test_events_and_states_do_not_depend_on_the_communication_step(fmus):
    t_end = 1.12
    fine = [0.001] * int(round(t_end / 0.001))
    coarse = [0.01] * int(round(t_end / 0.01))
    rng = np.random.default_rng(3)
    varying = []
    while sum(varying) < 0.5 - 1e-12:
        varying.append(min(float(rng.uniform(0.0005, 0.02)), 0.5 - sum(varying)))
    varying += [0.02] * 25 + [0.004] * int(round((t_end - 1.0) / 0.004))
    ref_events, ref_states = _drop_events(fmus["Flier"], fine)
    assert len(ref_events) == 2  # the impact at 0.145 s and the edge at 0.710 s
    for steps in (coarse, varying):
        events, states = _drop_events(fmus["Flier"], steps)
        assert len(events) == len(ref_events)
        assert max(abs(a - b) for a, b in zip(events, ref_events)) < 1e-9
        for tc in (0.5, 1.0):
            assert np.max(np.abs(states[tc] - ref_states[tc])) < 1e-7


POSITIONS = {f"base.{a}" for a in ("x", "y", "z", "roll", "pitch", "yaw")} | {f"com.{a}" for a in "xyz"}


@pytest.mark.slow
def test_fmu_reproduces_the_library(fmus):
    """Flier.fmu through fmpy against flier_model's own continuous run of the same case (the
    paper demonstration) and against the library's co-simulation core stepped in-process."""
    from flier_model.scenarios import scenario
    library = scenario("paper-drop").run(dt=0.001, t_end=0.8, progress=False)
    core = CoSimFlier(paper_humanoid(q_reference=DEMO_POSTURE), initial_height=DEMO_DROP_HEIGHT, support=1)
    assert core.set("friction.model", 0)
    assert core.initialize(0.0) == []
    s = Slave(fmus["Flier"]).init(**PAPER_CONTACT)
    compared = 0
    for row in library.rows[1:]:
        assert core.step(s.t, 0.001) == []
        s.step(0.001)
        out = s.outputs()
        for name, ref in row.items():
            if name == "t" or name not in out or ref != ref:
                continue
            # positions to 1e-9; rates, torques and reactions to 1e-7 relative: the restarts at
            # communication points differ at the integrator's tolerance (rtol 1e-10), which the
            # light, fast swinging foot amplifies in its ankle rate (measured worst: tau[14],
            # 2.2e-8 relative; everything else below 4e-9)
            position = name.startswith("q[") or name in POSITIONS
            tol = 1e-9 if position else 1e-7 * max(1.0, abs(ref))
            assert abs(out[name] - ref) < tol, (row["t"], name, out[name] - ref)
            compared += 1
        assert same({k: core.get(k) for k in out}, out)
    assert compared > 50000
    s.close()


def test_state_get_set_and_serialisation_are_bit_identical_and_reset_restarts(fmus):
    s = Slave(fmus["Flier"]).init()
    initial = s.outputs()
    for _ in range(160):
        s.step(0.001)  # past the impact
    state = s.fmu.getFMUstate()
    t = s.t
    for _ in range(20):
        s.step(0.002)
    first = s.outputs()
    s.fmu.setFMUstate(state)
    s.t = t
    for _ in range(20):
        s.step(0.002)
    assert same(s.outputs(), first)
    blob = s.fmu.serializeFMUstate(state)
    s.fmu.setFMUstate(s.fmu.deSerializeFMUstate(blob))
    s.t = t
    for _ in range(20):
        s.step(0.002)
    assert same(s.outputs(), first)
    s.fmu.reset()
    s.init()
    assert same(s.outputs(), initial)
    s.close()


def test_instances_are_independent(fmus):
    a, b = Slave(fmus["Flier"], "a").init(), Slave(fmus["Flier"], "b").init(**{"initial.height": 0.2})
    for _ in range(100):
        a.step(0.001)
    assert b.get("base.z") == pytest.approx(a.get("base.z") - 0.1034 + 0.2 + 0.5 * 9.81 * 0.1 ** 2, abs=1e-9)
    c = Slave(fmus["Flier"], "c").init()
    for _ in range(100):
        c.step(0.001)
    assert same(c.outputs(), a.outputs())
    for x in (a, b, c):
        x.close()


@pytest.mark.parametrize("name, value, message", [
    ("platform.z", float("nan"), "platform.z = nan was refused: not finite"),
    ("q_ref[3]", float("inf"), "q_ref[3] = inf was refused: not finite"),
])
def test_a_bad_input_is_refused_with_a_message_and_blocks_steps_until_fixed(fmus, name, value, message, capfd):
    """Inputs while stepping (parameters: tests/test_misuse.py): the setter returns fmi2Error,
    every step returns fmi2Discard with the reason until a good value is set."""
    s = Slave(fmus["Flier"]).init()
    s.step(0.001)
    with pytest.raises(FMICallException, match="error"):
        s.set(name, value)
    with pytest.raises(FMICallException, match="discard"):
        s.fmu.doStep(currentCommunicationPoint=s.t, communicationStepSize=0.001)
    assert message in capfd.readouterr().out
    other = Slave(fmus["Flier"], "other").init()  # the host and other instances keep working
    other.step(0.001)
    assert other.get("base.z") > 1.0
    other.close()
    s.set(name, 0.0)
    s.step(0.001)
    assert s.get("base.z") > 1.0
    s.close()


def test_bad_step_sizes_and_wrong_order_are_refused(fmus, capfd):
    s = Slave(fmus["Flier"])
    with pytest.raises(FMICallException, match="error"):
        s.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.001)  # before initialisation
    assert "fmi2DoStep is not allowed in instantiated" in capfd.readouterr().out
    s.init()
    for h in (0.0, -0.001, float("nan")):
        with pytest.raises(FMICallException, match="discard"):
            s.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=h)
        assert "must be finite and > 0" in capfd.readouterr().out
    s.step(0.001)  # still works after refusing
    assert s.get("base.z") > 1.0
    s.close()


def test_flier_fmu_runs_from_its_packed_sources(fmus, tmp_path):
    """In a fresh interpreter that cannot see the project (no working tree on the path, the
    editable install's finder removed), Flier.fmu imports flier_model from its resources."""
    script = f"""
import sys
sys.meta_path = [f for f in sys.meta_path if "editable" not in repr(f).lower()]
sys.path = [p for p in sys.path if p not in ("", {str(fmus['Flier'].parent.parent)!r}) and "__editable__" not in p]
sys.path_importer_cache.clear()
import importlib.util
if importlib.util.find_spec("flier_model") is not None:
    raise SystemExit("the project is still importable: the test would prove nothing")
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
path = {str(fmus['Flier'])!r}
md = read_model_description(path)
vr = {{v.name: v.valueReference for v in md.modelVariables}}
d = extract(path)
fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="x")
fmu.instantiate()
fmu.setupExperiment(startTime=0.0)
fmu.enterInitializationMode()
fmu.exitInitializationMode()
for k in range(150):
    fmu.doStep(currentCommunicationPoint=k * 0.001, communicationStepSize=0.001)
print("IMPACT", fmu.getReal([vr["impact.time"]])[0])
print("FROM", sys.modules["flier_model"].__file__.startswith(str(d)))
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "FROM True" in proc.stdout
    assert abs(float(proc.stdout.split("IMPACT")[1].split()[0]) - 0.145191357) < 1e-9


def test_a_late_parameter_is_refused_without_blocking_and_a_failed_step_keeps_the_state():
    core = CoSimFlier(paper_humanoid(q_reference=DEMO_POSTURE), initial_height=DEMO_DROP_HEIGHT, support=1)
    assert core.initialize(0.0) == []
    assert not core.set("k[1]", 5.0) and "before initialisation" in core.refusal
    for k in range(14):
        assert core.step(0.01 * k, 0.01) == []  # not blocked
    before = core.get_state()

    def fail_after_the_event():  # the impact at 0.145 s is applied, then the step fails
        raise RuntimeError("injected failure")

    core.sim.automaton.stop_if_stuck = fail_after_the_event
    problems = core.step(0.14, 0.01)
    assert problems and "injected failure" in problems[0]
    after = core.get_state()
    assert after["sim"]["t"] == before["sim"]["t"] == pytest.approx(0.14)
    assert np.array_equal(after["sim"]["v"], before["sim"]["v"]) and len(after["sim"]["events"]) == 0
