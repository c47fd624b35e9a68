"""Flier.fmu: the paper's 18-joint humanoid (see fmu_src/README.md for its interface)."""
from cosim_slave import CoSimSlave

from flier_model.cosim import CoSimFlier
from flier_model.models import paper_humanoid
from flier_model.models.paper_humanoid import DEMO_DROP_HEIGHT, DEMO_POSTURE


class Flier(CoSimSlave):
    description = ("The 18-joint humanoid of Potkonjak et al. (Tables 2, 3): free flight, plastic impact, "
                   "contact motion and changes of contact character on a platform whose motion is an input")

    def make_core(self):
        return CoSimFlier(paper_humanoid(q_reference=DEMO_POSTURE), initial_height=DEMO_DROP_HEIGHT, support=1)
