"""Figures, animation and the HTML report, drawn from a result directory.

A result directory is what `flier simulate` writes: results.csv, events.csv, impacts.json and
meta.json (model name, whether the object is still). The figures follow the paper's numbering:
Fig. 8 (a filmstrip at the event instants and between), Figs. 9-12 (joint and base coordinates
and velocities, phases shaded, impacts marked), Figs. 13-14 (ZMP/CoP over time and the x-y path
inside the sole), Fig. 15 (rotation about the edge), Fig. 16 (reaction forces), Table 1 (velocity
jumps and impulses), plus the joint torques (the second paper's Fig. 4).
"""
from __future__ import annotations

import base64
import csv
import html
import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from .contact import Character
from .models import load_model

PHASE_COLOURS = {0: "#dddddd", 1: "#c6e2ff", 2: "#ffe0b3", 3: "#ffc2c2"}


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


@dataclass
class Result:
    """A result directory read back."""

    path: Path
    columns: dict          # name -> np.ndarray
    events: list[dict]
    impacts: list[dict]
    meta: dict

    @classmethod
    def load(cls, directory: str | Path) -> "Result":
        d = Path(directory)
        if not (d / "results.csv").is_file():
            raise ValueError(f"{d} is not a result directory (no results.csv); write one with `flier simulate`")
        with open(d / "results.csv") as fh:
            rows = list(csv.DictReader(fh))
        if not rows:
            raise ValueError(f"{d / 'results.csv'} has no rows")
        cols = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
        events = list(csv.DictReader(open(d / "events.csv"))) if (d / "events.csv").is_file() else []
        impacts = json.loads((d / "impacts.json").read_text())["impacts"] if (d / "impacts.json").is_file() else []
        meta = json.loads((d / "meta.json").read_text()) if (d / "meta.json").is_file() else {}
        return cls(d, cols, events, impacts, meta)

    @property
    def t(self) -> np.ndarray:
        return self.columns["t"]

    def soles(self) -> list[str]:
        return self.meta.get("soles") or sorted({k.split(".")[0] for k in self.columns if k.endswith(".contact")})

    def n_joints(self) -> int:
        return len([k for k in self.columns if k.startswith("q[")])


def phases(result: Result) -> list[tuple[float, float, tuple]]:
    """(start, end, contact characters of every sole) for each span of constant contact."""
    chars = np.column_stack([result.columns[f"{s}.contact"] for s in result.soles()]).astype(int)
    t = result.t
    spans, start = [], 0
    for k in range(1, len(t) + 1):
        if k == len(t) or np.any(chars[k] != chars[start]):
            spans.append((float(t[start]), float(t[min(k, len(t) - 1)]), tuple(chars[start])))
            start = k
    return spans


def _shade(ax, result: Result) -> int:
    """Shade the phases (colour: the first sole's character) and mark the impacts; returns the
    number of shaded spans."""
    spans = phases(result)
    for t0, t1, chars in spans:
        ax.axvspan(t0, t1, color=PHASE_COLOURS[chars[0]], alpha=0.6, lw=0, label="_phase")
    for imp in result.impacts:
        ax.axvline(imp["t"], color="k", ls="--", lw=0.8, label="_impact")
    return len(spans)


def _legend_phases(fig, result: Result) -> None:
    import matplotlib.patches as mpatches
    present = sorted({chars[0] for _, _, chars in phases(result)})
    handles = [mpatches.Patch(color=PHASE_COLOURS[c], label=f"{result.soles()[0]}: {Character(c).name}")
               for c in present]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)


def _time_figure(result: Result, title: str, series: list[tuple[str, list[str], str]]):
    plt = _pyplot()
    fig, axes = plt.subplots(len(series), 1, figsize=(9, 2.3 * len(series) + 0.6), sharex=True, squeeze=False)
    for ax, (label, names, unit) in zip(axes[:, 0], series):
        _shade(ax, result)
        for n in names:
            if n in result.columns:
                ax.plot(result.t, result.columns[n], lw=1.1, label=n)
        ax.set_ylabel(f"{label} ({unit})")
        ax.grid(alpha=0.3)
        if len(names) <= 9:
            ax.legend(fontsize=7, ncol=min(len(names), 6), loc="upper left")
    axes[-1, 0].set_xlabel("t (s)")
    fig.suptitle(title)
    _legend_phases(fig, result)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return fig


def body_points(model, q: np.ndarray):
    """Segment lines (list of (2, 3) arrays) and sole outlines ((5, 3)) of the body at q, world."""
    pm = model.pin_model
    data = pm.createData()
    pin.framesForwardKinematics(pm, data, q)
    lines = []
    for jid in range(2, pm.njoints):
        parent = pm.parents[jid]
        a, b = data.oMi[parent].translation, data.oMi[jid].translation
        if np.linalg.norm(a - b) > 1e-9:
            lines.append(np.array([a, b]))
    # each leaf link: a line from its joint to its mass centre, so hands and head show
    for jid in range(1, pm.njoints):
        if jid not in pm.parents[1:] or jid == 1:
            com = data.oMi[jid].act(pm.inertias[jid].lever)
            lines.append(np.array([data.oMi[jid].translation, com]))
    soles = [np.array([data.oMf[f].translation for f in (*ids, ids[0])]) for ids in model.corner_frame_ids]
    return lines, soles


def configuration(result: Result, k: int) -> np.ndarray:
    """Pinocchio q of row k (built-in models: the basic body frame is its mass centre)."""
    c = result.columns
    n = result.n_joints()
    R = pin.rpy.rpyToMatrix(c["base.roll"][k], c["base.pitch"][k], c["base.yaw"][k])
    quat = pin.Quaternion(R).coeffs()
    return np.concatenate([[c["base.x"][k], c["base.y"][k], c["base.z"][k]], quat,
                           [c[f"q[{j}]"][k] for j in range(1, n + 1)]])


def _draw_body(ax, model, q, plane: tuple[int, int], colour="k"):
    lines, soles = body_points(model, q)
    for seg in lines:
        ax.plot(seg[:, plane[0]], seg[:, plane[1]], color=colour, lw=1.6, solid_capstyle="round")
    for s in soles:
        ax.plot(s[:, plane[0]], s[:, plane[1]], color="tab:blue", lw=1.0)


def _body_size(result: Result) -> float:
    """A view size (m) that fits the body: 1.4 times the basic body's initial height."""
    return max(0.3, 1.4 * float(result.columns["base.z"][0]))


def filmstrip(result: Result, model, *, frames: int = 8):
    """Fig. 8: the body at the event instants and between, front (y-z) and side (x-z) views."""
    plt = _pyplot()
    t = result.t
    events = sorted({float(e["t"]) for e in result.events if e["kind"] not in ("settle",)})
    # frames spread over the whole run, first and last sample included, each moved to an event
    # instant within half a spacing (a fall's end is shown however many events its start has)
    targets = np.linspace(float(t[0]), float(t[-1]), frames)
    half = (targets[1] - targets[0]) / 2 if frames > 1 else np.inf
    marks = [targets[0], targets[-1]]
    for target in targets[1:-1]:
        near = [e for e in events if abs(e - target) < half]
        marks.append(min(near, key=lambda e: abs(e - target)) if near else target)
    idx = sorted({int(np.argmin(np.abs(t - m))) for m in marks})  # one frame per sample
    fig, axes = plt.subplots(2, len(idx), figsize=(1.6 * len(idx) + 1, 6), squeeze=False)
    size = _body_size(result)
    for col, k in enumerate(idx):
        q = configuration(result, k)
        for row, (plane, name) in enumerate((((1, 2), "front"), ((0, 2), "side"))):
            ax = axes[row, col]
            _draw_body(ax, model, q, plane)
            ax.axhline(0.0, color="0.5", lw=0.8)
            ax.set_aspect("equal")
            ax.set_xlim(q[plane[0]] - 0.5 * size, q[plane[0]] + 0.5 * size)
            ax.set_ylim(-0.1 * size, 1.05 * size)
            ax.set_xticks([])
            ax.set_yticks([])
            if row == 0:
                ax.set_title(f"t = {t[k]:.3f} s", fontsize=8)
            if col == 0:
                ax.set_ylabel(name)
    fig.suptitle("Fig. 8: the motion at the event instants and between")
    fig.tight_layout()
    return fig


def sole_path(result: Result, model):
    """Figs. 13-14: ZMP and CoP over time, and the x-y path inside the sole rectangle."""
    plt = _pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
    _shade(ax1, result)
    for n, style in (("zmp.x", "-"), ("zmp.y", "-"), ("cop.x", ":"), ("cop.y", ":")):
        ax1.plot(result.t, result.columns[n], style, label=n, lw=1.3)
    ax1.set_xlabel("t (s)")
    ax1.set_ylabel("m, object frame")
    ax1.legend(fontsize=8)
    ax1.set_title("Fig. 13: ZMP (multibody) and CoP (reactions)")
    if result.meta.get("object_still", True):
        contact = np.column_stack([result.columns[f"{s}.contact"] for s in result.soles()])
        rows = np.nonzero(np.any(contact > 0, axis=1))[0]
        if len(rows):
            _, soles = body_points(model, configuration(result, int(rows[0])))
            for s, name in zip(soles, result.soles()):
                ax2.plot(s[:, 0], s[:, 1], color="tab:blue", lw=1.2)
                ax2.text(s[:, 0].mean(), s[:, 1].max() + 0.005, name, ha="center", fontsize=8, color="tab:blue")
    ax2.plot(result.columns["zmp.x"], result.columns["zmp.y"], lw=1.5, label="ZMP")
    ax2.plot(result.columns["cop.x"], result.columns["cop.y"], ":", lw=1.5, label="CoP")
    ax2.set_aspect("equal")
    ax2.set_xlabel("x (m)")
    ax2.set_ylabel("y (m)")
    ax2.legend(fontsize=8)
    ax2.set_title("Fig. 14: path on the support, with the sole's edges")
    fig.tight_layout()
    return fig


def table1(result: Result):
    """Table 1: the first impact's velocity jumps and impulse components."""
    if not result.impacts:
        return None
    imp = result.impacts[0]
    sole, w = next(iter(imp["sole_impulses"].items()))
    impulse = [*w["force"], *w["torque"]]
    dv = imp["velocity_jump"]
    n = result.n_joints()
    names = ["base vx", "base vy", "base vz", "base wx", "base wy", "base wz"] + [f"q{j}" for j in range(1, n + 1)]
    return {"t": imp["t"], "sole": sole, "impulse": impulse, "velocity_jump": list(zip(names, dv)),
            "energy_lost": imp["energy_lost"]}


def table1_figure(result: Result):
    data = table1(result)
    if data is None:
        return None
    plt = _pyplot()
    rows = [[f"F{k + 1} dt", f"{x:.4f}"] for k, x in enumerate(data["impulse"])]
    rows += [[f"d({name})", f"{x:.4f}"] for name, x in data["velocity_jump"]]
    fig, ax = plt.subplots(figsize=(4.2, 0.22 * len(rows) + 1))
    ax.axis("off")
    ax.table(cellText=rows, colLabels=["quantity", "value"], loc="center").scale(1, 1.1)
    ax.set_title(f"Table 1: impact at t = {data['t']:.6f} s ({data['sole']})\nimpulse N s / N m s, jumps m/s, rad/s",
                 fontsize=9)
    fig.tight_layout()
    return fig


def figures(result: Result) -> dict:
    """Every figure of a result, by name."""
    model = load_model(result.meta.get("model", "paper_humanoid"))
    n = result.n_joints()
    soles = result.soles()
    figs = {
        "fig08_filmstrip": filmstrip(result, model),
        "fig09_joint_coordinates": _time_figure(result, "Fig. 9: joint coordinates", [
            ("q", [f"q[{j}]" for j in range(1, n + 1)], "rad")]),
        "fig10_joint_velocities": _time_figure(result, "Fig. 10: joint velocities", [
            ("dq", [f"dq[{j}]" for j in range(1, n + 1)], "rad/s")]),
        "fig11_base_coordinates": _time_figure(result, "Fig. 11: basic body coordinates (torso mass centre)", [
            ("position", ["base.x", "base.y", "base.z"], "m"),
            ("angles", ["base.roll", "base.pitch", "base.yaw"], "rad")]),
        "fig12_base_velocities": _time_figure(result, "Fig. 12: basic body velocities (world)", [
            ("velocity", ["base.vx", "base.vy", "base.vz"], "m/s"),
            ("angular", ["base.wx", "base.wy", "base.wz"], "rad/s")]),
        "fig13_14_zmp_cop": sole_path(result, model),
        "fig15_edge_rotation": _time_figure(result, "Fig. 15: free rotation about the edge / tilt at the corner", [
            ("rotation", [f"{s}.rotation" for s in soles], "rad")]),
        "fig16_reactions": _time_figure(result, "Fig. 16: reaction forces on the soles (object axes)", [
            (s, [f"{s}.fx", f"{s}.fy", f"{s}.fz"], "N") for s in soles]),
        "joint_torques": _time_figure(result, "Joint torques", [
            ("tau", [f"tau[{j}]" for j in range(1, n + 1)], "N m")]),
    }
    if "hip_mid.dz" in result.columns:
        figs["hip_midpoint"] = _time_figure(result, "Displacement of the hip mid-point", [
            ("displacement", ["hip_mid.dx", "hip_mid.dy", "hip_mid.dz"], "m")])
    t1 = table1_figure(result)
    if t1 is not None:
        figs["table1_impact"] = t1
    return figs


def write_figures(result: Result, out: str | Path | None = None) -> dict[str, list[Path]]:
    """PNG and SVG of every figure into out (default: the result directory's figures/)."""
    plt = _pyplot()
    d = Path(out) if out else result.path / "figures"
    d.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name, fig in figures(result).items():
        paths[name] = []
        for ext in ("png", "svg"):
            p = d / f"{name}.{ext}"
            fig.savefig(p, dpi=110)
            paths[name].append(p)
        plt.close(fig)
    return paths


def animation(result: Result, path: str | Path, *, fps: int = 20, seconds_per_second: float = 1.0) -> Path:
    """A GIF of the motion (front and side views), from the same result."""
    plt = _pyplot()
    from matplotlib.animation import FuncAnimation, PillowWriter
    model = load_model(result.meta.get("model", "paper_humanoid"))
    t = result.t
    times = np.arange(t[0], t[-1] + 1e-12, 1.0 / (fps * seconds_per_second))
    idx = [int(np.argmin(np.abs(t - x))) for x in times]
    fig, axes = plt.subplots(1, 2, figsize=(6, 4))
    q0 = configuration(result, 0)
    height = _body_size(result)

    def draw(i):
        k = idx[i]
        q = configuration(result, k)
        for ax, plane, name in ((axes[0], (1, 2), "front"), (axes[1], (0, 2), "side")):
            ax.clear()
            _draw_body(ax, model, q, plane)
            ax.axhline(0.0, color="0.5", lw=0.8)
            ax.set_xlim(q0[plane[0]] - 0.6 * height, q0[plane[0]] + 0.6 * height)
            ax.set_ylim(-0.1 * height, 1.1 * height)
            ax.set_aspect("equal")
            ax.set_title(f"{name}, t = {t[k]:.3f} s", fontsize=9)
        return []

    anim = FuncAnimation(fig, draw, frames=len(idx), blit=False)
    path = Path(path)
    anim.save(path, writer=PillowWriter(fps=fps))
    plt.close(fig)
    return path


def _png_data_uri(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


def report(result: Result, path: str | Path | None = None) -> Path:
    """One self-contained HTML page: the animation and every figure first, then the event
    table and Table 1."""
    plt = _pyplot()
    path = Path(path) if path else result.path / "report.html"
    gif = animation(result, result.path / "animation.gif")
    gif_uri = "data:image/gif;base64," + base64.b64encode(gif.read_bytes()).decode()
    parts = [f"<h1>{html.escape(result.meta.get('scenario', result.path.name))}</h1>",
             f"<p>model: {html.escape(result.meta.get('model', '?'))}; "
             f"stop: {html.escape(result.meta.get('stop_reason', ''))}</p>",
             f'<h2>Animation</h2><img class="figure" alt="animation" src="{gif_uri}">']
    for name, fig in figures(result).items():
        parts.append(f'<h2>{html.escape(name)}</h2>'
                     f'<img class="figure" alt="{html.escape(name)}" src="{_png_data_uri(fig)}">')
        plt.close(fig)
    parts.append("<h2>Event log</h2>"
                 "<table><tr><th>t (s)</th><th>event</th><th>sole</th><th>before</th><th>after</th></tr>")
    for e in result.events:
        cells = "".join(f"<td>{html.escape(str(e[k]))}</td>" for k in ("t", "kind", "sole", "before", "after"))
        parts.append("<tr>" + cells + "</tr>")
    parts.append("</table>")
    t1 = table1(result)
    if t1:
        parts.append(f"<h2>Table 1: impact at t = {t1['t']:.9f} s</h2><table><tr><th>impulse</th><th>value</th></tr>")
        labels = ["F_x dt (N s)", "F_y dt (N s)", "F_z dt (N s)", "M_x dt (N m s)", "M_y dt (N m s)", "M_z dt (N m s)"]
        parts += [f"<tr><td>{a}</td><td>{b:.4f}</td></tr>" for a, b in zip(labels, t1["impulse"])]
        parts.append("</table><table><tr><th>velocity jump</th><th>value</th></tr>")
        parts += [f"<tr><td>{html.escape(a)}</td><td>{b:.4f}</td></tr>" for a, b in t1["velocity_jump"]]
        parts.append(f"</table><p>kinetic energy lost: {t1['energy_lost']:.4f} J</p>")
    page = ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>flier report</title><style>"
            "body{font-family:sans-serif;max-width:1200px;margin:auto}table{border-collapse:collapse;margin:8px 0}"
            "td,th{border:1px solid #ccc;padding:2px 6px;font-size:13px}img.figure{max-width:100%}</style></head><body>"
            + "\n".join(parts) +
            "<script>window.addEventListener('load',function(){var i=Array.from(document.images);"
            "document.body.dataset.images=i.length;"
            "document.body.dataset.imagesLoaded=i.every(function(x){return x.complete&&x.naturalWidth>0});});</script>"
            "</body></html>")
    path.write_text(page)
    return path


def verification_figures(vr, out: str | Path) -> dict[str, list[Path]]:
    """Figs. 4-6 of the verification: key joints, compensating waist joints, ZMP deviation."""
    plt = _pyplot()
    from .verification import KEY
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    figs = {}
    for key, title, columns in (
            ("fig04_key_joints", "Fig. 4: leg key joints of the half step (prescribed)", KEY),
            ("fig05_compensation", "Fig. 5: compensating joints, from the two ZMP conditions",
             {0: "q1 waist pitch", 1: "q2 waist roll"})):
        fig, ax = plt.subplots(figsize=(8, 4))
        for j, name in columns.items():
            ax.plot(vr.t, vr.q[:, j], label=name)
        ax.set(xlabel="t (s)", ylabel="rad", title=title)
        ax.legend()
        ax.grid(alpha=0.3)
        figs[key] = fig
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(vr.t, vr.zmp_general[:, 0], label="x: general model (reactions)")
    ax.plot(vr.t, vr.zmp_general[:, 1], label="y: general model (reactions)")
    ax.plot(vr.t, vr.zmp_classical[:, 0], ":", label="x: classical synthesis")
    ax.plot(vr.t, vr.zmp_classical[:, 1], ":", label="y: classical synthesis")
    ax.set(xlabel="t (s)", ylabel="m (support foot frame)",
           title=f"Fig. 6: ZMP deviation from the foot origin (largest {vr.max_deviation:.2e} m)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    figs["fig06_zmp_deviation"] = fig
    paths = {}
    for name, fig in figs.items():
        paths[name] = [d / f"{name}.{ext}" for ext in ("png", "svg")]
        for p in paths[name]:
            fig.savefig(p, dpi=110)
        plt.close(fig)
    return paths
