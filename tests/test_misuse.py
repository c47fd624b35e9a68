"""Misuse of the FMUs through fmpy, as a careless master would: every mistake gets a message
and a non-fatal status, the instance keeps working, the host never dies.

The oracle is the FMI 2.0 contract itself (status codes, the call sequence) and the model
description the FMU publishes (its bounds and units); the host's survival is checked from the
outside, by running the misuses in a child Python process and reading its exit code.
"""
import json
import math
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
import zipfile

import pytest
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

OK, ERROR = 0, 3


class Recorder:
    """An fmpy slave whose log messages and call statuses are collected, never raised."""

    def __init__(self, path, name="inst"):
        self.md = read_model_description(str(path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=extract(str(path)),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.log = []
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, status, cat, msg: self.log.append((status, msg.decode())))
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks = cb  # keep the C callbacks alive
        self.fmu.instantiate(callbacks=cb, loggingOn=False)

    def status(self, call, *args, **kw) -> int:
        """The FMI status of a call (0 OK ... 3 error); fmpy raises on anything above warning."""
        try:
            call(*args, **kw)
            return OK
        except FMICallException as exc:
            return exc.status

    def set(self, name, value) -> int:
        v = self.vars[name]
        setter = self.fmu.setInteger if v.type == "Integer" else self.fmu.setReal
        return self.status(setter, [v.valueReference], [value])

    def get(self, name):
        v = self.vars[name]
        return (self.fmu.getInteger if v.type == "Integer" else self.fmu.getReal)([v.valueReference])[0]

    def last(self) -> str:
        return self.log[-1][1] if self.log else ""


@pytest.mark.parametrize("name, value, allowed", [
    ("k[1]", -5.0, ">= 0 N.m/rad"),
    ("support", 7, "[1, 3]"),
    ("restitution", 2.0, "[0, 1]"),
    ("initial.height", -0.2, "[0, 10] m"),
    ("initial.q[3]", math.nan, "any finite value rad"),
])
def test_a_refused_parameter_is_named_at_exit_and_at_every_step_and_a_valid_value_recovers(fmus, name, value, allowed):
    s = Recorder(fmus["Flier"])
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    assert s.set(name, value) == ERROR
    assert name in s.last() and allowed in s.last() and "keeps" in s.last()
    assert s.status(s.fmu.exitInitializationMode) == ERROR
    for text in (name, allowed, "set a valid value", "fmi2Reset", "fmi2ExitInitializationMode again"):
        assert text in s.last(), (text, s.last())
    for _ in range(2):  # every refused step says the same, not "called before initialisation"
        assert s.status(s.fmu.doStep, currentCommunicationPoint=0.0, communicationStepSize=1e-3) == ERROR
        assert name in s.last() and allowed in s.last() and "fmi2Reset" in s.last()
    good = s.vars[name].start if name != "support" else 1
    assert s.set(name, float(good) if s.vars[name].type == "Real" else int(good)) == OK
    assert s.status(s.fmu.exitInitializationMode) == OK  # the way out the message names
    assert s.status(s.fmu.doStep, currentCommunicationPoint=0.0, communicationStepSize=1e-3) == OK
    assert s.get("base.z") > 1.0
    s.fmu.terminate()
    s.fmu.freeInstance()


def test_reset_is_the_other_way_out(fmus):
    s = Recorder(fmus["Flier"])
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    s.set("k[1]", -5.0)
    assert s.status(s.fmu.exitInitializationMode) == ERROR
    s.fmu.reset()
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    s.fmu.exitInitializationMode()
    assert s.get("k[1]") == float(s.vars["k[1]"].start)
    assert s.status(s.fmu.doStep, currentCommunicationPoint=0.0, communicationStepSize=1e-3) == OK
    s.fmu.freeInstance()


def test_every_declared_bound_is_the_one_enforced(fmus):
    """At each declared min/max the FMU accepts the bound and refuses a value just beyond it."""
    for fmu_name in ("Flier", "ShipDeck", "Boat", "PlatformMotion", "Posture"):
        md = read_model_description(str(fmus[fmu_name]))
        bounded = [v for v in md.modelVariables
                   if v.causality == "parameter" and (v.min is not None or v.max is not None)]
        assert bounded, fmu_name
        s = Recorder(fmus[fmu_name])
        s.fmu.setupExperiment(startTime=0.0)
        s.fmu.enterInitializationMode()
        for v in bounded:
            for bound, beyond in ((v.min, -1), (v.max, +1)):
                if bound is None:
                    continue
                x = float(bound)
                outside = x + beyond * (1 if v.type == "Integer" else max(1e-9, 1e-9 * abs(x)))
                cast = int if v.type == "Integer" else float
                assert s.set(v.name, cast(outside)) == ERROR, (fmu_name, v.name, outside)
                assert s.set(v.name, cast(x)) == OK, (fmu_name, v.name, x)
        s.fmu.freeInstance()


def test_the_model_description_declares_bounds_and_units_with_base_units(fmus):
    flier = {v.name: v for v in read_model_description(str(fmus["Flier"])).modelVariables}
    assert (flier["support"].min, flier["support"].max) == ("1", "3")
    assert (float(flier["restitution"].min), float(flier["restitution"].max)) == (0.0, 1.0)
    assert float(flier["k[1]"].min) == 0.0 and float(flier["b[18]"].min) == 0.0
    assert float(flier["initial.height"].min) == 0.0
    # kg, m, s, rad exponents of each unit, written out here independently of the code
    expected = {"m": {"m": 1}, "rad": {"rad": 1}, "s": {"s": 1}, "m/s2": {"m": 1, "s": -2},
                "N": {"kg": 1, "m": 1, "s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2}, "J": {"kg": 1, "m": 2, "s": -2},
                "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1}, "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
                "N.s": {"kg": 1, "m": 1, "s": -1}, "N/m": {"kg": 1, "s": -2}, "N.s/m": {"kg": 1, "s": -1}}
    for name, path in fmus.items():
        with zipfile.ZipFile(path) as z:
            root = ET.fromstring(z.read("modelDescription.xml"))
        units = {u.get("name"): {k: int(e) for k, e in u.find("BaseUnit").attrib.items()}
                 for u in root.find("UnitDefinitions")}
        for unit, exponents in expected.items():
            if unit in units:
                assert units[unit] == exponents, (name, unit)
        for sv in root.find("ModelVariables"):
            typ = sv[0]
            unit = typ.get("unit")
            assert unit is None or unit in units, (name, sv.get("name"), unit)
            desc = sv.get("description") or ""
            if unit:  # the unit is an attribute; the description does not repeat it
                assert f"[{unit}]" not in desc and f"({unit})" not in desc, (name, sv.get("name"), desc)


CHILD = """
import json, sys
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
path = sys.argv[1]
md = read_model_description(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
unzip = extract(path)
def new(name):
    f = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    f.instantiate(loggingOn=False)
    return f
def status(call, *a, **k):
    try:
        call(*a, **k)
        return 0
    except FMICallException as e:
        return e.status
out = {}
"""


def run_child(body: str, fmu, timeout=300) -> tuple[int, dict, str]:
    script = CHILD + textwrap.dedent(body) + "\nprint('RESULT' + json.dumps(out))\n"
    run = subprocess.run([sys.executable, "-c", script, str(fmu)], capture_output=True, text=True, timeout=timeout)
    lines = [line for line in run.stdout.splitlines() if line.startswith("RESULT")]
    return run.returncode, json.loads(lines[-1][6:]) if lines else {}, run.stdout + run.stderr


def test_misuses_never_kill_the_instance_or_the_host(fmus):
    code, out, log = run_child("""
        f = new("a")
        out["doStep before init"] = status(f.doStep, 0.0, 1e-3)
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        out["setReal output"] = status(f.setReal, [vr["base.z"]], [1.0])
        out["setReal unknown"] = status(f.setReal, [99999], [1.0])
        out["getReal unknown"] = status(f.getReal, [99999])
        out["setReal on Integer"] = status(f.setReal, [vr["support"]], [2.0])
        out["getInteger on Real"] = status(f.getInteger, [vr["base.z"]])
        out["setBoolean"] = status(f.setBoolean, [vr["support"]], [True])
        out["setString"] = status(f.setString, [vr["support"]], ["x"])
        out["setupExperiment late"] = status(f.setupExperiment, startTime=0.0)
        out["directional derivative"] = status(f.getDirectionalDerivative, [vr["base.z"]], [vr["k[1]"]], [1.0])
        out["exit"] = status(f.exitInitializationMode)
        out["step after misuse"] = status(f.doStep, 0.0, 1e-3)
        out["base.z"] = f.getReal([vr["base.z"]])[0]
        out["parameter late"] = status(f.setReal, [vr["k[2]"]], [1.0])
        out["bad step"] = status(f.doStep, 0.0, float("nan"))
        out["wrong time"] = status(f.doStep, 5.0, 1e-3)
        out["setFMUstate NULL"] = status(f.setFMUstate, None)
        out["step again"] = status(f.doStep, 1e-3, 1e-3)
        f.terminate()
        out["step after terminate"] = status(f.doStep, 2e-3, 1e-3)
        g = new("b")  # keeps the library loaded: fmpy unloads it when its last instance is freed
        f.fmi2FreeInstance(f.component)
        # calls on the freed instance: the stale pointer goes straight to the library
        out["doStep on freed"] = status(f.fmi2DoStep, f.component, 2e-3, 1e-3, 1)
        f.fmi2FreeInstance(f.component)  # freeing twice
        g.setupExperiment(startTime=0.0); g.enterInitializationMode(); g.exitInitializationMode()
        out["new instance step"] = status(g.doStep, 0.0, 1e-3)
        g.terminate(); g.freeInstance()
    """, fmus["Flier"])
    assert code == 0, log
    assert out["base.z"] > 1.0 and out["step after misuse"] == 0 and out["step again"] == 0, out
    assert out["new instance step"] == 0 and out["exit"] == 0
    for call in ("doStep before init", "setReal output", "setReal unknown", "getReal unknown", "setReal on Integer",
                 "getInteger on Real", "setBoolean", "setString", "setupExperiment late", "directional derivative",
                 "parameter late", "setFMUstate NULL", "step after terminate", "doStep on freed"):
        assert out[call] == ERROR, (call, out[call])
    assert out["bad step"] == 2 and out["wrong time"] == 2  # fmi2Discard: that step did not happen


@pytest.mark.slow
def test_soak_200_instances_one_after_another_and_20_side_by_side(fmus):
    code, out, log = run_child("""
        for i in range(200):
            f = new(f"seq{i}")
            f.setupExperiment(startTime=0.0); f.enterInitializationMode(); f.exitInitializationMode()
            f.doStep(0.0, 1e-3)
            z = f.getReal([vr["base.z"]])[0]
            f.terminate(); f.freeInstance()
        out["sequential z"] = z
        many = [new(f"par{i}") for i in range(20)]
        for f in many:
            f.setupExperiment(startTime=0.0); f.enterInitializationMode()
            f.setReal([vr["initial.height"]], [0.2])
            f.exitInitializationMode()
        for k in range(3):
            for f in many:
                f.doStep(k * 1e-3, 1e-3)
        out["parallel z"] = [f.getReal([vr["base.z"]])[0] for f in many]
        for f in many[::2] + many[1::2]:  # freed out of order
            f.terminate(); f.freeInstance()
    """, fmus["Flier"], timeout=600)
    assert code == 0, log[-3000:]
    zs = out["parallel z"]
    assert len(zs) == 20 and max(zs) == min(zs)  # independent instances, same result
    assert zs[0] == pytest.approx(out["sequential z"] - 0.1034 + 0.2 + 9.81 * (0.001 ** 2 - 0.003 ** 2) / 2, abs=1e-9)


def test_parameters_that_contradict_each_other_are_refused_at_exit_with_both_named(fmus):
    """friction.kinetic > friction.static: each value is inside its own bounds, so the setters
    take them; fmi2ExitInitializationMode refuses and every step says why until it is fixed."""
    s = Recorder(fmus["Flier"])
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    assert s.set("friction.static", 0.3) == OK and s.set("friction.kinetic", 0.4) == OK
    assert s.status(s.fmu.exitInitializationMode) == ERROR
    assert "friction.kinetic = 0.4 exceeds friction.static = 0.3" in s.last() and "fmi2Reset" in s.last()
    assert s.status(s.fmu.doStep, currentCommunicationPoint=0.0, communicationStepSize=1e-3) == ERROR
    assert "friction.kinetic = 0.4 exceeds friction.static = 0.3" in s.last()
    assert s.set("friction.kinetic", 0.25) == OK
    assert s.status(s.fmu.exitInitializationMode) == OK
    assert s.status(s.fmu.doStep, currentCommunicationPoint=0.0, communicationStepSize=1e-3) == OK
    s.fmu.freeInstance()
