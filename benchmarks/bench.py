"""The speed benchmark of issue 10 (a script, never a timed test): targets B1-B5 as ratios
measured side by side in one run, best of N repetitions (the machine is shared: timings are
noisy, so every target is a ratio of two things measured in the same run, interleaved).

    make bench                                   # installs mujoco, builds the FMUs, runs this
    python benchmarks/bench.py [--quick] [--only B1,B3] [--repeat N] [--b2-seconds S]

The FMUs are built from this tree into a temporary folder first (`fmu_src/build.py`), so the
FMU and the library run the same code (`--fmu-dir DIR` uses FMUs built already).

B1  The paper demonstration (`co_sim/cases/paper_drop.toml`: Flier.fmu with friction.model = 0,
    the paper's no-slip soles, its stop time 1.2 s) through fmpy at 1 ms communication steps
    (one doStep per step, no getReal: MuJoCo's side reads nothing either), wall time per
    simulated second, against MuJoCo stepping the same humanoid at a 1 ms time step (one
    mj_step call per step from Python, as a master steps). MuJoCo is made fair thus
    (benchmarks/mujoco_humanoid.py): the same model (the URDF the flier exports, loaded by
    MuJoCo's URDF importer, free joint on the trunk, the massless inter-axis links bounded to
    1e-6 kg); the same initial state (the scenario's q, v, mapped joint by joint by name: the
    drop of 0.1034 m, the demonstration posture); the same PD law (22) as one position
    actuator per joint with kp = k, kv = b (Table 3 gains, ctrl = q_ref, no limits); a box of
    the sole's size (0.24 x 0.10 m, lower face on the sole) on the right foot on a plane (the
    demonstration's support is under the right sole only; every other geom is dropped); the
    same duration; gravity 9.81; integrator implicitfast (MuJoCo's advice for velocity-dependent
    actuator forces; Euler is printed beside it). Ratio = flier / MuJoCo, target <= 1.5
    (moonshot <= 1).
B2  The humanoid standing on ShipDeck.fmu in sea state 5 (`co_sim/cases/ship_sea_state_5.toml`)
    at 10 ms communication steps, friction.model = 1 (stick/slip soles) and the FMU's soft
    contact (Hunt-Crossley spheres on every link, always on in the FMU; soft.soles = 0, its
    default: the soles stay rigid, with Coulomb friction), through the project's
    master (`co_sim.master.run_case`, outputs of every FMU read at every step, results.csv
    written), shortened to --b2-seconds. Real-time factor = simulated s / wall s of the
    stepping: (T - h) / (wall(T) - wall(h)), the run of one step h taking the instantiation
    and initialisation away; the whole run's T / wall(T) is printed beside it. Target >= 20
    (moonshot 50).
B3  Work-precision: (i) the free-fall touch-down instant of the demonstration's drop against
    sqrt(2 h / g) = 0.1452 s (h = 0.1034 m, the right sole level; each side simulates to 2 ms
    past it, the least that shows MuJoCo's 2 ms step its contact, so the flier's impact and 2 ms
    of contact are in its time); (ii) the energy drift over 1 s of flight (10 m above the ground, gravity
    on) with the joints swinging (1 rad/s alternating signs at the start) on conservative
    springs (the PD law with b = 0, k = Table 3, about the demonstration posture): error =
    max |E(t) - E(0)| / E_swing over 100 samples, E = kinetic + m g z_com + sum k/2 (q -
    q_ref)^2, E_swing = E_kin(0) (24.9 J; the fall exchanges about 3.4 kJ of potential energy,
    so an integrator that is not exact for a free fall shows it). The flier: the library's
    Simulator at Settings.rtol from 1e-3 to 1e-12 (atol = rtol / 10). MuJoCo: time steps from
    2 ms down to 1 us for Euler, implicitfast and RK4; its touch-down instant is the first step
    end at which the sole's lowest corner is at or below the plane ("step"), or linearly
    interpolated between the two step ends around it ("interp", a post-processing MuJoCo does
    not do itself); energy from MuJoCo's own data.energy (joint springs as joint stiffness).
    Drake (benchmarks/drake_humanoid.py, when pydrake is installed): a discrete MultibodyPlant with
    the SAP solver, the PD law as its implicit PD actuators, time steps from 2 ms down to 10 us
    (first order: finer steps cost more than the table's levels need), the touch-down instant as
    MuJoCo's, energy as the flier's from Drake's kinetic and potential energy and the springs'.
    For each error level 1e-3, 1e-4, 1e-6: the wall time of the cheapest setting in the sweep
    that reaches it ("not reached" when none does); MuJoCo timed by mj_step with nstep (its
    cheapest way), the flier by one Simulator.advance call (accuracy and timing in separate
    runs, so sampling is not timed on either side). A method's sweep stops once it has reached
    1e-6 (after at least 3 settings). No target: informative.
Errors beside the speeds: B1's and B4's sides their final torso mass centre and joint angles
    against the library at rtol 1e-12 (REFERENCE_RTOL); B2's rows their final base pose and
    velocities and joint angles against the same B2 run at tolerance 1e-12 (one untimed run
    first; its platform hold the default, so the third-order hold's row differs by the hold too).
B4  The FMU's cost over the bare library on the same case: the FMU timing of B1 against
    `scenario("paper-drop").run(dt=1e-3, t_end=1.2)` with the FMU's soft contact (spheres on every
    link, `cosim.soft_contact_of` with the FMU's default parameters: the FMU always has them), the
    library recording every output at every 1 ms, as the FMU computes its outputs at every step.
    Target <= 1.1.
B5  One MII run of the controlled man (`co_sim/cases/mii_human_sea_state_5.toml`: the 1.80 m,
    80 kg man, ShipDeck.fmu -> Human.fmu <-> Posture.fmu through the master, sea state 5), a
    10-minute exposure (quick: 0.1 min) as `flier mii` runs it: its wall against issue 18's 30 s.
    One run, no repetition (it is long).
"""
from __future__ import annotations

import argparse
import contextlib
import functools
import importlib.metadata
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tomllib

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

# the flier's package first, from this tree (a loaded FMU then uses the same modules)
from tqdm import tqdm  # noqa: E402 - a dependency of the package

import flier_model  # noqa: E402, F401 - first, from this tree (after the sys.path lines above)
from flier_model.spatial import GRAVITY  # noqa: E402

PAPER_CASE = ROOT / "co_sim" / "cases" / "paper_drop.toml"
SHIP_CASE = ROOT / "co_sim" / "cases" / "ship_sea_state_5.toml"
LEVELS = (1e-3, 1e-4, 1e-6)
TARGETS = {"B1": ("<=", 1.5, 1.0), "B2": (">=", 20.0, 50.0), "B4": ("<=", 1.1, None)}


def progress(iterable=None, **kw):
    kw.setdefault("leave", False)
    kw.setdefault("file", sys.stderr)
    kw.setdefault("mininterval", 0.5)
    kw.setdefault("dynamic_ncols", True)
    kw.setdefault("disable", not sys.stderr.isatty())
    return tqdm(iterable, **kw)


def note(text: str) -> None:
    print(text, flush=True)


# -- the machine -------------------------------------------------------------------------------
def machine() -> list[str]:
    cpu = platform.processor() or "?"
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(line.split(":", 1)[1].strip() for line in fh if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    try:
        load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        load = "?"
    versions = [f"Python {platform.python_version()}"]
    for package, module in (("numpy", "numpy"), ("scipy", "scipy"), ("pin", "pinocchio"), ("fmpy", "fmpy"),
                            ("pythonfmu", "pythonfmu"), ("mujoco", "mujoco"), ("drake", "pydrake")):
        try:
            versions.append(f"{package} {importlib.metadata.version(package)}")
        except importlib.metadata.PackageNotFoundError:  # e.g. a conda build: its module's own version
            try:
                versions.append(f"{module} {__import__(module).__version__}")
            except Exception:  # noqa: BLE001 - a missing package is reported, not fatal
                versions.append(f"{package} (not installed)")
    try:
        commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=False).stdout.strip()
        commit += " (with uncommitted changes)" if dirty else ""
    except (OSError, subprocess.CalledProcessError):
        commit = "?"
    return [f"machine: {cpu}, {os.cpu_count()} cores, load average {load} ({platform.system()} {platform.machine()})",
            "versions: " + ", ".join(versions),
            f"flier: {ROOT} at {commit}"]


def have_mujoco() -> bool:
    try:
        import mujoco  # noqa: F401
        return True
    except ImportError:
        return False


def have_drake() -> bool:
    try:
        import pydrake  # noqa: F401
        return True
    except ImportError:
        return False


# -- FMUs ---------------------------------------------------------------------------------------
def build_fmus(dest: Path) -> Path:
    from fmu_src.build import build_all
    build_all(dest)
    return dest


class Slave:
    """An FMU instance through fmpy, parameters set by name (scalars of a case file)."""

    def __init__(self, path: Path, parameters: dict, stop: float):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(path))
        self.unzip = extract(str(path))
        self.vars = {v.name: v for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName="bench")
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0, stopTime=stop)
        self.fmu.enterInitializationMode()
        for name, value in parameters.items():
            v = self.vars[name]
            if v.type == "Real":
                self.fmu.setReal([v.valueReference], [float(value)])
            else:
                self.fmu.setInteger([v.valueReference], [int(value)])
        self.fmu.exitInitializationMode()

    def real(self, name: str) -> float:
        return self.fmu.getReal([self.vars[name].valueReference])[0]

    def integer(self, name: str) -> int:
        return self.fmu.getInteger([self.vars[name].valueReference])[0]

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.unzip, ignore_errors=True)


def paper_case() -> dict:
    case = tomllib.loads(PAPER_CASE.read_text())
    (flier,) = [f for f in case["fmu"] if Path(f["path"]).stem == "Flier"]
    params = dict(flier.get("parameters", {}))
    assert all(isinstance(v, (int, float)) for v in params.values()), "the paper case has scalar parameters"
    return {"stop": float(case["stop_time"]), "step": float(case["step"]), "parameters": params}


# -- B1 / B4 --------------------------------------------------------------------------------------
def time_fmu_paper_drop(fmu_dir: Path, seconds: float, step: float, parameters: dict) -> tuple[float, dict]:
    slave = Slave(fmu_dir / "Flier.fmu", parameters, seconds)
    n = round(seconds / step)
    do_step = slave.fmu.doStep
    bar = progress(total=n, desc="B1 Flier.fmu", unit="step")
    from fmpy.fmi1 import FMICallException

    reached, stopped = seconds, None
    start = time.perf_counter()
    for k in range(n):
        try:
            do_step(currentCommunicationPoint=k * step, communicationStepSize=step)
        except FMICallException as exc:  # a refused step: time what was simulated, and say so
            reached, stopped = k * step, str(exc)
            break
        if k % 50 == 49:
            bar.update(50)
    wall = time.perf_counter() - start
    bar.close()
    info = {"impacts": slave.integer("impacts"), "events": slave.integer("events"), "z": slave.real("base.z"),
            "stopped": stopped and f"the FMU refused the step at t = {reached:g} s ({stopped})",
            "pose": np.array([slave.real(name)
                              for name in pose_names(sum(1 for name in slave.vars if name.startswith("q[")))])}
    slave.close()
    if reached <= 0:
        raise RuntimeError(info["stopped"])
    return wall / reached, info


def pose_names(n: int) -> list[str]:
    """The outputs B1's error compares at the end: the torso mass centre (m) and the joint angles (rad)."""
    return ["base.x", "base.y", "base.z", *(f"q[{j}]" for j in range(1, n + 1))]


def paper_drop_as_fmu():
    """B1's case in the library: the demonstration with the soft contact Flier.fmu always has (its
    spheres on every link and its default law), so the FMU and the library do the same physics."""
    from dataclasses import replace

    from flier_model.cosim import CoSimFlier, soft_contact_of
    from flier_model.scenarios import scenario

    s = scenario("paper-drop")
    return replace(s, soft=soft_contact_of(s.model, CoSimFlier(s.model).values))


def time_library_paper_drop(seconds: float, step: float) -> tuple[float, dict]:
    s = paper_drop_as_fmu()
    start = time.perf_counter()
    result = s.run(dt=step, t_end=seconds, progress=False)
    wall = time.perf_counter() - start
    impacts = [e for e in result.events if e.kind == "impact"]
    z = result.column("base.z")[-1] if hasattr(result, "column") else float("nan")
    return wall / seconds, {"impacts": len(result.impacts), "events": len(result.events), "z": float(z),
                            "first_impact": impacts[0].t if impacts else None,
                            "pose": np.array([result.column(name)[-1] for name in pose_names(s.model.n)])}


REFERENCE_RTOL = 1e-12  # B1's and B2's error: each side's final pose against a run at this tolerance


def reference_paper_drop(seconds: float) -> np.ndarray:
    """The final pose (pose_names) of B1's case simulated by the library at REFERENCE_RTOL (untimed)."""
    from flier_model.results import snapshot
    from flier_model.simulator import Settings

    s = paper_drop_as_fmu()
    sim = s.simulator(Settings(rtol=REFERENCE_RTOL, atol=REFERENCE_RTOL / 10))
    sim.advance(seconds)
    snap = snapshot(s.model, s.model.pin_model.createData(), sim.reached(), sim.contacts, sim.soft)
    return np.array([snap[name] for name in pose_names(s.model.n)])


def mujoco_paper_drop(seconds: float, step: float, integrator: str) -> tuple[float, dict]:
    from mujoco_humanoid import MujocoHumanoid

    from flier_model.scenarios import scenario

    s = scenario("paper-drop")
    h = MujocoHumanoid(s.model, timestep=step, integrator=integrator, colliding_soles=["right_foot"])
    h.set_state(s.q, s.v)
    mj, model, data = h.mj, h.model, h.data
    n = round(seconds / step)
    start = time.perf_counter()
    for _ in range(n):
        mj.mj_step(model, data)
    wall = time.perf_counter() - start
    # the torso mass centre, as the flier's base.x, y, z outputs
    mj.mj_kinematics(model, data)
    com = data.xipos[model.body("trunk").id]
    return wall / seconds, {"z": float(com[2]), "pose": np.concatenate([com, data.qpos[h.qadr]])}


def warm_up() -> float:
    """An untimed short demonstration (flight, impact, contact) through the library: imports,
    and whatever the code builds or caches on first use (a compiled kernel, say), happen here
    and not inside the first timed run."""
    from flier_model.scenarios import scenario

    start = time.perf_counter()
    scenario("paper-drop").run(dt=1e-3, t_end=0.16, progress=False)
    return time.perf_counter() - start


def kernel_state() -> str:
    """Whether the flier runs a compiled kernel (flier_model.kernel, issue 10) or pure Python."""
    try:
        from flier_model import kernel
    except ImportError:
        return "pure Python (no flier_model.kernel)"
    from flier_model.simulator import Settings

    setting = getattr(Settings(), "kernel", "?")
    try:
        path = kernel.load_library()
    except Exception as exc:  # noqa: BLE001 - reported, the reference then runs
        return f"compiled kernel unavailable, the Python reference runs (Settings.kernel = {setting!r}; {exc})"
    return f"compiled kernel loaded (Settings.kernel = {setting!r}{'; ' + str(path) if path else ''})"


def bench_b1_b4(fmu_dir: Path, seconds: float, repeat: int, parts: set, mujoco_ok: bool) -> dict:
    case = paper_case()
    seconds = min(seconds, case["stop"])
    step = case["step"]
    note(f"\nwarm-up (untimed): 0.16 s of the demonstration through the library in {warm_up():.2f} s; "
         f"flier evaluation: {kernel_state()}")
    runs: dict[str, list] = {"fmu": [], "lib": [], "mj": [], "mj_euler": []}
    infos: dict[str, dict] = {}
    for _ in progress(range(repeat), desc="B1/B4 repetitions"):  # interleaved: each repetition runs every side
        value, infos["fmu"] = time_fmu_paper_drop(fmu_dir, seconds, step, case["parameters"])
        runs["fmu"].append(value)
        if "B4" in parts:
            value, infos["lib"] = time_library_paper_drop(seconds, step)
            runs["lib"].append(value)
        if "B1" in parts and mujoco_ok:
            value, infos["mj"] = mujoco_paper_drop(seconds, step, "implicitfast")
            runs["mj"].append(value)
            value, infos["mj_euler"] = mujoco_paper_drop(seconds, step, "Euler")
            runs["mj_euler"].append(value)
    best = {k: min(v) for k, v in runs.items() if v}
    reference = reference_paper_drop(seconds)
    errors = {k: float(np.max(np.abs(info["pose"] - reference))) for k, info in infos.items()}
    note(f"\nB1/B4: the paper demonstration, {seconds:g} s simulated at {step * 1e3:g} ms steps, best of {repeat} "
         "(wall s per simulated s; all runs: " + "; ".join(f"{k} " + " ".join(f"{x:.4g}" for x in v)
                                                         for k, v in runs.items() if v) + ")")
    note(f"  error: the final torso mass centre (m) and joint angles (rad) against the library at rtol "
         f"{REFERENCE_RTOL:g}, the largest difference (MuJoCo's includes its soft contact's model difference)")
    f = infos["fmu"]
    note(f"  Flier.fmu via fmpy       {best['fmu']:10.4f}   {f['impacts']} impacts, {f['events']} events, "
         f"torso CoM z at the end {f['z']:.4f} m, error {errors['fmu']:.1e}"
         + (f"; {f['stopped']}" if f["stopped"] else ""))
    if "lib" in best:
        lib = infos["lib"]
        first = "none" if lib["first_impact"] is None else format(lib["first_impact"], ".9f")
        note(f"  library run(dt=1e-3)     {best['lib']:10.4f}   {lib['impacts']} impacts, {lib['events']} events, "
             f"first impact {first} s, torso CoM z at the end {lib['z']:.4f} m, error {errors['lib']:.1e}")
    if "mj" in best:
        note(f"  MuJoCo implicitfast 1 ms {best['mj']:10.5f}   torso CoM z at the end {infos['mj']['z']:.4f} m, "
             f"error {errors['mj']:.1e}")
        note(f"  MuJoCo Euler 1 ms        {best['mj_euler']:10.5f}   "
             f"torso CoM z at the end {infos['mj_euler']['z']:.4f} m, error {errors['mj_euler']:.1e}")
    elif "B1" in parts:
        note("  MuJoCo is not installed (pip install 'mujoco>=3.2'): B1 not measured")
    if "B1" in parts:
        b1_floor(seconds, best.get("mj"))
    return {"best": best, "seconds": seconds, "errors": errors}


@contextlib.contextmanager
def counted_evaluations():
    """Counts the right-hand-side evaluations of every Simulator in this process (the FMUs
    loaded here use this tree's modules), Python's and the kernel stepper's, while the block
    runs: yields a one-element list. A ROS34PW2 step's are its nfev (its right-hand side may
    be an Evaluator's rate bound before the block: counted there, not twice)."""
    from flier_model.evaluator import Evaluator
    from flier_model.integrators import RosenbrockW
    from flier_model.kernel.stepper import KernelDOP853, KernelRosenbrockW

    count = [0]
    in_rosenbrock = [0]  # depth: a kernel ROS34PW2 step may fall back to the Python one inside it
    rhs, native_step, native_dense = Evaluator.rate, KernelDOP853._step_impl, KernelDOP853._dense_output_impl
    rosenbrock_steps = {cls: cls.__dict__["_step_impl"] for cls in (RosenbrockW, KernelRosenbrockW)}

    def counted(self, t, y):
        count[0] += not in_rosenbrock[0]
        return rhs(self, t, y)

    def counted_step(self):  # the kernel's own steps evaluate in C++, not through Evaluator.rate
        before = self.nfev
        result = native_step(self)
        if self._extra_ready:
            count[0] += self.nfev - before
        return result

    def counted_dense(self):  # the extra stages, in C++ when the kernel took the step
        before, native = self.nfev, self._extra_ready
        result = native_dense(self)
        if native and self._extra_ready:
            count[0] += self.nfev - before
        return result

    def counted_rosenbrock(step):
        def counted_rosenbrock_step(self):
            before = self.nfev
            in_rosenbrock[0] += 1
            try:
                return step(self)
            finally:
                in_rosenbrock[0] -= 1
                if not in_rosenbrock[0]:
                    count[0] += self.nfev - before
        return counted_rosenbrock_step

    Evaluator.rate, KernelDOP853._step_impl, KernelDOP853._dense_output_impl = counted, counted_step, counted_dense
    for cls, step in rosenbrock_steps.items():
        cls._step_impl = counted_rosenbrock(step)
    try:
        yield count
    finally:
        Evaluator.rate, KernelDOP853._step_impl, KernelDOP853._dense_output_impl = rhs, native_step, native_dense
        for cls, step in rosenbrock_steps.items():
            cls._step_impl = step


@functools.lru_cache(maxsize=None)  # a 0.3 s run each time otherwise; every floor line asks
def contact_kernel_times() -> tuple[float, float]:
    """C++ microseconds per call of crba + nonLinearEffects alone and of the whole kernel
    evaluation, for the paper humanoid in full-sole contact (the demonstration at t = 0.3 s)."""
    from flier_model.kernel import KernelUnavailable
    from flier_model.scenarios import scenario

    sim = scenario("paper-drop").simulator()
    sim.advance(0.3)
    if sim.current().source != "kernel":  # the evaluation also packs the kernel's last input
        raise KernelUnavailable("the kernel does not cover the contact state")
    return sim.evaluator.kernel.time_last_input()


def floor_lines(evaluations_per_s: float, verdict) -> str:
    """The wall time per simulated second that `evaluations_per_s` cost at the least, each with
    `verdict(floor)` (what that floor means for the target) in brackets."""
    from flier_model.kernel import KernelUnavailable

    try:
        dyn_us, eval_us = contact_kernel_times()
    except KernelUnavailable as exc:
        return f"{evaluations_per_s:.0f} evaluations per simulated s; kernel not timed ({exc})"
    parts = []
    for label, us in (("crba + nle alone", dyn_us), ("the whole kernel evaluation", eval_us)):
        floor = evaluations_per_s * us * 1e-6
        parts.append(f"{label} {us:.1f} us -> >= {floor:.4f} s/s ({verdict(floor)})")
    return f"{evaluations_per_s:.0f} evaluations per simulated s; " + "; ".join(parts)


def b1_floor(seconds: float, mujoco: float | None) -> None:
    """B1's floor: what this method costs at the least, whatever is compiled. The error-controlled
    DOP853 needs N evaluations per simulated second (counted), and every evaluation computes at
    least the mass matrix and the velocity bias (crba + nonLinearEffects, timed in C++): N times
    that is a lower bound on the wall time per simulated second of any implementation of this
    integration, before contact rows, events or FMI calls."""
    from flier_model.scenarios import scenario
    from flier_model.simulator import Settings

    note("  B1 floor (the flier's DOP853, evaluations counted; per-evaluation costs timed in C++):")
    verdict = (lambda floor: f"ratio to MuJoCo >= {floor / mujoco:.1f}") if mujoco else (lambda floor: "no MuJoCo")
    for rtol in (1e-10, 1e-6):
        with counted_evaluations() as count:
            scenario("paper-drop").simulator(Settings(rtol=rtol, atol=rtol / 10)).advance(seconds)
        note(f"    rtol {rtol:g}{' (default)' if rtol == 1e-10 else ''}: "
             + floor_lines(count[0] / seconds, verdict))


# -- B5 -------------------------------------------------------------------------------------------
MII_CASE = ROOT / "co_sim" / "cases" / "mii_human_sea_state_5.toml"
B5_TARGET = 30.0   # s of wall for a 10-minute exposure (issue 18)


# B5 also with these person keys (tolerance, the third-order platform hold): docs/speed.md
B5_FAST = {"tolerance": 1e-6, "platform_hold": 3}


def bench_b5(minutes: float, numerics: dict | None = None) -> dict:
    """B5: the controlled man's MII run over `minutes` of sea, timed whole (FMU builds excluded:
    the study's FMUs are built from this tree into build/, as `flier build` does, and a 0.6 s run
    first builds and caches Human.fmu); `numerics`: MiiCase fields over the case's (B5_FAST)."""
    from co_sim.mii import DEFAULT_FMU, load_mii_case, run_mii

    build_fmus(DEFAULT_FMU.parent)
    case = load_mii_case(MII_CASE)
    for key, value in (numerics or {}).items():
        setattr(case, key, value)
    case.duration = 0.6
    run_mii(case, progress=False)   # warm-up: builds build/humans/ once
    case.duration = 60.0 * minutes
    start = time.perf_counter()
    report = run_mii(case, progress=sys.stderr.isatty())
    wall = time.perf_counter() - start
    sim = report.simulated
    what = f", {', '.join(f'{k} = {v}' for k, v in numerics.items())}" if numerics else ""
    note(f"\nB5: {MII_CASE.name}{what}, {minutes:g} min of sea: wall {wall:.1f} s ({wall / case.duration:.2f} s per "
         f"simulated s), {len(sim.miis)} MIIs, re-stood {len(sim.stands) - 1} times, observed {sim.observed:g} s")
    return {"wall": wall, "seconds": case.duration}


# -- B2 -------------------------------------------------------------------------------------------
B2_LOOSE_TOLERANCE = 1e-6  # B2 also at this case tolerance (README "Speed": the coupling's own error is larger)


def ship_case(fmu_dir: Path, step: float, tolerance: float | None = None, flier: dict | None = None) -> dict:
    """The ship case of B2 from `fmu_dir`'s FMUs, with Flier.fmu's parameters `flier` over its own."""
    case = tomllib.loads(SHIP_CASE.read_text())
    case["step"] = step
    if tolerance is not None:
        case["tolerance"] = tolerance
    for spec in case["fmu"]:
        spec["path"] = str(fmu_dir / Path(spec["path"]).name)
        if Path(spec["path"]).stem == "Flier":
            spec.setdefault("parameters", {})["friction.model"] = 1
            spec["parameters"].update(flier or {})
    case["_file"] = str(SHIP_CASE)
    return case


# B2 with Flier.fmu's linearly implicit integrator and the platform's third-order hold (its
# parameters `integrator` and `platform.hold`; docs/integrators.md)
B2_IMPLICIT = {"integrator": 1, "platform.hold": 3}


def bench_b2(fmu_dir: Path, seconds: float, repeat: int, step: float = 0.01, tolerance: float | None = None,
             flier: dict | None = None) -> dict:
    from co_sim.master import run_case

    case = ship_case(fmu_dir, step, tolerance, flier)
    full, short, last = [], [], None
    with tempfile.TemporaryDirectory(prefix="flier_bench_b2_") as out:
        run_case(case, stop_time=step, progress=False)  # warm-up, untimed (first-use builds and caches)
        for r in progress(range(repeat), desc="B2 repetitions"):
            start = time.perf_counter()
            run_case(case, stop_time=step, out_dir=Path(out) / f"short{r}", progress=False)
            short.append(time.perf_counter() - start)
            start = time.perf_counter()
            with counted_evaluations() as count:
                last = run_case(case, stop_time=seconds, out_dir=Path(out) / f"full{r}", progress=sys.stderr.isatty())
            full.append(time.perf_counter() - start)
    reached = last.rows[-1][0]
    col = {name: i for i, name in enumerate(last.columns)}

    def final(name):
        return last.rows[-1][col[name]] if name in col else float("nan")

    slipping = sum(1 for row in last.rows if any(row[col[c]] for c in col if c.endswith(".slip")))
    whole = reached / min(full)
    stepping = min(full) - min(short)
    # a run too short to tell its stepping from the one-step run's noise (--quick) gets the whole run's factor
    steady = (reached - step) / stepping if stepping > 0.2 * min(full) else whole
    note(f"\nB2: standing on ShipDeck.fmu, sea state 5, {step * 1e3:g} ms steps, friction.model = 1, soft contact on, "
         f"through co_sim.master.run_case, {seconds:g} s, best of {repeat}, "
         f"tolerance {'the default 1e-10' if tolerance is None else f'{tolerance:g}'}"
         + (f", Flier.fmu {', '.join(f'{k} = {v}' for k, v in flier.items())}" if flier else ""))
    note(f"  wall {min(full):.2f} s for the run (all: {' '.join(f'{x:.2f}' for x in full)}), "
         f"{min(short):.2f} s for one step (instantiation and initialisation)")
    note(f"  {'completed' if last.completed else 'NOT completed'}: {last.message}; reached t = {reached:g} s; "
         f"{int(final('flier.events'))} events, {int(final('flier.impacts'))} impacts, rows with a slipping sole "
         f"{slipping}/{len(last.rows)}, fallen {int(final('flier.fallen'))}, "
         f"soft contacts {int(final('flier.soft.contacts'))}")
    note(f"  real-time factor of the stepping {steady:.4f}x (whole run {whole:.4f}x"
         + ("" if stepping > 0.2 * min(full) else "; the run too short to time its stepping apart") + "); "
         f"wall per simulated s {1 / steady:.2f} s")
    note("  B2 floor (the evaluations of the last run, counted; per-evaluation costs timed in C++): "
         + floor_lines(count[0] / reached, lambda floor: f"real-time factor <= {1 / floor:.0f}x"))
    names = [n for n in last.columns if n.startswith(("flier.base.", "flier.q["))]
    return {"rtf": steady, "whole": whole, "completed": last.completed, "reached": reached,
            "state": np.array([final(n) for n in names]), "evaluations": count[0] / reached}


def dop853_real_stability_bound() -> float:
    """The negative real z where DOP853's stability function R(z) = 1 + z b^T (I - z A)^-1 1
    first leaves |R| <= 1 (from scipy's own tableau): h |lambda| must stay below it for a real
    eigenvalue lambda."""
    from scipy.integrate._ivp import dop853_coefficients as tableau

    A, b = tableau.A[:12, :12], tableau.B
    z = np.linspace(-0.01, -12.0, 12000)
    R = np.array([1 + x * b @ np.linalg.solve(np.eye(12) - x * A, np.ones(12)) for x in z])
    return float(-z[np.argmax(np.abs(R) > 1.0)])


def b2_library_flier(step: float, ship: bool, tolerance: float | None = None, integrator: str = "dop853",
                     hold: int = 2):
    """B2's flier as the library's CoSimFlier with the ship case's parameters (as
    fmu_src/Flier.py makes it), and ShipDeck's core with the case's sea (ship=True; else still
    ground), initialised at t = 0 (at `tolerance`; None: the FMU's default) with `integrator`
    (Settings.integrator) and `platform.hold` = hold, and stepped for 0.5 s; returns (flier, ship
    or None, a function that steps both n times)."""
    from co_sim.master import load_case
    from flier_model.cosim import CoSimFlier
    from flier_model.models import paper_humanoid
    from flier_model.models.paper_humanoid import DEMO_POSTURE
    from flier_model.platforms import ShipDeck
    from flier_model.simulator import Settings

    case = load_case(SHIP_CASE)
    specs = {Path(f["path"]).stem: f for f in case["fmu"]}
    flier = CoSimFlier(paper_humanoid(q_reference=DEMO_POSTURE), settings=Settings(integrator=integrator))
    deck = ShipDeck() if ship else None
    for core, spec in ((flier, specs["Flier"]), (deck, specs["ShipDeck"])):
        for name, value in (spec["parameters"].items() if core is not None else ()):
            if not core.set(name, value):
                raise RuntimeError(f"B2's library flier: {core.refusal}")
    if not flier.set("platform.hold", hold):
        raise RuntimeError(f"B2's library flier: {flier.refusal}")
    if deck is not None and deck.initialize(0.0):
        raise RuntimeError(f"B2's library flier: {deck.problems}")

    def feed(t):
        for name, value in (deck.signals(t).items() if deck is not None else ()):
            flier.set(name, value)

    feed(0.0)
    if (tolerance is not None and flier.set_tolerance(tolerance)) or flier.initialize(0.0):
        raise RuntimeError(f"B2's library flier: {flier.problems}")

    def advance(n):
        for _ in range(n):
            t = flier.sim.t
            if deck is not None:
                deck.step(t, step)
            flier.step(t, step)
            feed(t + step)

    advance(round(0.5 / step))
    return flier, deck, advance


def b2_implicit(step: float, seconds: float = 1.0, tolerance: float = B2_LOOSE_TOLERANCE) -> None:
    """B2's body on the ship deck in the library (CoSimFlier and ShipDeck's core, no FMI), 1 s
    at `tolerance` with DOP853 (the kernel's steps) and with scipy's implicit Radau and BDF in
    its place (Python evaluations, Jacobians by differences): their evaluations per simulated
    second, wall, and the final pose's difference from DOP853's."""
    from scipy.integrate import BDF, Radau

    import flier_model.event_integrator as event_integrator

    note(f"  B2's body in the library, {seconds:g} s at tolerance {tolerance:g}, other integrators in DOP853's place:")
    base = None
    for name, method in (("DOP853 (kernel)", None), ("Radau", Radau), ("BDF", BDF)):
        dop853 = event_integrator.INTEGRATORS["dop853"]
        if method is not None:
            class Scipy(dop853):  # the method in DOP853's place, events and all
                @staticmethod
                def _make_solver(problem, t0, y0, t_bound, m=method, **o):
                    return m(problem.rhs, t0, y0, t_bound, **o)

                def state(self):  # the FMU core's rollback copy holds DOP853's fields
                    return None
            event_integrator.INTEGRATORS["dop853"] = Scipy
        try:
            flier, _, advance = b2_library_flier(step, ship=True, tolerance=tolerance)
            with counted_evaluations() as count:
                start = time.perf_counter()
                advance(round(seconds / step))
                wall = time.perf_counter() - start
        finally:
            event_integrator.INTEGRATORS["dop853"] = dop853
        pose = np.concatenate([flier.sim.q[:3], flier.sim.q[7:]])
        base = pose if base is None else base
        note(f"    {name:16s} {count[0] / seconds:8.0f} evaluations per simulated s, wall {wall / seconds:.2f} s/s, "
             f"final pose {np.max(np.abs(pose - base)):.1e} from DOP853's")


def b2_rosenbrock(step: float, seconds: float = 1.0, repeat: int = 1, quick: bool = False) -> None:
    """B2's body in the library (as b2_implicit) with Settings.integrator dop853, rosenbrock
    (ROS34PW2, flier_model/integrators) and auto, on the deck (with its second- and third-order
    hold, `platform.hold`: "h2", "h3") and on still ground, at the default tolerance and at
    B2_LOOSE_TOLERANCE (quick: the deck at the latter only): evaluations
    and wall per simulated second (best of `repeat`, interleaved), the ratios to DOP853's, and
    the final pose's difference from DOP853's."""
    note(f"  B2's body in the library, {seconds:g} s, Settings.integrator (evaluations, wall per simulated s; "
         f"ratio = DOP853 / this; best of {repeat}):")
    cases = [(True, B2_LOOSE_TOLERANCE, 2), (True, B2_LOOSE_TOLERANCE, 3)] if quick else [
        (ship, tolerance, hold) for ship in (True, False) for tolerance in (None, B2_LOOSE_TOLERANCE)
        for hold in ((2, 3) if ship else (2,))]  # the platform's hold (`platform.hold`): only the deck moves
    for ship, tolerance, hold in cases:
        runs: dict[str, list] = {}
        # ROS34PW2 alone at the default tolerance: its order-3 steps there cost about 15 times
        # DOP853's wall, so it runs a tenth of the span (its pose then against DOP853's there)
        span = {kind: seconds / 10 if kind == "rosenbrock" and tolerance is None else seconds
                for kind in ("dop853", "rosenbrock", "auto")}
        for _ in range(repeat):
            for kind in ("dop853", "rosenbrock", "auto"):
                flier, _, advance = b2_library_flier(step, ship=ship, tolerance=tolerance, integrator=kind, hold=hold)
                with counted_evaluations() as count:
                    start = time.perf_counter()
                    advance(round(span[kind] / step))
                    wall = time.perf_counter() - start
                pose = np.concatenate([flier.sim.q[:3], flier.sim.q[7:]])
                events = len(flier.sim.events)
                if kind == "dop853" and span["rosenbrock"] < seconds:
                    flier, _, advance = b2_library_flier(step, ship=ship, tolerance=tolerance, hold=hold)
                    advance(round(span["rosenbrock"] / step))
                    runs["dop853 short"] = np.concatenate([flier.sim.q[:3], flier.sim.q[7:]])
                best = runs.get(kind)
                runs[kind] = [min(wall, best[0]) if best else wall, count[0] / span[kind], pose, events]
        base = runs["dop853"]
        where = f"deck SS5 h{hold}" if ship else "still ground"
        for kind in ("dop853", "rosenbrock", "auto"):
            wall, per_s, pose, events = runs[kind]
            ref = runs["dop853 short"] if span[kind] < seconds else base[2]
            note(f"    {where:15s} tol {'1e-10' if tolerance is None else format(tolerance, 'g'):5s} {kind:10s} "
                 f"{per_s:7.0f} ev/s ({base[1] / per_s:5.2f}x)  wall {wall / span[kind]:6.3f} s/s "
                 f"({base[0] / seconds / (wall / span[kind]):5.2f}x)  pose {np.max(np.abs(pose - ref)):.1e} from "
                 f"DOP853's, {events} events" + (f" ({span[kind]:g} s)" if span[kind] < seconds else ""))


def resting_on_spheres_rosenbrock(seconds: float = 0.1, tolerance: float = B2_LOOSE_TOLERANCE) -> None:
    """The paper humanoid standing in the ship case's stand posture on compliant soles (their
    corner spheres carry it: the fastest eigenvalue about -41,000 1/s), settled 0.3 s, then
    `seconds` with DOP853 and with ROS34PW2 from the same state: evaluations and wall per
    simulated second, the final pose's difference."""
    from dataclasses import replace

    from flier_model.models import paper_humanoid
    from flier_model.models.paper_humanoid import STAND_POSTURE
    from flier_model.objects import ContactObject
    from flier_model.simulator import Settings, Simulator, place_on_object
    from flier_model.soft_contact import SoftContact

    model = paper_humanoid(q_reference=STAND_POSTURE)
    obj = ContactObject.ground()
    q, v = place_on_object(model, obj, height=0.0)
    sim = Simulator(model, obj, q, v, soft=SoftContact.of_model(model), compliant_soles=frozenset({0, 1}),
                    settings=Settings(rtol=tolerance, atol=tolerance / 10))
    sim.advance(0.3)
    state = {**sim.get_state(), "segment": None}
    base = None
    note(f"  standing on compliant soles (the spheres carry it), {seconds:g} s at tolerance {tolerance:g}:")
    for kind in ("dop853", "rosenbrock"):
        sim.settings = replace(sim.settings, integrator=kind)
        sim.set_state(state)
        with counted_evaluations() as count:
            start = time.perf_counter()
            sim.advance(sim.t + seconds)
            wall = time.perf_counter() - start
        pose = np.concatenate([sim.q[:3], sim.q[7:]])
        base = pose if base is None else base
        note(f"    {kind:10s} {count[0] / seconds:8.0f} ev/s  wall {wall / seconds:6.2f} s/s  "
             f"pose {np.max(np.abs(pose - base)):.1e} from DOP853's")


def b2_window_profile(step: float, windows: int = 100, integrator: str = "rosenbrock",
                      tolerance: float = B2_LOOSE_TOLERANCE) -> None:
    """Where the microseconds of one 10 ms window of B2's body in the library go: cProfile of
    `windows` windows on the deck, the functions with the most own time, per window."""
    import cProfile
    import pstats

    flier, _, advance = b2_library_flier(step, ship=True, tolerance=tolerance, integrator=integrator)
    profile = cProfile.Profile()
    start = time.perf_counter()
    profile.enable()
    advance(windows)
    profile.disable()
    wall = time.perf_counter() - start
    stats = pstats.Stats(profile)
    rows = sorted(((v[2], v[3], v[1], k) for k, v in stats.stats.items()), reverse=True)[:14]
    note(f"  one window of B2's body ({integrator}, tolerance {tolerance:g}): {wall / windows * 1e6:.0f} us of wall "
         f"(profiled; own time per window, cumulative, calls per window):")
    for own, cumulative, calls, (path, line, name) in rows:
        note(f"    {own / windows * 1e6:8.0f} us own {cumulative / windows * 1e6:8.0f} us cum {calls / windows:7.1f} "
             f"x  {Path(path).name}:{line} {name}")


def b2_stability_floor(step: float) -> None:
    """What any error-controlled explicit Runge-Kutta step of DOP853 costs on B2's body at the
    least: its standing state's fastest eigenvalue (the right-hand side's Jacobian by central
    differences, on still ground after 0.5 s) bounds every step to h <= bound / |lambda|
    whatever the tolerance; 12 evaluations a step (11 stages and the end's, scipy's DOP853)."""
    flier, _, _ = b2_library_flier(step, ship=False)
    sim = flier.sim
    y, t = np.concatenate([sim.q, sim.v]), sim.t
    eps, n = 1e-7, y.size
    rhs = sim.evaluator.rate
    J = np.column_stack([(rhs(t, y + eps * e) - rhs(t, y - eps * e)) / (2 * eps) for e in np.eye(n)])
    w, V = np.linalg.eig(J)
    fastest = int(np.argmax(np.abs(w)))
    lam, nq = w[fastest], sim.q.size
    joints = np.argsort(-np.abs(V[nq + 6:, fastest]))[:3] + 1  # the joint velocities that carry the mode
    bound = dop853_real_stability_bound()
    h_max = bound / abs(lam)
    evaluations = 12 / h_max
    others = sorted(w, key=abs, reverse=True)[1:5]
    note(f"  B2 stability floor: the standing body's fastest eigenvalue {lam.real:.0f}{lam.imag:+.0f}j 1/s "
         f"(the next: {', '.join(f'{x.real:.0f}{x.imag:+.0f}j' for x in others)}) "
         f"(mostly joints {', '.join(map(str, joints))}); DOP853 is stable for h |lambda| <= {bound:.2f}, so every "
         f"step is <= {h_max * 1e3:.2f} ms at any tolerance: >= {evaluations:.0f} evaluations per simulated s; "
         + floor_lines(evaluations, lambda floor: f"real-time factor <= {1 / floor:.0f}x").split("; ", 1)[1])


# -- B3 -------------------------------------------------------------------------------------------
@dataclass
class Point:
    setting: str
    error: float
    wall: float


@dataclass
class Method:
    name: str
    points: list = field(default_factory=list)

    def reach(self, level: float):
        """The cheapest setting whose error is within `level` (None: none is)."""
        within = [p for p in self.points if p.error <= level]
        return min(within, key=lambda p: p.wall) if within else None


def _timed(fn, repeat: int, enough: float = 3.0) -> float:
    """Best of `repeat` runs, fewer once `enough` seconds are spent (a long run is less noisy)."""
    best, spent = math.inf, 0.0
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        took = time.perf_counter() - start
        best, spent = min(best, took), spent + took
        if spent > enough:
            break
    return best


def _sweep(method: Method, settings, run, label: str) -> Method:
    for i, setting in enumerate(progress(settings, desc=f"B3 {label}")):
        point = run(setting)
        method.points.append(point)
        if i >= 2 and point.error <= min(LEVELS):
            break
    return method


TOUCH_MARGIN = 0.002  # s simulated past the analytic touch-down (0.1452 s): MuJoCo's largest step
FLIGHT_SPAN = 1.0  # s of flight in the energy runs


def flier_rtols(quick: bool):
    return [1e-4, 1e-8] if quick else [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-12]


def mujoco_steps(quick: bool):
    return [1e-3, 1e-4] if quick else [2e-3, 1e-3, 5e-4, 2e-4, 1e-4, 5e-5, 2e-5, 1e-5, 5e-6, 2e-6, 1e-6]


def drake_steps(quick: bool):
    return [1e-3, 1e-4] if quick else [2e-3, 1e-3, 5e-4, 2e-4, 1e-4, 5e-5, 2e-5, 1e-5]


def touch_instants(advance, lowest_z, now, steps: int) -> tuple[float, float]:
    """(the first step end with the sole at or below the ground, the instant linearly
    interpolated between the two step ends around it), stepping by `advance()` at most `steps`
    times; inf when it does not touch."""
    z_prev, t_prev = lowest_z(), now()
    for _ in range(steps):
        advance()
        z = lowest_z()
        if z <= 0.0:
            return now(), t_prev + (now() - t_prev) * z_prev / (z_prev - z)
        z_prev, t_prev = z, now()
    return math.inf, math.inf


def touchdown_setup():
    from flier_model.models.paper_humanoid import DEMO_DROP_HEIGHT
    from flier_model.scenarios import scenario

    s = scenario("paper-drop")
    return s, math.sqrt(2 * DEMO_DROP_HEIGHT / GRAVITY)


def b3_touchdown(quick: bool, repeat: int, mujoco_ok: bool, drake_ok: bool) -> list[Method]:
    from flier_model.simulator import Settings, Simulator

    s, exact = touchdown_setup()
    span = exact + TOUCH_MARGIN

    def flier(rtol):
        settings = Settings(rtol=rtol, atol=rtol / 10)

        def run():
            sim = Simulator(s.model, s.obj, s.q, s.v, reference=s.reference, settings=settings)
            sim.advance(span)
            return sim
        wall, sim = math.inf, None
        for _ in range(repeat):  # the timed run is the accuracy run: nothing is sampled
            start = time.perf_counter()
            sim = run()
            wall = min(wall, time.perf_counter() - start)
        error = abs(sim.impacts[0].t - exact) if sim.impacts else math.inf
        return Point(f"rtol {rtol:.0e}", error, wall)

    methods = [_sweep(Method("flier (DOP853, events)"), flier_rtols(quick), flier, "touch-down, flier")]
    if drake_ok:
        methods += drake_touchdown(quick, repeat, s, exact, span)
    if not mujoco_ok:
        return methods
    from mujoco_humanoid import MujocoHumanoid

    for integrator in ("Euler", "implicitfast", "RK4"):
        step_m, interp_m = Method(f"MuJoCo {integrator}, step"), Method(f"MuJoCo {integrator}, interp")
        for i, dt in enumerate(progress(mujoco_steps(quick), desc=f"B3 touch-down, MuJoCo {integrator}")):
            h = MujocoHumanoid(s.model, timestep=dt, integrator=integrator, colliding_soles=["right_foot"])
            n = math.ceil(span / dt - 1e-9)
            h.set_state(s.q, s.v)
            wall = _timed(lambda h=h, n=n: (h.set_state(s.q, s.v), h.step(n)), repeat)
            # accuracy (untimed): step ends around the touch-down, the sole's height at each
            h.set_state(s.q, s.v)
            mj, model, data = h.mj, h.model, h.data
            skip = max(int((exact - 0.005) / dt), 0)
            h.step(skip)
            mj.mj_kinematics(model, data)
            t_step, t_interp = touch_instants(
                lambda: (mj.mj_step(model, data), mj.mj_kinematics(model, data)),
                lambda: h.sole_lowest_z("right_foot"), lambda: data.time, n - skip)
            step_m.points.append(Point(f"dt {dt:.0e}", abs(t_step - exact), wall))
            interp_m.points.append(Point(f"dt {dt:.0e}", abs(t_interp - exact), wall))
            if i >= 2 and step_m.points[-1].error <= min(LEVELS):
                break
        methods += [step_m, interp_m]
    return methods


def drake_touchdown(quick: bool, repeat: int, s, exact: float, span: float) -> list[Method]:
    """B3 (i) for Drake's SAP plant: its touch-down instant as MuJoCo's (step and interpolated)."""
    from drake_humanoid import DrakeHumanoid

    step_m, interp_m = Method("Drake SAP, step"), Method("Drake SAP, interp")
    for i, dt in enumerate(progress(drake_steps(quick), desc="B3 touch-down, Drake SAP")):
        h = DrakeHumanoid(s.model, timestep=dt, colliding_soles=["right_foot"])
        n = math.ceil(span / dt - 1e-9)
        wall = _timed(lambda h=h, n=n: (h.set_state(s.q, s.v), h.step(n)), repeat)
        h.set_state(s.q, s.v)   # accuracy (untimed): step ends around the touch-down
        skip = max(int((exact - 0.005) / dt), 0)
        h.step(skip)
        t_step, t_interp = touch_instants(h.step, lambda: h.sole_lowest_z("right_foot"), lambda: h.time, n - skip)
        step_m.points.append(Point(f"dt {dt:.0e}", abs(t_step - exact), wall))
        interp_m.points.append(Point(f"dt {dt:.0e}", abs(t_interp - exact), wall))
        if i >= 2 and step_m.points[-1].error <= min(LEVELS):
            break
    return [step_m, interp_m]


def flight_setup():
    from flier_model.models import paper_humanoid
    from flier_model.models.paper_humanoid import DEMO_POSTURE
    from flier_model.objects import ContactObject
    from flier_model.simulator import place_on_object

    model = paper_humanoid(q_reference=DEMO_POSTURE)
    obj = ContactObject.ground()
    dq = np.array([(-1.0) ** i for i in range(model.n)])  # rad/s: every joint swings, alternating
    q, v = place_on_object(model, obj, height=10.0, dq=dq)
    return model, obj, q, v


def b3_energy(quick: bool, repeat: int, mujoco_ok: bool, drake_ok: bool) -> list[Method]:
    import pinocchio as pin

    from flier_model.simulator import Settings, Simulator

    model, obj, q0, v0 = flight_setup()
    span = 0.2 if quick else FLIGHT_SPAN
    pm = model.pin_model
    data = pm.createData()
    k, q_ref = np.asarray(model.k, dtype=float), np.asarray(model.q_reference, dtype=float)

    def energy(q, v):
        return (pin.computeKineticEnergy(pm, data, q, v) + pin.computePotentialEnergy(pm, data, q)
                + 0.5 * float(np.sum(k * (q[7:] - q_ref) ** 2)))

    e0 = energy(q0, v0)
    e_swing = pin.computeKineticEnergy(pm, data, q0, v0) + 0.5 * float(np.sum(k * (q0[7:] - q_ref) ** 2))
    samples = np.linspace(0, span, 101)[1:]

    def flier(rtol):
        settings = Settings(rtol=rtol, atol=rtol / 10)

        def make():
            return Simulator(model, obj, q0, v0, b=np.zeros(model.n), settings=settings)
        sim, states = make(), []
        sim.advance(span, sample_times=samples, on_sample=lambda ev: states.append((ev.q.copy(), ev.v.copy())))
        error = max(abs(energy(q, v) - e0) for q, v in states) / e_swing
        wall = _timed(lambda: make().advance(span), repeat)
        return Point(f"rtol {rtol:.0e}", error, wall)

    methods = [_sweep(Method("flier (DOP853)"), flier_rtols(quick), flier, "energy, flier")]
    if drake_ok:
        from drake_humanoid import DrakeHumanoid

        h = DrakeHumanoid(model, b=np.zeros(model.n), floor=False)
        h.set_state(q0, v0)  # the state mapping's check: the same energy from Drake's own terms
        note(f"  B3 energy: Drake's E(0) - the flier's = {h.energy() - e0:.1e} J")

        def drake(dt):
            h = DrakeHumanoid(model, timestep=dt, b=np.zeros(model.n), floor=False)
            n = round(span / dt)
            wall = _timed(lambda: (h.set_state(q0, v0), h.step(n)), repeat)
            h.set_state(q0, v0)
            chunk = max(round(span / 100 / dt), 1)
            worst, done = 0.0, 0
            while done < n:
                h.step(min(chunk, n - done))
                done += min(chunk, n - done)
                worst = max(worst, abs(h.energy() - e0))
            return Point(f"dt {dt:.0e}", worst / e_swing, wall)
        methods.append(_sweep(Method("Drake SAP"), drake_steps(quick), drake, "energy, Drake SAP"))
    if not mujoco_ok:
        return methods, f"E(0) = {e0:.3f} J, E_swing = {e_swing:.3f} J"
    from mujoco_humanoid import MujocoHumanoid

    for integrator in ("Euler", "implicitfast", "RK4"):
        def run(dt, integrator=integrator):
            h = MujocoHumanoid(model, timestep=dt, integrator=integrator, b=np.zeros(model.n), spring=True,
                               floor=False, energy=True)
            n = round(span / dt)
            wall = _timed(lambda: (h.set_state(q0, v0), h.step(n)), repeat)
            h.set_state(q0, v0)
            mj, m, d = h.mj, h.model, h.data
            start = float(d.energy.sum())
            chunk = max(round(span / 100 / dt), 1)
            worst, done = 0.0, 0
            while done < n:
                h.step(min(chunk, n - done))
                done += min(chunk, n - done)
                mj.mj_forward(m, d)  # energy of the state reached (mj_step leaves the previous one's)
                worst = max(worst, abs(float(d.energy.sum()) - start))
            return Point(f"dt {dt:.0e}", worst / e_swing, wall)
        methods.append(_sweep(Method(f"MuJoCo {integrator}"), mujoco_steps(quick), run, f"energy, MuJoCo {integrator}"))
    return methods, f"E(0) = {e0:.3f} J, E_swing = {e_swing:.3f} J"



def print_sweeps(title: str, methods: list[Method]) -> None:
    note(f"\n{title}")
    note(f"  {'method':28s} " + "  ".join(f"{'wall to ' + format(x, '.0e'):>26s}" for x in LEVELS))
    for m in methods:
        cells = []
        for level in LEVELS:
            p = m.reach(level)
            cells.append(f"{'not reached':>26s}" if p is None else f"{p.wall:9.4f} s ({p.setting:>10s})".rjust(26))
        note(f"  {m.name:28s} " + "  ".join(cells))
    note("  sweep (setting: error / wall s):")
    for m in methods:
        note(f"    {m.name:28s} " + ", ".join(f"{p.setting.split()[-1]}: {p.error:.1e}/{p.wall:.3g}" for p in m.points))


def best_of(methods: list[Method], level: float, family: str):
    """(wall, method name, point) of the cheapest setting of a family ("MuJoCo", "Drake") that
    reaches `level`, or None."""
    found = [(p.wall, m.name, p) for m in methods if m.name.startswith(family) for p in [m.reach(level)] if p]
    return min(found, key=lambda x: x[0]) if found else None


# -- the table -----------------------------------------------------------------------------------
def verdict(kind: str, value: float, target: float) -> str:
    ok = value <= target if kind == "<=" else value >= target
    return "met" if ok else "NOT met"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help="short runs, one repetition: a smoke check, not a measurement")
    parser.add_argument("--only", default="B1,B2,B3,B4,B5", help="comma-separated targets (default: all)")
    parser.add_argument("--repeat", type=int, default=None, help="repetitions, best taken (default 3; B2 2; quick 1)")
    parser.add_argument("--b2-seconds", type=float, default=None,
                        help="simulated seconds of B2 (default 2; quick 0.05)")
    parser.add_argument("--b1-seconds", type=float, default=None,
                        help="simulated seconds of B1/B4 (default the case's 1.2; quick 0.2)")
    parser.add_argument("--fmu-dir", type=Path, default=None,
                        help="use the FMUs in this folder instead of building them")
    args = parser.parse_args(argv)
    parts = {p.strip().upper() for p in args.only.split(",") if p.strip()}
    unknown = parts - {"B1", "B2", "B3", "B4", "B5"}
    if unknown:
        parser.error(f"unknown targets {sorted(unknown)}; choose from B1, B2, B3, B4, B5")
    repeat = args.repeat or (1 if args.quick else 3)
    repeat_b2 = args.repeat or (1 if args.quick else 2)
    b1_seconds = args.b1_seconds or (0.2 if args.quick else 1.2)
    b2_seconds = args.b2_seconds or (0.05 if args.quick else 2.0)
    mujoco_ok = have_mujoco()

    for line in machine():
        note(line)
    note(f"mode: {'QUICK (a smoke check: short runs, numbers not meaningful)' if args.quick else 'full'}; "
         f"targets {', '.join(sorted(parts))}; best of {repeat} (B2: {repeat_b2})")
    rows = []  # (target, what, measured, reference, ratio, target text, met)
    tmp = None
    try:
        fmu_dir = args.fmu_dir
        if fmu_dir is None and parts & {"B1", "B2", "B4"}:
            tmp = tempfile.mkdtemp(prefix="flier_bench_fmus_")
            start = time.perf_counter()
            fmu_dir = build_fmus(Path(tmp))
            note(f"FMUs built from this tree into {fmu_dir} in {time.perf_counter() - start:.1f} s")

        if parts & {"B1", "B4"}:
            b1 = bench_b1_b4(fmu_dir, b1_seconds, repeat, parts, mujoco_ok)
            r, err = b1["best"], b1["errors"]   # err: the final pose against the library at REFERENCE_RTOL
            fmu = f"{r['fmu']:.4f} s/s (error {err['fmu']:.0e})"
            if "B1" in parts:
                if "mj" in r:
                    ratio = r["fmu"] / r["mj"]
                    rows.append(("B1", "paper drop: Flier.fmu/fmpy 1 ms vs MuJoCo 1 ms", fmu,
                                 f"{r['mj']:.5f} s/s implicitfast (error {err['mj']:.0e})", f"{ratio:.1f}",
                                 "<= 1.5 (moon 1)", verdict("<=", ratio, 1.5)))
                else:
                    rows.append(("B1", "paper drop: Flier.fmu/fmpy 1 ms vs MuJoCo 1 ms", fmu,
                                 "no MuJoCo", "-", "<= 1.5 (moon 1)", "not measured"))
            if "B4" in parts:
                ratio = r["fmu"] / r["lib"]
                rows.append(("B4", "paper drop: Flier.fmu/fmpy 1 ms vs library", fmu,
                             f"{r['lib']:.4f} s/s (error {err['lib']:.0e})", f"{ratio:.3f}", "<= 1.1",
                             verdict("<=", ratio, 1.1)))

        if "B2" in parts:
            note(f"\nB2's reference (untimed): the same run at tolerance {REFERENCE_RTOL:g}; each row's error is its "
                 "final base pose and velocities and joint angles' largest difference from it (m, rad, m/s, rad/s)")
            reference = bench_b2(fmu_dir, b2_seconds, 1, tolerance=REFERENCE_RTOL)

            def b2_row(what: str, r: dict):
                same = r["state"].shape == reference["state"].shape and r["reached"] == reference["reached"]
                error = f" (error {np.max(np.abs(r['state'] - reference['state'])):.0e})" if same else ""
                rows.append(("B2", what, f"{r['rtf']:.4f}x RT{error}", "real time 1x", f"{r['rtf']:.4f}",
                             ">= 20 (moon 50)", verdict(">=", r["rtf"], 20.0)
                             + ("" if r["completed"] else f" (stopped at {r['reached']:g} s)")))
            for tolerance in (None, B2_LOOSE_TOLERANCE):
                r = bench_b2(fmu_dir, b2_seconds, repeat_b2, tolerance=tolerance)
                what = "default tolerance 1e-10" if tolerance is None else f"tolerance {tolerance:g}"
                b2_row(f"ship SS5, master, 10 ms, friction+soft, {what}", r)
            r = bench_b2(fmu_dir, b2_seconds, repeat_b2, tolerance=B2_LOOSE_TOLERANCE, flier=B2_IMPLICIT)
            b2_row(f"ship SS5 as above, tolerance {B2_LOOSE_TOLERANCE:g}, ROS34PW2, third-order hold", r)
            b2_stability_floor(0.01)
            b2_implicit(0.01, seconds=0.1 if args.quick else 1.0)
            b2_rosenbrock(0.01, seconds=0.05 if args.quick else 1.0, repeat=1 if args.quick else 2, quick=args.quick)
            if not args.quick:
                resting_on_spheres_rosenbrock()
                for kind in ("dop853", "rosenbrock"):
                    b2_window_profile(0.01, windows=100, integrator=kind)

        if "B3" in parts:
            drake_ok = have_drake()
            for name, ok, package in (("MuJoCo", mujoco_ok, "'mujoco>=3.2'"), ("Drake", drake_ok, "drake")):
                if not ok:
                    note(f"\nB3: {name} is not installed (pip install {package}): not beside the flier")
            touch = b3_touchdown(args.quick, repeat, mujoco_ok, drake_ok)
            print_sweeps(f"B3 (i): free-fall touch-down instant vs sqrt(2h/g) = {touchdown_setup()[1]:.12f} s "
                         f"(error in s; wall s of a run to {TOUCH_MARGIN * 1e3:g} ms past it)", touch)
            energy, scale = b3_energy(args.quick, repeat, mujoco_ok, drake_ok)
            print_sweeps(f"B3 (ii): energy drift over {0.2 if args.quick else FLIGHT_SPAN:g} s of flight, swinging "
                         f"joints on springs (relative to E_swing; {scale}; wall s of the run)", energy)
            for label, methods in (("touch-down", touch), ("energy", energy)):
                flier = methods[0]
                for family, ok in (("MuJoCo", mujoco_ok), ("Drake", drake_ok)):
                    for level in LEVELS:
                        p = flier.reach(level)
                        best = best_of(methods, level, family)
                        measured = "not reached" if p is None else f"{p.wall:.4f} s"
                        ref = (f"no {family}" if not ok else "not reached" if best is None else
                               f"{best[0]:.4f} s {best[1].replace(family + ' ', '')} {best[2].setting.split()[-1]}")
                        ratio = f"{p.wall / best[0]:.2f}" if p is not None and best is not None else "-"
                        rows.append(("B3", f"{label} error {level:.0e}: flier vs best {family}", measured, ref, ratio,
                                     "(none)", "info"))
        if "B5" in parts:
            minutes = 0.1 if args.quick else 10.0
            r = bench_b5(minutes)
            scaled = r["wall"] * 600.0 / r["seconds"]   # the quick run's wall scaled to 10 minutes
            rows.append(("B5", f"controlled man's MII, {minutes:g} min of sea SS5", f"{r['wall']:.1f} s",
                         f"{B5_TARGET:g} s for 10 min", f"{scaled / B5_TARGET:.1f}", "<= 1 (10 min in 30 s)",
                         verdict("<=", scaled, B5_TARGET)))
            r = bench_b5(minutes, B5_FAST)
            scaled = r["wall"] * 600.0 / r["seconds"]
            rows.append(("B5", "the same, tolerance 1e-6, third-order hold", f"{r['wall']:.1f} s",
                         f"{B5_TARGET:g} s for 10 min", f"{scaled / B5_TARGET:.1f}", "<= 1 (10 min in 30 s)",
                         verdict("<=", scaled, B5_TARGET)))
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)

    note("\nSummary (ratio = flier / reference; for B2 the real-time factor)")
    header = ("target", "what", "measured", "reference", "ratio", "target", "met")
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    line = "  ".join(f"{{:<{w}}}" for w in widths)
    note(line.format(*header))
    note(line.format(*("-" * w for w in widths)))
    for r in rows:
        note(line.format(*r))
    return 0


if __name__ == "__main__":
    sys.exit(main())
