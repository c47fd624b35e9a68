"""Pinned reference results (the Reference-FMUs habit: a `*_ref.csv` per case, in flier_model/data/).

Each reference file lists the numbers a case is known for, one per row:

    quantity, value, tolerance, unit, description

`python -m flier_model.reference` runs the cases and prints the comparison; with `--update` it
rewrites the files (after a change that is meant to move a number: say why in the commit).
`tests/test_reference.py` runs them fresh and names every quantity that moved.

Cases: `paper-drop` (the demonstration's event times and Table 1's six impulse components),
`bioloid-squat` (hip drop and ZMP range), `verify` (the Sec. 6 ZMP deviation).
"""
from __future__ import annotations

import argparse
import csv
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
FOLDER = HERE / "data"   # package data (pyproject.toml), so the library needs no case folder


@dataclass(frozen=True)
class Pinned:
    quantity: str
    value: float
    tolerance: float
    unit: str
    description: str


def paper_drop_quantities(result) -> list[Pinned]:
    """The demonstration's event times (1e-6 s) and the first impact's impulse (1e-4)."""
    out = []
    for k, e in enumerate(result.events):
        out.append(Pinned(f"event[{k}].t", e.t, 1e-6, "s", f"{e.kind} {e.sole} {e.before.name}->{e.after.name}"))
    force, torque = next(iter(result.impacts[0].sole_impulses.values()))
    for name, x, unit in zip(("Fx", "Fy", "Fz", "Mx", "My", "Mz"), (*force, *torque), ("N.s",) * 3 + ("N.m.s",) * 3):
        out.append(Pinned(f"table1.{name}", float(x), 1e-4, unit, "first impact, right sole, object axes (Table 1)"))
    return out


def squat_quantities(result) -> list[Pinned]:
    """The Bioloid squat: how far the hip mid-point goes down, the ZMP's range along x."""
    dz = result.column("hip_mid.dz")
    zx = result.column("zmp.x")
    return [Pinned("hip_mid.drop", float(-dz.min()), 1e-6, "m", "largest fall of the hip mid-point"),
            Pinned("zmp.x.min", float(np.nanmin(zx)), 1e-6, "m", "ZMP x, object frame"),
            Pinned("zmp.x.max", float(np.nanmax(zx)), 1e-6, "m", "ZMP x, object frame")]


def verify_quantities(result) -> list[Pinned]:
    """Sec. 6: the largest ZMP deviation between the classical synthesis and the flier; it is
    round-off, so it is pinned by a bound (1e-10 m) rather than by its digits."""
    return [Pinned("zmp.deviation", float(result.max_deviation), 1e-10, "m",
                   "largest ZMP deviation, classical vs general model")]


def run_case(name: str):
    """(quantities, the case's run) of a reference case."""
    from .scenarios import scenario
    from .verification import verify

    if name == "paper-drop":
        return paper_drop_quantities(scenario("paper-drop").run(dt=1e-3, progress=False))
    if name == "bioloid-squat":
        return squat_quantities(scenario("bioloid-squat").run(dt=1e-3, progress=False))  # as `flier simulate`
    if name == "verify":
        return verify_quantities(verify(samples=101))
    raise ValueError(f"no reference case {name!r}; cases: {', '.join(CASES)}")


CASES = ("paper-drop", "bioloid-squat", "verify")


def path_of(name: str) -> Path:
    return FOLDER / f"{name.replace('-', '_')}_ref.csv"


def read(path: Path) -> list[Pinned]:
    with open(path, newline="") as fh:
        return [Pinned(r["quantity"], float(r["value"]), float(r["tolerance"]), r["unit"], r["description"])
                for r in csv.DictReader(fh)]


def write(path: Path, rows: list[Pinned]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["quantity", "value", "tolerance", "unit", "description"])
        for r in rows:
            w.writerow([r.quantity, repr(r.value), r.tolerance, r.unit, r.description])


def compare(pinned: list[Pinned], fresh: list[Pinned]) -> list[str]:
    """What moved: a message per quantity outside its tolerance, missing, new, or relabelled."""
    now = {r.quantity: r for r in fresh}
    moved = []
    for r in pinned:
        f = now.pop(r.quantity, None)
        if f is None:
            moved.append(f"{r.quantity} ({r.description}) is gone: pinned {r.value!r} {r.unit}")
        elif not (abs(f.value - r.value) <= r.tolerance or (math.isnan(f.value) and math.isnan(r.value))):
            moved.append(f"{r.quantity} ({r.description}) moved: {f.value!r} {r.unit}, pinned {r.value!r} "
                         f"(by {f.value - r.value:+.3g}, tolerance {r.tolerance:g})")
        elif f.description != r.description:
            moved.append(f"{r.quantity} is now '{f.description}', pinned as '{r.description}'")
    moved += [f"{f.quantity} ({f.description}) is new: {f.value!r} {f.unit}" for f in now.values()]
    return moved


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m flier_model.reference", description=__doc__.split("\n\n")[0])
    parser.add_argument("cases", nargs="*", default=list(CASES))
    parser.add_argument("--update", action="store_true", help="rewrite the reference files with the fresh values")
    args = parser.parse_args(argv)
    status = 0
    for name in args.cases:
        fresh = run_case(name)
        path = path_of(name)
        if args.update:
            write(path, fresh)
            print(f"{name}: wrote {len(fresh)} values to {path}")
            continue
        moved = compare(read(path), fresh) if path.is_file() else [f"no reference file {path}"]
        print(f"{name}: " + ("all values as pinned" if not moved else "\n  " + "\n  ".join(moved)))
        status |= bool(moved)
    return status


if __name__ == "__main__":
    sys.exit(main())
