"""Recording a run: named output quantities at sample times, the event log, the impacts.

One function, `snapshot`, defines every output quantity with its unit and frame; the CSV
writer, the CLI and the FMU all read it, so a quantity has one definition.

Frames: world W (z up); object O (the platform); sole frames S. Velocities of the basic body
are world-axes velocities of its mass centre and its world angular velocity.
"""
from __future__ import annotations

import csv
import functools
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
from tqdm import tqdm

from .contact import Character, character_of, free_axis_of_edge
from .dynamics import Evaluation
from .model import FlierModel
from .objects import matrix_to_rpy
from .spatial import cross
from .zmp import cop, zmp


def base_report(model: FlierModel, data: pin.Data, q: np.ndarray, v: np.ndarray):
    """Position (W) of the basic body's mass centre, its roll/pitch/yaw (Z-Y-X), the world
    velocity of that point and the world angular velocity. Needs forwardKinematics done."""
    M = data.oMi[1]
    lever = model.pin_model.inertias[1].lever
    p = M.act(lever)
    R = M.rotation
    w_body = v[3:6]
    vel = R @ (v[:3] + cross(w_body, lever))
    return p, matrix_to_rpy(R), vel, R @ w_body


def free_rotation(contact, fk, obj) -> float:
    """The free rotation of an EDGE contact about its edge (rad, from the anchor), or the
    tilt of the sole against the surface for a CORNER contact; 0 otherwise."""
    if contact is None or contact.character in (Character.NONE, Character.FULL):
        return 0.0
    R_rel = obj.R.T @ fk.R_S
    if contact.character == Character.CORNER:
        return float(np.arccos(np.clip(R_rel[2, 2], -1.0, 1.0)))
    axis = free_axis_of_edge(contact)
    a, b = contact.edge_corners()
    sign = 1.0 if (a, b) in ((0, 1), (1, 2)) else -1.0  # positive: the sole lifts off the surface
    return float(sign * pin.log3(contact.anchor_R.T @ R_rel)[axis])


def slip_speed(contact, rows) -> float:
    """Speed (m/s) of a slipping contact's constraint point relative to the object; 0 else."""
    if contact is None or contact.slip is None or rows is None:
        return 0.0
    s_dot = rows.all_rows.s_dot
    return float(np.hypot(s_dot[0], s_dot[1]))


@functools.lru_cache(maxsize=None)
def _vector_names(n: int) -> dict[str, tuple[str, ...]]:
    """The output names of the vector quantities of a flier with n joints (built once)."""
    return {"base": tuple(f"base.{k}"
                          for k in ("x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz", "wx", "wy", "wz")),
            "q": tuple(f"q[{j}]" for j in range(1, n + 1)), "dq": tuple(f"dq[{j}]" for j in range(1, n + 1)),
            "tau": tuple(f"tau[{j}]" for j in range(1, n + 1)),
            "com": tuple(f"com.{k}" for k in ("x", "y", "z", "vx", "vy", "vz"))}


def snapshot(model: FlierModel, data: pin.Data, ev: Evaluation, contacts, soft_contact=None) -> dict[str, float]:
    """Every output quantity at one instant, by name (see README for units and frames);
    `soft_contact` (the run's SoftContact) reports a compliant sole's contact from its corner
    spheres."""
    pm = model.pin_model
    out: dict[str, float] = {"t": float(ev.t)}
    pin.forwardKinematics(pm, data, ev.q, ev.v)
    p, rpy, vel, w = base_report(model, data, ev.q, ev.v)
    names = _vector_names(model.n)
    out.update(zip(names["base"], np.concatenate([p, rpy, vel, w]).tolist()))
    out.update(zip(names["q"], ev.q[7:].tolist()))
    out.update(zip(names["dq"], ev.v[6:].tolist()))
    out.update(zip(names["tau"], np.asarray(ev.tau, dtype=float).tolist()))
    com = pin.centerOfMass(pm, data, ev.q, ev.v)
    out.update(zip(names["com"], np.concatenate([com, data.vcom[0]]).tolist()))
    soft = ev.soft
    in_contact = any(r is not None for r in ev.reactions) or (soft is not None and soft.points.shape[0] > 0)
    p_zmp = zmp(model, data, ev) if in_contact else np.full(2, np.nan)
    p_cop = cop(ev) if in_contact else np.full(2, np.nan)
    out["zmp.x"], out["zmp.y"] = float(p_zmp[0]), float(p_zmp[1])
    out["cop.x"], out["cop.y"] = float(p_cop[0]), float(p_cop[1])
    RO = ev.obj.R
    for i, sole in enumerate(model.soles):
        c, r = contacts[i], ev.reactions[i]
        ch = c.character if c is not None else Character.NONE
        out[f"{sole.name}.contact"] = int(ch)
        out[f"{sole.name}.m"] = ch.m
        f = RO.T @ r.force if r is not None else np.zeros(3)
        tq = RO.T @ r.torque if r is not None else np.zeros(3)
        for key, val in zip(("fx", "fy", "fz", "tx", "ty", "tz"), (*f, *tq)):
            out[f"{sole.name}.{key}"] = float(val)
        out[f"{sole.name}.rotation"] = free_rotation(c, ev.feet[i], ev.obj)
        out[f"{sole.name}.slip"] = int(c is not None and c.slip is not None)
        out[f"{sole.name}.slip_speed"] = slip_speed(c, ev.rows[i])
        if i in ev.compliant and soft_contact is not None and ev.soft is not None:
            out.update(compliant_sole_report(soft_contact, ev, i))
    sole_links = {sole.link for sole in model.soles}
    touching = soft.touching if soft is not None else ()
    out["fallen"] = int(any(link not in sole_links for link in touching))
    out["soft.contacts"] = int(soft.points.shape[0]) if soft is not None else 0
    out["soft.penetration"] = float(soft.penetration) if soft is not None else 0.0
    out["energy.kinetic"] = float(0.5 * ev.v @ ev.H @ ev.v)
    out["energy.potential"] = float(-model.total_mass * pm.gravity.linear @ com)
    return out


def compliant_sole_report(soft, ev: Evaluation, i: int) -> dict[str, float]:
    """A compliant sole's outputs from its corner spheres: the character of the corners that
    touch (as a rigid sole's), their total force and torque about the sole centre (platform
    axes), and their mean slip speed; it slips while that is above the soft law's v_s (where
    its friction has reached the cone)."""
    name = soft.model.soles[i].name
    corners, rows = soft.sole_touch(ev.soft, i)
    ch = character_of(corners)
    f = ev.soft.forces[rows]
    force = f.sum(axis=0)
    torque = np.cross(ev.soft.points[rows] - ev.feet[i].p_center, f).sum(axis=0)
    speed = float(np.linalg.norm(ev.soft.velocities[rows], axis=1).mean()) if len(rows) else 0.0
    RO = ev.obj.R
    out = {f"{name}.contact": int(ch), f"{name}.m": ch.m, f"{name}.slip": int(speed > soft.law.slip_speed),
           f"{name}.slip_speed": speed}
    for key, val in zip(("fx", "fy", "fz", "tx", "ty", "tz"), (*(RO.T @ force), *(RO.T @ torque))):
        out[f"{name}.{key}"] = float(val)
    return out


@dataclass
class RunResult:
    """A finished run: sampled outputs, event log, impacts and why it ended."""

    model: FlierModel
    rows: list[dict] = field(default_factory=list)
    events: list = field(default_factory=list)
    impacts: list = field(default_factory=list)
    stop_reason: str = "end time reached"
    meta: dict = field(default_factory=dict)

    def column(self, name: str) -> np.ndarray:
        return np.array([r[name] for r in self.rows])

    def write(self, directory: str | Path) -> dict[str, Path]:
        """Write results.csv, events.csv and impacts.json into `directory`; return the paths."""
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        paths = {"results": d / "results.csv", "events": d / "events.csv", "impacts": d / "impacts.json",
                 "meta": d / "meta.json"}
        paths["meta"].write_text(json.dumps({**self.meta, "stop_reason": self.stop_reason}, indent=2))
        with open(paths["results"], "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(self.rows[0]))
            w.writeheader()
            for row in self.rows:
                w.writerow({k: f"{v:.12g}" if isinstance(v, float) else v for k, v in row.items()})
        with open(paths["events"], "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["t", "kind", "sole", "before", "after", "detail"])
            for e in self.events:
                detail = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in e.detail.items()}
                w.writerow([f"{e.t:.12g}", e.kind, e.sole, e.before.name, e.after.name, json.dumps(detail)])
        impacts = []
        for imp in self.impacts:
            impacts.append({
                "t": imp.t, "impulse_world": imp.impulse.tolist(), "energy_lost": imp.energy_lost,
                "velocity_jump": imp.dv.tolist(),
                "sole_impulses": {k: {"force": f.tolist(), "torque": tq.tolist()}
                                  for k, (f, tq) in imp.sole_impulses.items()},
            })
        paths["impacts"].write_text(json.dumps({"stop_reason": self.stop_reason, "impacts": impacts}, indent=2))
        return paths


class Progress:
    """A progress bar (tqdm) over simulated time on stderr, shown when stderr is a terminal
    unless forced; `update` takes the time reached (s), not an increment."""

    def __init__(self, total: float, *, label: str = "simulating", enabled: bool | None = None):
        self.bar = tqdm(total=float(total), desc=label, unit="s", disable=not (sys.stderr.isatty() if enabled is None
                                                                               else enabled),
                        bar_format="{desc} {bar} {percentage:3.0f}%  t = {n:.3f} of {total:.3f} s  ({elapsed} wall)")

    def update(self, value: float) -> None:
        self.bar.update(float(value) - self.bar.n)

    def close(self) -> None:
        self.bar.close()


def run_and_record(sim, t_end: float, *, dt: float = 1e-3, progress: bool | None = None, stop=None,
                   extra=None) -> RunResult:
    """Run a Simulator to t_end, sampling every `dt` seconds (and at t0) into a RunResult."""
    if not (np.isfinite(t_end) and t_end > sim.t):
        raise ValueError(f"t_end must be finite and after the start time {sim.t} s, got {t_end}")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be finite and > 0 s, got {dt}")
    result = RunResult(sim.model)
    data = sim.model.pin_model.createData()
    bar = Progress(t_end - sim.t, enabled=progress)
    t0 = sim.t

    def record(ev):
        row = snapshot(sim.model, data, ev, sim.contacts, sim.soft)
        if extra is not None:
            row.update(extra(sim.model, data, ev))
        result.rows.append(row)
        bar.update(ev.t - t0)

    record(sim.reached())
    n = int(np.floor((t_end - t0) / dt + 1e-9))
    status = sim.advance(t_end, sample_times=t0 + dt * np.arange(1, n + 1), on_sample=record, stop=stop)
    bar.close()
    result.events, result.impacts = list(sim.events), list(sim.impacts)
    result.stop_reason = status.message
    return result
