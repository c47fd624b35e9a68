"""Segment masses of the de Leva person (`human_model`) next to two other human models: a plot
and a Markdown table, for README.md ("A person from height and mass").

    python -m flier_model.models.human_comparison [--out results/human] [--height 1.80 --mass 80 --sex male]

Compared with:
- example-robot-data's human.urdf (installed with this project; masses read from the file with
  Pinocchio, by link name);
- OpenSim's gait2392 and Rajagopal et al. (2016, "Full-body musculoskeletal model for
  muscle-driven simulation of human gait", IEEE TBME 63(10)) generic models, the masses below
  as their model files give them (gait2392_thelen2003muscle.osim and Rajagopal2016.osim of
  the opensim-models collection; read there, not shipped here). gait2392 has no arms: its torso
  carries them, and its row is marked so.

Rows are this model's links; each other model's bodies are assigned to them as ROWS says
[choice: the patella, which moves with the shank, goes with it].
"""
from __future__ import annotations

import argparse
from pathlib import Path

# row label, this model's link, human.urdf links, gait2392 bodies, Rajagopal bodies (one side for paired rows)
ROWS = (
    ("trunk with head", "trunk", ("middle_thorax", "middle_abdomen", "middle_head", "left_clavicle", "right_clavicle"),
     ("torso",), ("torso",)),
    ("pelvis", "pelvis", ("middle_pelvis",), ("pelvis",), ("pelvis",)),
    ("upper arm (each)", "right_upper_arm", ("right_upperarm",), (), ("humerus_r",)),
    ("forearm and hand (each)", "right_forearm", ("right_lowerarm", "right_hand"), (),
     ("ulna_r", "radius_r", "hand_r")),
    ("thigh (each)", "right_thigh", ("right_upperleg",), ("femur_r",), ("femur_r",)),
    ("shank (each)", "right_shank", ("right_lowerleg",), ("tibia_r",), ("tibia_r", "patella_r")),
    ("foot (each)", "right_foot", ("right_foot",), ("talus_r", "calcn_r", "toes_r"), ("talus_r", "calcn_r", "toes_r")),
)
# kg, per body, right side (the left side equal), from the model files named in the docstring
GAIT2392 = {"pelvis": 11.777, "femur_r": 9.3014, "tibia_r": 3.7075, "talus_r": 0.1, "calcn_r": 1.25,
            "toes_r": 0.2166, "torso": 34.2366}
RAJAGOPAL = {"pelvis": 11.777, "femur_r": 9.3014, "tibia_r": 3.7075, "patella_r": 0.0862, "talus_r": 0.1,
             "calcn_r": 1.25, "toes_r": 0.2166, "torso": 26.8266, "humerus_r": 2.0325, "ulna_r": 0.6075,
             "radius_r": 0.6075, "hand_r": 0.4575}
PAIRED_SUFFIX = "_r"


def _opensim_total(masses: dict[str, float]) -> float:
    return sum(m * (2 if name.endswith(PAIRED_SUFFIX) else 1) for name, m in masses.items())


def human_urdf_masses() -> dict[str, float]:
    """Link name -> mass (kg) of example-robot-data's human.urdf, read with Pinocchio."""
    import pinocchio as pin

    from . import example_robot_data_file

    pm = pin.buildModelFromUrdf(str(example_robot_data_file("human_description/robots/human.urdf")),
                                pin.JointModelFreeFlyer())
    bodies = [f for f in pm.frames if f.type == pin.FrameType.BODY]
    # Pinocchio lumps the links fixed together on one joint; human.urdf has no fixed joints, so
    # each joint carries exactly one link's mass
    if len({f.parentJoint for f in bodies}) != len(bodies):
        raise ValueError("human.urdf has links fixed together: their masses cannot be told apart by link")
    return {f.name: pm.inertias[f.parentJoint].mass for f in bodies}


def comparison(height: float = 1.80, mass: float = 80.0, sex: str = "male") -> tuple[list[str], dict[str, list]]:
    """(row labels, {model name: [(kg or None, % of its total or None) per row] + [(total kg, 100)]})."""
    from .human import human_model

    model = human_model(height, mass, sex)
    # each link of the description has its own joint or is massless (the connectors)
    ours = {seg.name: seg.mass for seg in model.description.segments}
    urdf = human_urdf_masses()
    columns = {f"this model ({height:g} m, {mass:g} kg, {sex})": (ours, model.total_mass, lambda r: (r[1],)),
               "human.urdf": (urdf, sum(urdf.values()), lambda r: r[2]),
               "OpenSim gait2392": (GAIT2392, _opensim_total(GAIT2392), lambda r: r[3]),
               "OpenSim Rajagopal": (RAJAGOPAL, _opensim_total(RAJAGOPAL), lambda r: r[4])}
    table = {}
    for name, (masses, total, bodies) in columns.items():
        cells = []
        for row in ROWS:
            names = bodies(row)
            kg = sum(masses[b] for b in names) if names else None
            cells.append((kg, None if kg is None else 100.0 * kg / total))
        cells.append((total, 100.0))
        table[name] = cells
    return [r[0] for r in ROWS] + ["total"], table


def markdown(labels: list[str], table: dict[str, list]) -> str:
    names = list(table)
    lines = ["| segment | " + " | ".join(names) + " |", "| --- |" + " --- |" * len(names)]
    for i, label in enumerate(labels):
        cells = []
        for name in names:
            kg, pct = table[name][i]
            if kg is None:
                cells.append("in the torso" if "gait2392" in name else "-")
            else:
                note = " (with arms)" if "gait2392" in name and label == "trunk with head" else ""
                cells.append(f"{kg:.2f} kg, {pct:.2f} %{note}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(labels: list[str], table: dict[str, list], path: Path) -> Path:
    """Grouped bars of each segment's share of its model's mass (%)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    rows = labels[:-1]
    x = np.arange(len(rows))
    width = 0.8 / len(table)
    fig, ax = plt.subplots(figsize=(9, 4.2))
    for k, (name, cells) in enumerate(table.items()):
        pct = [np.nan if c[1] is None else c[1] for c in cells[:-1]]
        ax.bar(x + (k - (len(table) - 1) / 2) * width, pct, width, label=name)
    ax.set_xticks(x, rows, rotation=20, ha="right")
    ax.set_ylabel("% of the body's mass")
    ax.set_title("Segment masses: a de Leva (1996) person and three other human models")
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="results/human",
                        help="directory of the plot and table (default results/human)")
    parser.add_argument("--height", type=float, default=1.80, help="stature, m")
    parser.add_argument("--mass", type=float, default=80.0, help="body mass, kg")
    parser.add_argument("--sex", default="male", help="male or female")
    args = parser.parse_args(argv)
    labels, table = comparison(args.height, args.mass, args.sex)
    out = Path(args.out)
    png = plot(labels, table, out / "segment_masses.png")
    text = markdown(labels, table)
    (out / "segment_masses.md").write_text(text)
    print(f"plot: {png}\ntable: {out / 'segment_masses.md'}\n\n{text}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
