"""Human.fmu: a person from stature, mass and sex (de Leva 1996 on the paper humanoid's 18
joints, flier_model/models/human.py); `flier build --human` copies this file with the person's
numbers in resources/human_model.json. Its variables are Flier.fmu's; by default it stands on
both soles in the "stand" posture with the holding gains of human_model."""
import json
from pathlib import Path

from cosim_slave import CoSimSlave

from flier_model.cosim import CoSimFlier
from flier_model.models.human import human_model

HERE = Path(__file__).resolve().parent


class Human(CoSimSlave):
    description = "A person from stature, mass and sex (de Leva 1996 segments, the paper humanoid's 18 joints)"

    def make_core(self):
        # this instance's own resources: another Human.fmu (another person) loaded in the same host
        # shares this module (Python imports it once) but not its files
        has_own_files = self.resources and (Path(self.resources) / "human_model.json").is_file()
        here = Path(self.resources) if has_own_files else HERE
        spec = json.loads((here / "human_model.json").read_text())
        model = human_model(spec["height"], spec["mass"], spec["sex"])
        return CoSimFlier(model, initial_height=spec["initial_height"], support=spec["support"])
