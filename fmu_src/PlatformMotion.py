"""PlatformMotion.fmu: see flier_model/platforms.py for its equations."""
from cosim_slave import CoSimSlave

from flier_model import platforms


class PlatformMotion(CoSimSlave):
    description = platforms.PlatformMotion.__doc__.split("\n\n")[0].replace("\n", " ")

    def make_core(self):
        return platforms.PlatformMotion()
