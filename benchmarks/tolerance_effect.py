"""What each fmi2SetupExperiment tolerance gives Flier.fmu: the paper drop (co_sim/cases/paper_drop.toml,
1.2 s) at tolerances 1e-4, 1e-6, 1e-8 and the default, through the fmpy master. Prints, per tolerance,
the impacts, the times the impact count grew (the master's events.csv), the contact changes, the
final state's largest distance from the default run's (base pose and joint angles, m and rad), the
final base height, and the wall time.

    .venv/bin/python benchmarks/tolerance_effect.py   (needs build/Flier.fmu: flier build)
"""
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
    impacts = [t for t, name, old, new in result.events if name.endswith(".impacts") and old is not None]
    contacts = [f"{name.split('.')[1]} {old}->{new} at {t:.9f}" for t, name, old, new in result.events
                if name.endswith(".contact") and old is not None]
    state = [last[col[n]] for n in result.columns if n.startswith(("flier.base.", "flier.q["))]
    return dict(impacts=int(last[col["flier.impacts"]]), impact_times=impacts, contacts=contacts,
                base_z=last[col["flier.base.z"]], state=state, wall=wall)


if __name__ == "__main__":
    reference = run(None)
    for tol in (1e-4, 1e-6, 1e-8, None):
        r = reference if tol is None else run(tol)
        dist = max(abs(a - b) for a, b in zip(r["state"], reference["state"]))
        print(f"tolerance {tol if tol else 'default 1e-10'}: {r['impacts']} impacts, the count growing at "
              f"{', '.join(f'{t:.9f}' for t in r['impact_times'])} s; contact {'; '.join(r['contacts'])}; "
              f"max |state - default| {dist:.2e}; base.z(1.2 s) {r['base_z']:.9f} m; wall {r['wall']:.1f} s")
