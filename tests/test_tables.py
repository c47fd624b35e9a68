"""Tables the project transcribes, every entry read: the sea-state table of NATO STANAG 4154.

test_operability.py checks each state's Hs and Tp; here also its Hs range and name, which the
mean Hs is defined from (the middle of the range) and which the reports print.
"""
from co_sim.operability import SEA_STATES

# STANAG 4154 / Bales (1983), open-ocean North Atlantic: state, Hs range (m), Hs mean (m), most
# probable modal period (s), WMO description
NATO_SEA_STATES = [(3, (0.5, 1.25), 0.88, 7.5, "slight"), (4, (1.25, 2.5), 1.88, 8.8, "moderate"),
                   (5, (2.5, 4.0), 3.25, 9.7, "rough"), (6, (4.0, 6.0), 5.0, 12.4, "very rough")]


def test_every_entry_of_the_sea_state_table_is_natos():
    got = [(n, s.hs_range, s.hs, s.tp, s.name) for n, s in SEA_STATES.items() if s.number == n]
    assert got == NATO_SEA_STATES
    for _, (lo, hi), hs, _, _ in NATO_SEA_STATES:  # the mean of the range, to the table's two decimals
        assert round((lo + hi) / 2, 2) == round(hs, 2) or abs((lo + hi) / 2 - hs) <= 0.005
