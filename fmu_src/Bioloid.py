"""Bioloid.fmu: the second paper's 10-joint Bioloid, standing in double support by default."""
from cosim_slave import CoSimSlave

from flier_model.cosim import CoSimFlier
from flier_model.models import bioloid


class Bioloid(CoSimSlave):
    description = "The 10-joint Bioloid humanoid (legs) on a platform whose motion is an input"

    def make_core(self):
        return CoSimFlier(bioloid(), initial_height=0.0, support=3)
