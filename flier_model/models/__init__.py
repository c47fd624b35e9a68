"""Built-in models and URDF models found on disk."""
from __future__ import annotations

from importlib import metadata
from pathlib import Path

from ..description import Description, Segment
from ..model import FlierModel, Sole
from .bioloid import bioloid
from .paper_humanoid import paper_humanoid


def rigid_box(*, length: float, width: float, height: float, mass: float) -> FlierModel:
    """A flier with no joints: a uniform box (m, kg) with its bottom face as the sole.

    The sole's x axis is along `length`; the basic body frame is at the box centre.
    """
    for name, value in (("length", length), ("width", width), ("height", height), ("mass", mass)):
        if not value > 0:
            raise ValueError(f"rigid_box: {name} must be > 0, got {value}")
    desc = Description("box", [Segment("box", mass, "box", (length, width, height), (0, 0, 0))])
    return FlierModel.from_description(desc, soles=[Sole("bottom", "box", (0, 0, -height / 2), length, width)])


def example_robot_data_file(relative: str) -> Path:
    """Path of a file shipped in the installed `example-robot-data` wheel (nothing downloaded).

    Args:
        relative: path under `share/example-robot-data/robots`, e.g.
            "talos_data/robots/talos_reduced.urdf".
    Raises:
        ValueError: the package is not installed or has no such file.
    """
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        raise ValueError("example-robot-data is not installed: pip install example-robot-data") from None
    suffix = "share/example-robot-data/robots/" + relative
    for f in dist.files or ():
        if str(f).endswith(suffix):
            return Path(dist.locate_file(f))
    raise ValueError(f"example-robot-data has no file {relative!r}")


# [choice] Talos sole: the contact rectangle used by the Talos controllers (0.21 m x 0.138 m)
# centred on the sole link, which the URDF places 0.107 m below the ankle.
TALOS_SOLE_LENGTH, TALOS_SOLE_WIDTH = 0.21, 0.138
TALOS_SRDF = "talos_data/srdf/talos.srdf"


def talos_reduced() -> FlierModel:
    """PAL Robotics' Talos (reduced, 32 joints) from example-robot-data, standing in its SRDF
    "half_sitting" posture (knees bent 0.86 rad, made exactly level by `standing_posture`) with
    gains that hold it (`flier_model.urdf_setup.holding_gains`)."""
    path = example_robot_data_file("talos_data/robots/talos_reduced.urdf")
    soles = [Sole(f"{s}_foot", f"{s}_sole_link", (0.0, 0.0, 0.0), TALOS_SOLE_LENGTH, TALOS_SOLE_WIDTH)
             for s in ("right", "left")]
    return FlierModel.from_urdf(path, soles=soles, name="talos_reduced", srdf=example_robot_data_file(TALOS_SRDF),
                                posture="half_sitting")


BUILT_IN = {"paper_humanoid": paper_humanoid, "bioloid": bioloid, "talos_reduced": talos_reduced}


def named(registry: dict, name: str, what: str):
    """Call the factory `registry[name]`, or say which names there are."""
    try:
        factory = registry[name]
    except KeyError:
        raise ValueError(f"unknown {what} {name!r}; choose one of {sorted(registry)}") from None
    return factory()


def load_model(name: str) -> FlierModel:
    """A built-in model by name (see BUILT_IN)."""
    return named(BUILT_IN, name, "model")
