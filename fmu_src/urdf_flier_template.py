"""An FMU of a URDF model; `flier build --urdf` copies this file under the model's class name,
with model.urdf and urdf_model.json next to it in resources/: the soles as resolved at build
time (centre, size, orientation as rpy in the link), the standing reference posture and the
holding gains (see flier_model/urdf_setup.py)."""
import json
from pathlib import Path

from cosim_slave import CoSimSlave

from flier_model.cosim import CoSimFlier
from flier_model.model import FlierModel, Sole

HERE = Path(__file__).resolve().parent


class UrdfFlier(CoSimSlave):
    description = "A floating-base URDF model with rectangular soles, built by `flier build --urdf`"

    def make_core(self):
        # this instance's own resources: another URDF FMU of the same class name loaded in the
        # same host shares this module (Python imports it once) but not its files
        has_own_files = self.resources and (Path(self.resources) / "urdf_model.json").is_file()
        here = Path(self.resources) if has_own_files else HERE
        spec = json.loads((here / "urdf_model.json").read_text())
        soles = [Sole(s["name"], s["link"], tuple(s.get("center", (0.0, 0.0, 0.0))),
                      float(s["length"]), float(s["width"]), rpy=tuple(s["rpy"]) if "rpy" in s else None)
                 for s in spec["soles"]]
        model = FlierModel.from_urdf(here / "model.urdf", soles=soles, name=spec["name"],
                                     q_reference=spec.get("q_reference"), k=spec.get("k"), b=spec.get("b"))
        return CoSimFlier(model, initial_height=spec["initial_height"], support=spec["support"])
