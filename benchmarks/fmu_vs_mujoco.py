"""Benchmark (a script, not a test): the paper demonstration through fmpy at a 1 ms
communication step, next to MuJoCo stepping the same humanoid (loaded from the exported URDF,
with a floor) at a 1 ms time step, in the same run. Prints wall time per simulated second and
their ratio.

    .venv/bin/pip install mujoco      # once
    .venv/bin/python benchmarks/fmu_vs_mujoco.py [--seconds 1.2]
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def time_fmu(seconds: float, step: float = 1e-3) -> float:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from fmu_src.build import BUILD, build_all
    path = BUILD / "Flier.fmu"
    if not path.is_file():
        build_all(BUILD)
    md = read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="bench")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    variables = {v.name: v.valueReference for v in md.modelVariables}
    fmu.setInteger([variables["friction.model"]], [0])  # the paper's demonstration: no-slip soles
    fmu.exitInitializationMode()
    n = int(round(seconds / step))
    start = time.perf_counter()
    for k in range(n):
        fmu.doStep(currentCommunicationPoint=k * step, communicationStepSize=step)
    wall = time.perf_counter() - start
    fmu.terminate()
    fmu.freeInstance()
    return wall / seconds


def time_mujoco(seconds: float, step: float = 1e-3) -> float:
    import mujoco

    from flier_model.models import paper_humanoid
    from flier_model.models.paper_humanoid import GAINS_B
    spec = mujoco.MjSpec.from_string(paper_humanoid().urdf_text)
    # MuJoCo rejects moving massless bodies: the massless links between the axes of one
    # anatomical joint get a negligible mass instead.
    spec.compiler.boundmass = 1e-6
    spec.compiler.boundinertia = 1e-9
    spec.option.timestep = step
    spec.worldbody.first_body().add_freejoint()
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[5, 5, 0.1])
    hinges = [j for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_HINGE]
    for joint, b in zip(hinges, GAINS_B):  # the PD damping; the URDF has no controller
        joint.damping = [b, 0.0, 0.0]
    model = spec.compile()
    data = mujoco.MjData(model)
    data.qpos[2] = 1.53  # about the height of the drop
    n = int(round(seconds / step))
    start = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(model, data)
    return (time.perf_counter() - start) / seconds


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=1.2, help="simulated seconds (default 1.2, the demonstration)")
    args = parser.parse_args()
    cpu = next((line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name")), platform.processor())
    print(f"machine: {cpu}, {os.cpu_count()} cores, Python {platform.python_version()}")
    fmu = time_fmu(args.seconds)
    print(f"Flier.fmu through fmpy, 1 ms steps : {fmu:10.4f} s wall per simulated s")
    try:
        mj = time_mujoco(args.seconds)
    except ImportError:
        print("MuJoCo is not installed: .venv/bin/pip install mujoco")
        return 1
    print(f"MuJoCo mj_step, 1 ms time step     : {mj:10.6f} s wall per simulated s")
    print(f"ratio Flier.fmu / MuJoCo            : {fmu / mj:10.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
