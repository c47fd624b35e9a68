"""Compiling the kernel (kernel.cpp) against the Pinocchio that Python runs with.

The library is built at first use (and by `flier build`), with the C++ compiler on the machine,
against the headers and libraries that the `pin` wheel ships (cmeel.prefix) and Eigen's headers
(the `cmeel-eigen` wheel, or the system's), and cached by a hash of the source, Pinocchio's
version and the include paths, so a new source or a new Pinocchio builds a new library and never
loads a stale one. Where it looks, in order: a library shipped beside this file (`prebuilt/`,
what a built FMU carries), the `prebuilt/` of every other FMU instantiated in the process
(`add_prebuilt_folder`: Python imports this package once, from the first FMU loaded), the
repository's build/.native/ (when this package sits in a checkout whose build/ is writable),
$XDG_CACHE_HOME/flier (default ~/.cache/flier). It compiles into the first writable one of the
last two.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "kernel.cpp"
PREBUILT = HERE / "prebuilt"
_PREBUILT_FOLDERS = [PREBUILT]  # PREBUILT, then those add_prebuilt_folder registered
DEFINES = ["BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "BOOST_MPL_LIMIT_LIST_SIZE=30", "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
           "BOOST_FUSION_INVOKE_MAX_ARITY=12", "PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION"]
# Without -march=native and without FMA contraction: the round-off of a generic x86-64 build,
# like the wheel's own, so the kernel stays as close as it can to the Python reference. -O3
# rather than -O2: 12 % less CPU per evaluation (19.1 against 21.8 us, the paper humanoid in
# full-sole contact, best of 3 interleaved), and bit-identical results (no fast-math, so no
# reassociation: the controlled man's 2 s MII run gives the same output rows to the bit).
# NDEBUG as in the wheel's own build: without it Eigen's and Pinocchio's asserts (model.check(data)
# in every frame call) cost more than the dynamics.
FLAGS = ["-std=c++17", "-O3", "-DNDEBUG", "-ffp-contract=off", "-shared", "-fPIC", "-fvisibility=hidden", "-w"]


class KernelBuildError(RuntimeError):
    """The kernel could not be built (no compiler, no headers, or a compile error), with why."""


def pinocchio_prefix() -> Path:
    """The cmeel.prefix the running pinocchio comes from (its include/ and lib/)."""
    import pinocchio

    p = Path(pinocchio.__file__).resolve()
    for parent in p.parents:
        if parent.name == "cmeel.prefix":
            return parent
    raise KernelBuildError(f"pinocchio at {p} is not the `pin` wheel's (no cmeel.prefix above it); the kernel "
                           "builds against the wheel's headers")


def eigen_include() -> Path:
    """Eigen's headers: $FLIER_EIGEN_INCLUDE, a cmeel-eigen wheel on sys.path, or the system's."""
    candidates = []
    if os.environ.get("FLIER_EIGEN_INCLUDE"):
        candidates.append(Path(os.environ["FLIER_EIGEN_INCLUDE"]))
    try:
        candidates.append(pinocchio_prefix() / "include" / "eigen3")
    except KernelBuildError:
        pass
    candidates += [Path(p) / "cmeel.prefix" / "include" / "eigen3" for p in sys.path if p]
    candidates += [Path("/usr/include/eigen3"), Path("/usr/local/include/eigen3")]
    for c in candidates:
        if (c / "Eigen" / "Core").is_file():
            return c
    raise KernelBuildError("Eigen's headers are not found; pip install cmeel-eigen (a dependency of this "
                           "package), apt-get install libeigen3-dev, or set FLIER_EIGEN_INCLUDE")


def _compiler() -> str | None:
    return os.environ.get("CXX") or shutil.which("g++") or shutil.which("c++") or shutil.which("clang++")


def library_name() -> str:
    """The library's file name: a hash of the source and the Pinocchio it is built for."""
    import pinocchio

    key = hashlib.sha256(SOURCE.read_bytes() + pinocchio.__version__.encode() + str(pinocchio_prefix()).encode()
                         + " ".join(FLAGS + DEFINES).encode()).hexdigest()[:16]
    return f"flier_kernel-{key}.so"


def cache_dirs() -> list[Path]:
    """Where a compiled kernel may be cached, most preferred first."""
    out = []
    repo = HERE.parent.parent
    if (repo / "pyproject.toml").is_file():
        out.append(repo / "build" / ".native")
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    out.append(Path(xdg) / "flier")
    return out


def add_prebuilt_folder(folder: Path) -> None:
    """Look for a shipped library in `folder` too (another FMU's resources/flier_model/kernel/prebuilt)."""
    folder = Path(folder)
    if folder not in _PREBUILT_FOLDERS:
        _PREBUILT_FOLDERS.append(folder)


def find_library() -> Path | None:
    """A built kernel for this source and Pinocchio, if there is one."""
    name = library_name()
    for d in [*_PREBUILT_FOLDERS, *cache_dirs()]:
        if (d / name).is_file():
            return d / name
    return None


def compile_kernel(dest: Path | None = None) -> Path:
    """The kernel library, compiling it if no cached one fits (about a minute)."""
    found = find_library() if dest is None else None
    if found is not None:
        return found
    name = library_name()
    compiler = _compiler()
    if not compiler:
        raise KernelBuildError("no C++ compiler found (g++, c++, clang++ or $CXX)")
    prefix = pinocchio_prefix()
    cmd = [compiler, *FLAGS, *(f"-D{d}" for d in DEFINES), f"-I{prefix / 'include'}", f"-I{eigen_include()}",
           str(SOURCE), f"-L{prefix / 'lib'}", f"-Wl,-rpath,{prefix / 'lib'}", "-lpinocchio_default",
           "-lboost_serialization"]
    errors = []
    for d in ([dest] if dest is not None else cache_dirs()):
        target = d / name
        if target.is_file():
            return target
        try:
            d.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=d, suffix=".so.part", delete=False) as tmp:
                partial = Path(tmp.name)
        except OSError as exc:
            errors.append(f"{d}: {exc}")
            continue
        run = subprocess.run([*cmd, "-o", str(partial)], check=False, capture_output=True, text=True)
        if run.returncode != 0:
            partial.unlink(missing_ok=True)
            raise KernelBuildError(f"compiling the kernel failed ({' '.join(cmd)}):\n{run.stderr[-4000:]}")
        partial.replace(target)  # atomic: a parallel build never loads half a library
        return target
    raise KernelBuildError("no writable cache folder for the kernel: " + "; ".join(errors))


if __name__ == "__main__":  # python -m flier_model.kernel.build
    print(compile_kernel())
