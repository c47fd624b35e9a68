"""Building the FMUs with pythonfmu: `flier build` and `flier build --urdf FILE`.

Each FMU gets its script, the shared `cosim_slave.py` and the `flier_model` package in resources/,
a requirements.txt naming the third-party packages the host Python must have (the FMU runs inside
the host's Python) and, for a model with named postures, resources/postures.json (`postures_json`):
the master reads a case's `"initial.q" = "stand"` from there.
"""
from __future__ import annotations

import json
import re
import shutil
import tempfile
from pathlib import Path

from fmu_src.export_library import compile_export_library, install_export_library

ROOT = Path(__file__).resolve().parent.parent
FMU_SRC = ROOT / "fmu_src"
BUILD = ROOT / "build"
FLIER_REQUIREMENTS = "numpy\nscipy\npin\nexample-robot-data\n"
PLATFORM_REQUIREMENTS = "numpy\nscipy\n"
CONTROLLER_REQUIREMENTS = "numpy\nscipy\npin\n"   # the controller's forward kinematics (no kernel)
STATE_OPTIONS = dict(canGetAndSetFMUstate=True, canSerializeFMUstate=True, canHandleVariableCommunicationStepSize=True)

FLIER_FMUS = ("Flier", "Bioloid")
PLATFORM_FMUS = ("PlatformMotion", "ShipDeck", "Boat")
CONTROLLER_FMUS = ("Posture",)   # flier_model/posture.py
# FMU -> the module of flier_model.models whose POSTURES go into its resources/postures.json
POSTURE_MODELS = {"Flier": "paper_humanoid", "Bioloid": "bioloid", "Posture": "paper_humanoid", "Human": "human"}
POSTURES_FILE = "postures.json"


def postures_json(model: str) -> str:
    """resources/postures.json of an FMU of `model` (a module of flier_model.models): the model's
    name and its named postures, {"model": model, "postures": {name: [q1, ..., qn] (rad)}}."""
    from flier_model.models.bioloid import POSTURES as BIOLOID
    from flier_model.models.human import POSTURES as HUMAN
    from flier_model.models.paper_humanoid import POSTURES as PAPER_HUMANOID

    postures = {"paper_humanoid": PAPER_HUMANOID, "bioloid": BIOLOID, "human": HUMAN}[model]
    return json.dumps({"model": model, "postures": {k: [float(x) for x in q] for k, q in postures.items()}}, indent=2)


def _build(script: Path, dest: Path, project_files: list[Path], requirements: str,
           postures_model: str | None = None) -> Path:
    from pythonfmu import FmuBuilder

    library = compile_export_library(BUILD / ".native")
    with tempfile.TemporaryDirectory(prefix="flier_build_") as tmp:
        req = Path(tmp) / "requirements.txt"
        req.write_text(requirements)
        extra = [req]
        if postures_model is not None:
            extra.append(Path(tmp) / POSTURES_FILE)
            extra[-1].write_text(postures_json(postures_model))
        fmu = Path(FmuBuilder.build_FMU(script, dest=dest, project_files=[*project_files, *extra], **STATE_OPTIONS))
    install_export_library(fmu, library)  # our FMI layer in place of pythonfmu's (see export_library.py)
    if requirements == FLIER_REQUIREMENTS:
        install_kernel(fmu)
    return fmu


def install_kernel(fmu: Path) -> None:
    """Put the compiled evaluation kernel (flier_model/kernel) into the FMU, beside its source, as
    resources/flier_model/kernel/prebuilt/<hash>.so: the host (which has the same pin installed)
    loads it without compiling; a host with another Pinocchio compiles its own at first use (or,
    without a compiler, runs the Python reference). Left out, with a warning, where it cannot be
    built here."""
    import warnings
    import zipfile

    from flier_model.kernel.build import KernelBuildError

    try:
        kernel = compile_kernel_with_progress()
    except KernelBuildError as exc:
        warnings.warn(f"{fmu.name}: built without the compiled kernel ({exc})", RuntimeWarning)
        return
    with zipfile.ZipFile(fmu, "a", zipfile.ZIP_DEFLATED) as z:
        z.write(kernel, f"resources/flier_model/kernel/prebuilt/{kernel.name}")


def compile_kernel_with_progress(compile_kernel=None) -> Path:
    """The compiled kernel; when it has to be compiled (minutes of a core, once per kernel.cpp and
    Pinocchio), says so on stderr and shows the time elapsed until it is done."""
    import sys
    import threading

    from tqdm import tqdm

    from flier_model.kernel import build as kernel_build

    compile_kernel = compile_kernel or kernel_build.compile_kernel
    if kernel_build.find_library() is not None:
        return compile_kernel()
    print("flier build: compiling the evaluation kernel (flier_model/kernel/kernel.cpp against this Pinocchio), "
          "once per kernel source and Pinocchio: about 4 minutes of a core; the FMUs get it in their resources",
          file=sys.stderr, flush=True)
    done = threading.Event()
    with tqdm(desc="compiling the kernel", bar_format="{desc}: {elapsed} elapsed", file=sys.stderr,
              mininterval=0) as bar:
        def tick():
            while not done.wait(1.0):
                bar.refresh()

        ticker = threading.Thread(target=tick, daemon=True)
        ticker.start()
        try:
            return compile_kernel()
        finally:
            done.set()
            ticker.join()


def build_all(dest: Path = BUILD) -> list[Path]:
    """Build Flier.fmu, Bioloid.fmu, the platform FMUs and the controller FMUs into `dest`."""
    dest.mkdir(parents=True, exist_ok=True)
    flier_files = [FMU_SRC / "cosim_slave.py", ROOT / "flier_model"]
    out = [_build(FMU_SRC / f"{name}.py", dest, flier_files, FLIER_REQUIREMENTS, POSTURE_MODELS.get(name))
           for name in FLIER_FMUS]
    out += [_build(FMU_SRC / f"{name}.py", dest, flier_files, PLATFORM_REQUIREMENTS) for name in PLATFORM_FMUS]
    out += [_build(FMU_SRC / f"{name}.py", dest, flier_files, CONTROLLER_REQUIREMENTS, POSTURE_MODELS.get(name))
            for name in CONTROLLER_FMUS]
    return out


def build_urdf(urdf: Path, soles: list[dict], dest: Path = BUILD, *, name: str | None = None,
               initial_height: float = 0.0, support: int = 3, srdf: Path | None = None,
               posture: str | None = None) -> Path:
    """Build an FMU of a floating-base URDF model of any axis convention.

    Args:
        urdf: the URDF file (meshes are read only to find a sole's box: see `urdf_setup`).
        soles: [{"name", "link", and optionally "length", "width", "center": [x, y, z],
            "rpy": [r, p, y] or "normal": "-y"}], first the right foot. What is left out comes
            from the link's collision box (`FlierModel.from_urdf`).
        srdf, posture: an SRDF file and its group state (default "half_sitting") as the
            reference posture; without them the neutral posture, made standing.
    Raises:
        ValueError: what `FlierModel.from_urdf` refuses (a fixed base, a sole that does not face
            the support, ...), here rather than inside the FMU.

    The FMU gets the model as resolved here (soles with their orientation, the standing
    posture as the default q_ref and initial.q, the holding gains as the default k and b) in
    urdf_model.json, so it does not depend on the SRDF or the meshes.
    """
    from flier_model.model import FlierModel, Sole

    urdf = Path(urdf)
    keys = {"name", "link", "length", "width", "center", "rpy", "normal"}
    sole_objs = []
    for s in soles:
        extra = set(s) - keys
        if extra or not {"name", "link"} <= set(s):
            raise ValueError(f"sole {s}: needs 'name' and 'link', may have {sorted(keys - {'name', 'link'})}"
                             + (f"; unknown {sorted(extra)}" if extra else ""))
        sole_objs.append(Sole(s["name"], s["link"], tuple(float(x) for x in s["center"]) if "center" in s else None,
                              float(s["length"]) if "length" in s else None,
                              float(s["width"]) if "width" in s else None,
                              rpy=tuple(float(x) for x in s["rpy"]) if "rpy" in s else None, normal=s.get("normal")))
    model = FlierModel.from_urdf(urdf, soles=sole_objs, srdf=srdf, posture=posture)
    resolved = [{"name": s.name, "link": s.link, "center": list(s.center), "length": s.length, "width": s.width,
                 "rpy": [float(x) for x in s.rpy_in_link()], "how": s.how} for s in model.soles]
    class_name = name or "".join(w.capitalize() for w in re.split(r"[^A-Za-z0-9]+", urdf.stem) if w)
    if not class_name.isidentifier():
        class_name = "Urdf" + class_name
    with tempfile.TemporaryDirectory(prefix="flier_urdf_") as tmp:
        tmp = Path(tmp)
        shutil.copy2(urdf, tmp / "model.urdf")
        (tmp / "urdf_model.json").write_text(json.dumps(
            {"name": class_name, "soles": resolved, "initial_height": initial_height, "support": support,
             "q_reference": model.q_reference.tolist(), "k": model.k.tolist(), "b": model.b.tolist()}, indent=2))
        script = tmp / f"{class_name}.py"
        script.write_text((FMU_SRC / "urdf_flier_template.py").read_text().replace("UrdfFlier", class_name))
        shutil.copy2(FMU_SRC / "cosim_slave.py", tmp)  # the builder imports the script from its folder
        files = [tmp / "cosim_slave.py", ROOT / "flier_model", tmp / "model.urdf", tmp / "urdf_model.json"]
        return _build(script, dest, files, FLIER_REQUIREMENTS)


def build_human(height: float, mass: float, sex: str, dest: Path = BUILD, *, initial_height: float = 0.0,
                support: int = 3) -> Path:
    """Build Human.fmu: the person of `flier_model.models.human.human_model(height, mass, sex)`
    (stature m, body mass kg, "male" or "female"), with Flier.fmu's variables, standing on both
    soles by default.

    Raises:
        ValueError: what `human_model` refuses (out of range, non-finite, unknown sex), or a
            support code other than 1, 2, 3, here rather than inside the FMU.
    """
    from flier_model.models.human import check_person, human_model

    height, mass, sex = check_person(height, mass, sex)
    if support not in (1, 2, 3):
        raise ValueError(f"support {support!r}: 1 (right sole), 2 (left sole) or 3 (both soles)")
    human_model(height, mass, sex)  # fails here, not in the FMU
    person = f"{sex} of {height:g} m and {mass:g} kg"
    _say_if_another_person(Path(dest) / "Human.fmu", person)
    with tempfile.TemporaryDirectory(prefix="flier_human_") as tmp:
        tmp = Path(tmp)
        spec = {"height": height, "mass": mass, "sex": sex, "initial_height": initial_height, "support": support}
        (tmp / "human_model.json").write_text(json.dumps(spec, indent=2))
        script = tmp / "Human.py"
        template = (FMU_SRC / "human_template.py").read_text()
        marker = 'description = "A person from stature'
        assert marker in template, "human_template.py's description line changed: update build_human"
        script.write_text(template.replace(marker, f'description = "The {person}: a person from stature'))
        shutil.copy2(FMU_SRC / "cosim_slave.py", tmp)  # the builder imports the script from its folder
        files = [tmp / "cosim_slave.py", ROOT / "flier_model", tmp / "human_model.json"]
        return _build(script, dest, files, FLIER_REQUIREMENTS, POSTURE_MODELS["Human"])


def _person_in(fmu: Path) -> str | None:
    """The person an existing Human.fmu was built for, as build_human names it (None if unreadable)."""
    import zipfile

    try:
        with zipfile.ZipFile(fmu) as z:
            spec = json.loads(z.read("resources/human_model.json"))
        return f"{spec['sex']} of {float(spec['height']):g} m and {float(spec['mass']):g} kg"
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


def _say_if_another_person(fmu: Path, person: str) -> None:
    """A rebuild for another person replaces the FMU: said on stderr, never silently."""
    import sys

    if fmu.is_file():
        old = _person_in(fmu)
        if old != person:
            print(f"flier build --human: replacing {fmu} ({old or 'an unreadable FMU'}) by the {person}; "
                  "give --dest DIR to keep both", file=sys.stderr)


def build_platform(script: Path, dest: Path = BUILD) -> Path:
    """Build a user's pythonfmu slave script (one `pythonfmu.Fmi2Slave` subclass, e.g. a ship deck
    with the 18 platform outputs) into an FMU whose binary is this project's FMI layer instead of
    pythonfmu's (`fmu_src/user_slave.py`). The FMU is named after the class, as pythonfmu names it.

    Raises:
        ValueError: the script does not exist or is not a .py file.
    """
    from pythonfmu import FmuBuilder

    script = Path(script)
    if not script.is_file() or script.suffix != ".py":
        raise ValueError(f"--platform {script}: give a Python file defining one pythonfmu Fmi2Slave class")
    library = compile_export_library(BUILD / ".native")
    fmu = Path(FmuBuilder.build_FMU(script, dest=dest, project_files=[FMU_SRC / "cosim_slave.py",
                                                                       FMU_SRC / "user_slave.py"]))
    install_export_library(fmu, library)
    return fmu
