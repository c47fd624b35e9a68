"""Posture.fmu: a posture controller for the standing paper humanoid (see flier_model/posture.py)."""
from cosim_slave import CoSimSlave

from flier_model import posture


class Posture(CoSimSlave):
    description = ("Posture controller for Flier.fmu: gravity-aligned references on a tilting deck, an ankle and a "
                   "frontal hip load/unload strategy on the mass centre's lean over the soles, a sagittal hip "
                   "strategy (off at hip.gain 0); its outputs drive q_ref, dq_ref, tau_ff")

    def make_core(self):
        return posture.PostureController()
