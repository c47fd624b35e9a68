"""What each fmi2SetupExperiment tolerance gives Flier.fmu: the paper drop (co_sim/cases/paper_drop.toml,
1.2 s) at tolerances 1e-4, 1e-6, 1e-8 and the default, through the fmpy master. Prints, per tolerance,
the impacts, the lift-offs (a sole's contact changing to none), the first impact's time, the final
base height and its distance from the default run's, and the wall time.

    .venv/bin/python benchmarks/tolerance_effect.py   (needs build/Flier.fmu: flier build)
"""
import math
import tempfile
import time
from pathlib import Path

from co_sim.master import load_case, run_case

CASE = Path(__file__).resolve().parent.parent / "co_sim" / "cases" / "paper_drop.toml"


def run(tolerance):
    case = load_case(CASE)
    if tolerance is not None:
        case["tolerance"] = tolerance
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        result = run_case(case, out_dir=out, progress=False)
        wall = time.perf_counter() - start
    col = {n: i for i, n in enumerate(result.columns)}
    last = result.rows[-1]
    liftoffs = [t for t, name, old, new in result.events if name.endswith(".contact") and new == 0 and old]
    impacts = [t for t, name, old, new in result.events if name.endswith(".impacts")]
    state = [last[col[n]] for n in result.columns if n.startswith(("flier.base.", "flier.q["))]
    return dict(impacts=int(last[col["flier.impacts"]]), first_impact=impacts[0] if impacts else math.nan,
                liftoffs=liftoffs, base_z=last[col["flier.base.z"]], state=state, wall=wall)


if __name__ == "__main__":
    reference = run(None)
    for tol in (1e-4, 1e-6, 1e-8, None):
        r = reference if tol is None else run(tol)
        dist = max(abs(a - b) for a, b in zip(r["state"], reference["state"]))
        print(f"tolerance {tol if tol else 'default 1e-10'}: impacts {r['impacts']}, first impact "
              f"{r['first_impact']:.9f} s, lift-offs {', '.join(f'{t:.9f}' for t in r['liftoffs'])} s, "
              f"base.z(1.2 s) {r['base_z']:.9f} m, max |state - default| {dist:.2e}, wall {r['wall']:.1f} s")
