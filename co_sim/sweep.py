"""Operability sweeps on Dask: `flier sweep SWEEP.toml`.

A sweep file names a grid, and every point of it is one MII case (co_sim/mii.py) run on a Dask
worker: sea states x headings x deck points x wave seeds x persons.

    minutes = 10.0                  # of sea per run
    sea_states = [3, 4, 5, 6]       # NATO STANAG 4154 table (co_sim/operability.py)
    headings_deg = [0, 45, 90]      # 0 head seas, 90 beam seas
    seeds = [7]
    persons = ["block"]             # "block", "humanoid" (Flier.fmu: slow), and/or people:
    # persons = ["humanoid", { model = "human", stature = 1.80, mass = 80.0, sex = "male" }]
    decks = [{ x = 10.0, y = 3.0, z = 2.0 }]   # deck points, ship axes from the motion centre, m
    workers = 2                     # a LocalCluster of that many processes (the default)
    # scheduler = "tcp://host:8786" # or the address of a running Dask scheduler
    # [ship]                        # further ShipDeck parameters for every run (roll.period, ...)

A person is a model name or a table, the `[person]` table of an MII case (co_sim/mii.py);
each distinct human's Human.fmu is built (co_sim/humans.py) in this process before any run is
dispatched, so workers find it built and never build it twice or at once.

The results are one table (`sweep.csv`, and `sweep.parquet` when pyarrow is installed): a row
per run with its parameters (a human's stature, mass and sex in `person.*`), the simulated
and Graham MIIs per minute, where the simulation stopped early (at a fall), the wall time, and
`status` ok or failed with the error; a failed run does not stop the sweep. `sweep.png` is a
polar plot of MIIs per minute against heading, one curve per sea state, one panel per person.
"""
from __future__ import annotations

import contextlib
import csv
import itertools
import math
import sys
import time
import traceback
from pathlib import Path

from tqdm import tqdm

from .mii import EPISODE_GAP

SWEEP_KEYS = {"minutes": (int, float), "sea_states": list, "headings_deg": list, "seeds": list, "persons": list,
              "decks": list, "workers": int, "scheduler": str, "ship": dict, "description": str}
PERSON_COLUMNS = ("person.stature", "person.mass", "person.sex")   # a human's (co_sim/humans.py), m, kg
# the FMU person's numerics as run (the case's, else the FMU's defaults): a run's count depends on them
NUMERICS_COLUMNS = ("person.tolerance", "person.integrator", "person.platform_hold")
COLUMNS = ["sea_state", "heading_deg", "seed", "person", *PERSON_COLUMNS, *NUMERICS_COLUMNS,
           "deck.x", "deck.y", "deck.z", "minutes", "status",
           "simulated_tips_per_min", "simulated_slides_per_min", "simulated_falls_per_min", "graham_per_min",
           "exact_block_per_min", "first_tip_s", "first_fall_s", "observed_s", "stopped_at_s", "wall_s", "note",
           "error", "controller", "simulated_xcom_per_min", "restands", "simulated_episodes_per_min",
           "refused_steps"]
PARAMETER_COLUMNS = ("sea_state", "heading_deg", "seed", "person", *PERSON_COLUMNS, *NUMERICS_COLUMNS, "deck.x",
                     "deck.y", "deck.z", "minutes")   # a run's point (parameter_columns)
# what each count column counts (written beside the table as sweep.columns.csv; the plot's legend says the same)
COLUMN_MEANINGS = {
    "simulated_tips_per_min": "onsets of a sole leaving FULL contact (every touching sole was FULL), "
                              "per minute observed",
    "simulated_slides_per_min": "onsets of a sole slipping (no sole slipped before), per minute observed",
    "simulated_falls_per_min": "falls (flier fallen = 1; the block: mass centre past its edge), per minute observed",
    "simulated_xcom_per_min": "onsets of the extrapolated mass centre (Hof 2005) leaving the soles' hull, per minute "
                              "(the controlled person, re-stood after each; empty for the statue and the block, "
                              "which have no Posture.fmu to measure it)",
    "simulated_episodes_per_min": f"episodes of MIIs of any kind (an MII more than {EPISODE_GAP:g} s after the one "
                                  "before starts one), per minute observed",
    "graham_per_min": "Graham's force ratio reaching l/h (0.25 sideways, 0.17 fore-aft), per minute of sea",
    "exact_block_per_min": "the rigid block's exact CoP criterion reaching its edge, per minute of sea",
    "observed_s": "seconds the simulated counts are over (the statue's: until its fall; the controlled: the exposure)",
    "restands": "times the controlled person was re-stood (after an XcoM onset, a fall or a refused step)",
    "refused_steps": "steps the controlled person's flier refused (its integration failed): re-stood there, no MII",
    "controller": "posture: Posture.fmu in the loop; none: the statue (stiff posture hold) or the block",
    "person.tolerance": "the FMU's relative integrator tolerance (humanoid, human; blank: the block)",
    "person.integrator": "the FMU's event integrator: dop853 or rosenbrock (ROS34PW2) or auto",
    "person.platform_hold": "the FMU's hold of the deck's motion over a step: 2 second order, 3 third order",
}


def load_sweep(path) -> dict:
    """Read and check a sweep file; ValueError `file: what is wrong; the fix`."""
    from .mii import read_toml
    return check_sweep(read_toml(path, "sweep"), where=str(path))


def check_sweep(data: dict, *, where: str = "sweep") -> dict:
    """The sweep with its defaults, every grid value checked (as an MII case would be)."""
    from .mii import mii_case
    for key, value in data.items():
        if key not in SWEEP_KEYS:
            raise ValueError(f"{where}: unknown key {key!r}; allowed: {', '.join(SWEEP_KEYS)}")
        if not isinstance(value, SWEEP_KEYS[key]) or isinstance(value, bool):
            raise ValueError(f"{where}: {key} = {value!r} has the wrong type")
    sweep = {"minutes": 10.0, "sea_states": [5], "headings_deg": [0.0, 45.0, 90.0], "seeds": [1],
             "persons": ["block"], "decks": [{"x": 10.0, "y": 3.0, "z": 2.0}], "workers": 2, "ship": {}, **data}
    for key in ("sea_states", "headings_deg", "seeds", "persons", "decks"):
        if not sweep[key]:
            raise ValueError(f"{where}: {key} is empty; give at least one value")
    for person in sweep["persons"]:
        if not isinstance(person, (str, dict)):
            raise ValueError(f"{where}: persons holds {person!r}: give a model name (\"block\", \"humanoid\") or a "
                             "table such as { model = \"human\", stature = 1.80, mass = 80.0, sex = \"male\" }")
    if sweep["workers"] < 1:
        raise ValueError(f"{where}: workers = {sweep['workers']} must be >= 1")
    for point in grid(sweep):  # every point must make a valid case before any runs
        try:
            mii_case(case_of(point, sweep), where=f"{where} point {point}")
        except ValueError as exc:
            raise ValueError(str(exc)) from None
    sweep["_where"] = where
    return sweep


def grid(sweep: dict) -> list[dict]:
    """The sweep's points: every combination, in a stable order."""
    keys = ("sea_state", "heading_deg", "seed", "person", "deck")
    values = (sweep["sea_states"], sweep["headings_deg"], sweep["seeds"], sweep["persons"], sweep["decks"])
    return [dict(zip(keys, combo)) for combo in itertools.product(*values)]


def case_of(point: dict, sweep: dict) -> dict:
    """The MII case (as a case file reads) of one point of the sweep."""
    person = point["person"]
    return {"minutes": sweep["minutes"], "sea_state": point["sea_state"], "heading_deg": point["heading_deg"],
            "seed": point["seed"], "deck": point["deck"], "ship": sweep["ship"],
            "person": dict(person) if isinstance(person, dict) else {"model": person}}


def person_columns(point: dict, sweep: dict) -> dict:
    """The row's person: its label (block, humanoid, or the human's parameters), for a human its
    stature, mass and sex, and for an FMU person the numerics it runs at."""
    from flier_model.cosim import DEFAULT_PLATFORM_HOLD
    from flier_model.simulator import Settings

    from .mii import FMU_PERSONS, mii_case
    case = mii_case(case_of(point, sweep))
    human, fmu = case.human, case.person in FMU_PERSONS
    return {"person": case.person_label, "person.stature": human.stature if human else "",
            "person.mass": human.mass if human else "", "person.sex": human.sex if human else "",
            "person.tolerance": (Settings.rtol if case.tolerance is None else case.tolerance) if fmu else "",
            "person.integrator": (case.integrator or Settings.integrator) if fmu else "",
            "person.platform_hold": (case.platform_hold or DEFAULT_PLATFORM_HOLD) if fmu else ""}


def build_humans(sweep: dict) -> list:
    """Build (or find built) the Human.fmu of every distinct human of the sweep, once each."""
    from .humans import human_fmu
    from .mii import mii_case
    people = {mii_case(case_of(p, sweep)).human for p in grid(sweep)} - {None}
    return [human_fmu(person) for person in sorted(people, key=lambda h: h.label)]


def parameter_columns(point: dict, sweep: dict) -> dict:
    """A row's parameters: the point's, the person's and the deck point's columns."""
    return {"sea_state": point["sea_state"], "heading_deg": point["heading_deg"], "seed": point["seed"],
            **person_columns(point, sweep), **{f"deck.{k}": v for k, v in point["deck"].items()},
            "minutes": sweep["minutes"]}


def run_point(point: dict, sweep: dict) -> dict:
    """One run of the sweep; never raises: a failure is a row with status `failed` and the error."""
    from .mii import mii_case, run_mii
    from .operability import per_minute
    row = parameter_columns(point, sweep)
    start = time.perf_counter()
    try:
        report = run_mii(mii_case(case_of(point, sweep)), progress=False)
        run, seconds = report.simulated, report.case.duration
        row.update(status="ok", simulated_tips_per_min=run.rate("tip"), simulated_slides_per_min=run.rate("slide"),
                   simulated_falls_per_min=run.rate("fall"), graham_per_min=per_minute(len(report.graham), seconds),
                   exact_block_per_min=per_minute(len(report.exact), seconds), observed_s=run.observed,
                   stopped_at_s=math.nan if run.stopped_at is None else run.stopped_at,
                   first_tip_s=min([m.t for m in run.miis if m.kind == "tip"], default=math.nan),
                   first_fall_s=min([m.t for m in run.miis if m.kind == "fall"], default=math.nan),
                   note=run.note, error="", controller=report.case.controller,
                   # the statue and the block have no Posture.fmu to measure their XcoM: not counted, not 0
                   simulated_xcom_per_min=run.rate("xcom") if report.case.controller == "posture" else "",
                   simulated_episodes_per_min=run.episode_rate(),
                   refused_steps=len(run.refused_at) if report.case.controller == "posture" else "",
                   restands=max(len(run.stands) - 1, 0)
                   if report.case.controller == "posture" else "")
    except Exception as exc:  # a failed run is reported with its parameters; the sweep goes on
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}",
                   note=traceback.format_exc(limit=3).splitlines()[-1])
    row["wall_s"] = time.perf_counter() - start
    return row


@contextlib.contextmanager
def project_path():
    """sys.path without the resource folders of FMUs loaded in this process, while worker
    processes start (they are spawned with this process's sys.path). An FMU's FMI layer puts its
    folder, with copies of the project's packages, first on sys.path; a worker that imported
    co_sim from there would look for the project's build/ and sources inside the FMU."""
    saved = list(sys.path)
    sys.path[:] = [p for p in saved if not (Path(p or ".") / "slavemodule.txt").is_file()]
    try:
        yield
    finally:
        sys.path[:] = saved


def point_key(columns: dict) -> tuple:
    """A run's parameters as its CSV row spells them (so a row read back finds its point)."""
    written = _csv_row(columns)
    return tuple(str(written.get(k, "")) for k in PARAMETER_COLUMNS)


def read_rows(out_dir) -> list[dict]:
    """The rows an earlier run of a sweep left in out_dir (its sweep.csv, then its interrupted
    sweep.partial.csv, the later row of a point winning), numbers as numbers."""
    rows = {}
    for name in ("sweep.csv", "sweep.partial.csv"):
        path = Path(out_dir) / name
        if not path.is_file():
            continue
        with open(path, newline="") as fh:
            for row in csv.DictReader(fh):
                rows[point_key(row)] = {k: _number(v) for k, v in row.items()}
    return list(rows.values())


def _number(text: str):
    try:
        return int(text) if text.lstrip("-").isdigit() else float(text)
    except ValueError:
        return text


def run_sweep(sweep: dict, *, progress: bool | None = None, serial: bool = False, on_row=None,
              done: list[dict] = ()) -> list[dict]:
    """Run every point: on a LocalCluster of `workers` processes, or on the Dask scheduler at
    `scheduler`, or in this process with serial=True. Rows come back in grid order;
    `on_row(row)`, if given, gets each as it finishes (PartialTable keeps them on disk). A point
    with an ok row in `done` (read_rows: a sweep run in parts) is not run again: its row is kept."""
    points = grid(sweep)
    build_humans(sweep)   # here, once per person, before any worker needs one
    kept = {point_key(r): r for r in done if r.get("status") == "ok"}
    rows: list[dict | None] = [kept.get(point_key(parameter_columns(p, sweep))) for p in points]
    todo = [i for i, row in enumerate(rows) if row is None]
    bar = tqdm(total=len(points), initial=len(points) - len(todo), desc="sweep", unit="run",
               disable=progress is False)
    if serial or not todo:
        for i in todo:
            rows[i] = run_point(points[i], sweep)
            if on_row is not None:
                on_row(rows[i])
            bar.update(1)
        bar.close()
        return rows
    from dask.distributed import Client, LocalCluster, as_completed
    cluster = None
    if sweep.get("scheduler"):
        client = Client(sweep["scheduler"], timeout="30s")
    else:
        with project_path():
            cluster = LocalCluster(n_workers=sweep["workers"], threads_per_worker=1, processes=True,
                                   dashboard_address=":0")
        client = Client(cluster)
    try:
        futures = {client.submit(run_point, points[i], sweep, pure=False): i for i in todo}
        for future in as_completed(futures):
            i = futures[future]
            try:
                rows[i] = future.result()
            except Exception as exc:  # the worker itself died: still a row with the parameters
                rows[i] = {**parameter_columns(points[i], sweep), "status": "failed",
                           "error": f"{type(exc).__name__}: {exc}"}
            if on_row is not None:
                on_row(rows[i])
            bar.update(1)
    finally:
        bar.close()
        client.close()
        if cluster is not None:
            cluster.close()
    return rows


class PartialTable:
    """sweep.partial.csv in out_dir: every finished row at once (flushed), in the order they
    finish, so an interrupted sweep keeps what it ran; write_sweep removes it when the whole
    table is written."""

    def __init__(self, out_dir, *, resume: bool = False):
        self.path = Path(out_dir) / "sweep.partial.csv"
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if not resume:  # resumed, the rows already there stay (read_rows reads them back)
            self.path.unlink(missing_ok=True)

    def __call__(self, row: dict) -> None:
        first = not self.path.exists()
        with open(self.path, "a", newline="") as fh:
            w = csv.DictWriter(fh, COLUMNS, extrasaction="ignore")
            if first:
                w.writeheader()
            w.writerow(_csv_row(row))


def _csv_row(row: dict) -> dict:
    return {k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()}


def write_sweep(rows: list[dict], out_dir) -> dict[str, Path]:
    """sweep.png (polar: MIIs per minute against heading), sweep.csv, and sweep.parquet when
    pyarrow is installed."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"plot": out / "sweep.png", "table": out / "sweep.csv"}
    polar_plot(rows, paths["plot"])
    with open(paths["table"], "w", newline="") as fh:
        w = csv.DictWriter(fh, COLUMNS, extrasaction="ignore")
        w.writeheader()
        for row in rows:
            w.writerow(_csv_row(row))
    (out / "sweep.partial.csv").unlink(missing_ok=True)  # the whole table is written
    paths["columns"] = out / "sweep.columns.csv"
    with open(paths["columns"], "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["column", "meaning"])
        w.writerows(COLUMN_MEANINGS.items())
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return paths
    paths["parquet"] = out / "sweep.parquet"
    pq.write_table(pa.Table.from_pylist([{k: r.get(k) for k in COLUMNS} for r in rows]), paths["parquet"])
    return paths


def polar_plot(rows: list[dict], path: Path) -> None:
    """MIIs per minute against heading (0 head seas at the top, beam seas at 90 deg): a row of
    panels per person, a panel per sea state (one radial scale down each column, so the persons
    compare), in each the simulated tips (sole leaves FULL), XcoM onsets and MII episodes and
    Graham's count (large hollow squares: an equal count is a marker inside a square), the mean
    over the seeds and deck points of each; zero counts sit on the inner ring, off the centre."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    ok = [r for r in rows if r.get("status") == "ok"]
    persons = list(dict.fromkeys(r["person"] for r in rows)) or ["(no runs)"]
    sea_states = sorted({r["sea_state"] for r in ok}) or [None]
    half = all(0.0 <= r["heading_deg"] <= 180.0 for r in ok)
    width = 2.4 if half else 3.6
    fig, axes = plt.subplots(len(persons), len(sea_states), figsize=(width * len(sea_states), 3.9 * len(persons) + 0.8),
                             squeeze=False, subplot_kw={"projection": "polar"})
    series = (("simulated_tips_per_min", "-", "o", 5, "full", "C0", "sole leaves FULL"),
              ("simulated_xcom_per_min", ":", "^", 6, "full", "C1", "XcoM leaves support"),
              ("simulated_episodes_per_min", "-.", "D", 5, "full", "C2", "MII episodes"),
              ("graham_per_min", "--", "s", 10, "none", "C3", "Graham"))
    for row_axes, person in zip(axes, persons):
        for ax, ss in zip(row_axes, sea_states):
            ax.set_theta_zero_location("N")
            ax.set_theta_direction(-1)
            if half:   # headings 0 to 180 deg (a ship is symmetric): the half disc, drawn larger
                ax.set_thetamin(0.0)
                ax.set_thetamax(180.0)
            ax.tick_params(labelsize=7)
            for key, line, marker, size, fill, color, _ in series:
                by_heading = {}
                for r in ok:
                    value = r.get(key)
                    if r["sea_state"] == ss and r["person"] == person and isinstance(value, (int, float)):
                        by_heading.setdefault(r["heading_deg"], []).append(value)
                h = sorted(by_heading)
                if h:
                    ax.plot([math.radians(x) for x in h], [sum(by_heading[x]) / len(by_heading[x]) for x in h],
                            ls=line, marker=marker, ms=size, fillstyle=fill, color=color)
            ax.set_title(f"{person}\nsea state {ss}" if ss is not None else person, fontsize=9)
    for column in axes.T:   # one radial scale down a column: the persons compare at each sea state
        top = max(max(ax.get_ylim()[1] for ax in column), 0.5)
        for ax in column:
            ax.set_ylim(0.0, top)
            ax.set_rorigin(-0.2 * top)   # the zero ring a circle, not the centre point: zero counts stay visible
    handles = [Line2D([], [], ls=line, marker=marker, ms=size, fillstyle=fill, color=color, label=label)
               for _, line, marker, size, fill, color, label in series]
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=8,
               title="per minute against heading (0: head seas, 90: beam seas)", title_fontsize=8)
    failed = [r for r in rows if r.get("status") != "ok"]
    if failed:
        fig.text(0.5, 1.0, f"{len(failed)} failed runs (see sweep.csv)", ha="center", color="red")
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
