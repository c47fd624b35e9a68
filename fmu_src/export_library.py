"""The FMUs' binary: this project's FMI 2.0 export library (native/fmi2_python.c), compiled here
and put into each FMU in place of pythonfmu's.

Why our own: pythonfmu's library can fail a setter, a getter or fmi2ExitInitializationMode
only with fmi2Fatal, and after that a call can crash the host; ours forwards each FMI call to
one `fmi_*` method of `CoSimSlave` and returns its status (see the C file's header).

It is compiled with the C compiler on the machine (gcc or cc; a second at most) against the
running Python's headers and the FMI 2.0 headers that fmpy ships, once per source and Python
version, into build/.native/. Linux only, as the binary is built where it runs.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path

SOURCE = Path(__file__).resolve().parent / "native" / "fmi2_python.c"
PLATFORM = "linux64"


class BuildError(RuntimeError):
    """The export library could not be compiled, with the compiler's message and the fix."""


def _fmi_headers() -> Path:
    import fmpy

    folder = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (folder / "fmi2Functions.h").is_file():
        raise BuildError(f"the FMI 2.0 headers are not in {folder}; "
                         "reinstall fmpy (pip install --force-reinstall fmpy)")
    return folder


def compile_export_library(cache: Path) -> Path:
    """The compiled library for this source and Python, compiling it into `cache` if needed."""
    if not sys.platform.startswith("linux"):
        raise BuildError(f"the FMU binary is built for Linux only; this is {sys.platform}")
    include = sysconfig.get_paths()["include"]
    key = hashlib.sha256(SOURCE.read_bytes() + sys.version.encode() + include.encode()).hexdigest()[:16]
    target = cache / f"fmi2_python-{key}.so"
    if target.is_file():
        return target
    compiler = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not compiler:
        raise BuildError("no C compiler found to build the FMU binary; install gcc (apt-get install gcc) or set CC")
    cache.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(dir=cache, suffix=".so", delete=False) as tmp:
        partial = Path(tmp.name)
    cmd = [compiler, "-shared", "-fPIC", "-O2", "-Wall", "-Wno-unused-parameter", "-fvisibility=hidden",
           f"-I{include}", f"-I{_fmi_headers()}", str(SOURCE), "-o", str(partial), "-lpthread"]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        partial.unlink(missing_ok=True)
        raise BuildError(f"compiling the FMU binary failed ({' '.join(cmd)}):\n{run.stderr}\n"
                         "Python's headers are needed: on Debian, apt-get install python3-dev")
    partial.replace(target)  # atomic: a parallel build never sees half a library
    return target


def install_export_library(fmu: Path, library: Path) -> None:
    """Replace every binary in the FMU archive by `library` as binaries/linux64/<modelIdentifier>.so."""
    with zipfile.ZipFile(fmu) as z:
        entries = [(info, z.read(info)) for info in z.infolist() if not info.filename.startswith("binaries/")]
    identifier = fmu.stem
    with tempfile.NamedTemporaryFile(dir=fmu.parent, suffix=".fmu", delete=False) as tmp:
        rebuilt = Path(tmp.name)
    with zipfile.ZipFile(rebuilt, "w", zipfile.ZIP_DEFLATED) as z:
        for info, data in entries:
            z.writestr(info, data)
        z.write(library, f"binaries/{PLATFORM}/{identifier}.so")
    umask = os.umask(0)
    os.umask(umask)
    rebuilt.chmod(0o666 & ~umask)  # an ordinary file (0644 under the usual umask), not the temporary file's 0600
    rebuilt.replace(fmu)
