"""People given by stature, mass and sex as the person of an MII case or sweep: Human.fmu built
once per person and reused.

`human_fmu(person)` returns `build/humans/<sex>-<stature>m-<mass>kg/Human.fmu`, building it with
`fmu_src.build.build_human` (the code of `flier build --human`) when it is missing or was built
from other sources: a stamp beside it holds the SHA-256 of what goes into the FMU (flier_model,
the Human script, the FMU framework), so an FMU built before a change to the model is rebuilt,
not reused. The FMU is built in a temporary folder beside its place and moved there in one
rename, so a process reading the cache never sees half a file (two processes that both find
it missing both build it, and the last rename wins: the same FMU).
"""
from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

from flier_model.models.human import HEIGHT_RANGE, MASS_RANGE, SEXES

ROOT = Path(__file__).resolve().parent.parent
HUMANS = ROOT / "build" / "humans"   # beside the FMUs `flier build` writes
# what a built Human.fmu carries (fmu_src/build.py build_human): its stamp hashes these
SOURCES = (ROOT / "flier_model", ROOT / "fmu_src" / "human_template.py", ROOT / "fmu_src" / "cosim_slave.py",
           ROOT / "fmu_src" / "build.py", ROOT / "fmu_src" / "export_library.py", ROOT / "fmu_src" / "native")
HUMAN_KEYS = ("stature", "mass", "sex")


@dataclass(frozen=True)
class HumanPerson:
    """A person of de Leva's tables (flier_model/models/human.py): stature (m, sole to vertex),
    body mass (kg), sex ("male" or "female")."""

    stature: float
    mass: float
    sex: str

    @property
    def label(self) -> str:
        return f"human {self.sex} {self.stature:g} m {self.mass:g} kg"

    @property
    def folder_name(self) -> str:
        return f"{self.sex}-{self.stature!r}m-{self.mass!r}kg"   # repr: two different floats never share one


def human_person(table: dict) -> HumanPerson:
    """The person of a `[person] model = "human"` table (its stature, mass and sex keys, types
    already checked); ValueError naming the key, the accepted values and an example."""
    missing = [k for k in HUMAN_KEYS if k not in table]
    if missing:
        raise ValueError(f"person.model = \"human\" needs {', '.join('person.' + k for k in missing)} "
                         f"(stature m, body mass kg, sex), e.g. stature = 1.80, mass = 80.0, sex = \"male\"")
    # the checks of models.human.check_person (its ranges, its spelling of sex), with the case's key names
    stature, mass, sex = float(table["stature"]), float(table["mass"]), table["sex"].strip().lower()
    if not HEIGHT_RANGE[0] <= stature <= HEIGHT_RANGE[1]:
        raise ValueError(f"person.stature = {stature:g} m is outside the model's {HEIGHT_RANGE[0]:g} to "
                         f"{HEIGHT_RANGE[1]:g} m; give the stature (sole to vertex) in metres, e.g. 1.80")
    if not MASS_RANGE[0] <= mass <= MASS_RANGE[1]:
        raise ValueError(f"person.mass = {mass:g} kg is outside the model's {MASS_RANGE[0]:g} to {MASS_RANGE[1]:g} kg; "
                         "give the body mass in kilograms, e.g. 80")
    if sex not in SEXES:
        raise ValueError(f"person.sex = {table['sex']!r} is not one of {', '.join(SEXES)} (de Leva's two tables)")
    return HumanPerson(stature, mass, sex)


def sources_digest() -> str:
    """SHA-256 of the files a Human.fmu is built from (names and contents, in a stable order)."""
    digest = hashlib.sha256()
    for source in SOURCES:
        if source.is_dir():
            files = sorted(p for p in source.rglob("*") if p.suffix in (".py", ".cpp", ".c"))
        else:
            files = [source]
        for f in files:
            if "__pycache__" not in f.parts:
                digest.update(str(f.relative_to(ROOT)).encode() + b"\0" + f.read_bytes() + b"\0")
    return digest.hexdigest()


def human_fmu(person: HumanPerson, *, humans: Path | None = None) -> Path:
    """The person's Human.fmu under `humans` (default HUMANS, the project's build/humans), built
    if missing or stale (module docstring)."""
    from fmu_src import build

    folder = Path(humans or HUMANS) / person.folder_name
    fmu, stamp = folder / "Human.fmu", folder / "sources.sha256"
    digest = sources_digest()
    if fmu.is_file() and stamp.is_file() and stamp.read_text().strip() == digest:
        return fmu
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=".build-", dir=folder) as tmp:
        built = build.build_human(person.stature, person.mass, person.sex, Path(tmp))
        os.replace(built, fmu)
    stamp.write_text(digest + "\n")
    return fmu
