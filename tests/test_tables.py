"""Tables the project transcribes, every entry read: the sea-state table of NATO STANAG 4154,
Graham's standing person, the OpenSim models' segment masses.

test_operability.py checks each sea state's Hs and Tp; here also its Hs range and name, which the
mean Hs is defined from (the middle of the range) and which the reports print. Graham's person
(h = 0.91 m, l/h = 0.25 across and 0.17 along, as co_sim/operability.py cites Graham 1990 and
STANAG 4154) is read through the block and the estimator it parametrises. The OpenSim masses are
checked against their models' published whole-body masses.
"""
import math

import numpy as np
import pytest

from co_sim.operability import SEA_STATES, StandingBlock, graham_ratios
from flier_model.models.human_comparison import GAIT2392, RAJAGOPAL
from flier_model.platforms import ShipDeck

# STANAG 4154 / Bales (1983), open-ocean North Atlantic: state, Hs range (m), Hs mean (m), most
# probable modal period (s), WMO description
NATO_SEA_STATES = [(3, (0.5, 1.25), 0.88, 7.5, "slight"), (4, (1.25, 2.5), 1.88, 8.8, "moderate"),
                   (5, (2.5, 4.0), 3.25, 9.7, "rough"), (6, (4.0, 6.0), 5.0, 12.4, "very rough")]


def test_every_entry_of_the_sea_state_table_is_natos():
    got = [(n, s.hs_range, s.hs, s.tp, s.name) for n, s in SEA_STATES.items() if s.number == n]
    assert got == NATO_SEA_STATES
    for _, (lo, hi), hs, _, _ in NATO_SEA_STATES:  # the mean of the range, to the table's two decimals
        assert round((lo + hi) / 2, 2) == round(hs, 2) or abs((lo + hi) / 2 - hs) <= 0.005


def test_grahams_person_is_the_block_and_the_estimators_default():
    block = StandingBlock()
    assert (block.height, block.half_width / block.height, block.half_length / block.height) == \
        pytest.approx((0.91, 0.25, 0.17), rel=1e-12)
    # the estimator's inertia term h/3 roll_acc uses the same height: against the explicit 0.91 m
    ship = ShipDeck()
    assert ship.initialize(0.0) == []
    t = np.linspace(0.0, 30.0, 301)
    default, explicit = graham_ratios(ship, t), graham_ratios(ship, t, height=0.91)
    assert np.array_equal(default["lateral"], explicit["lateral"])
    assert not np.array_equal(default["lateral"], graham_ratios(ship, t, height=0.95)["lateral"])


@pytest.mark.parametrize("masses, total", [
    (GAIT2392, 75.1646),   # kg: gait2392_thelen2003muscle.osim, the 75.16 kg generic subject
    (RAJAGOPAL, 75.337),   # kg: Rajagopal2016.osim, its 75.337 kg generic subject
])
def test_opensim_segment_masses_add_up_to_the_models_body_mass(masses, total):
    body = sum(m * (2 if name.endswith("_r") else 1) for name, m in masses.items())
    assert math.isclose(body, total, rel_tol=0, abs_tol=1e-9)
