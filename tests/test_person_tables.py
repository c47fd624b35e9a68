"""de Leva's (1996) Table 4, every entry of both sexes, and the assembled person's link inertias.

The published values are transcribed once here, from de Leva P., "Adjustments to
Zatsiorsky-Seluyanov's segment inertia parameters", J. Biomech. 29(9):1223-1230, 1996, Table 4
(the segment definitions with the endpoints of flier_model/models/human.py's docstring), and
cross-checked against an independent transcription of the same table (Gurchiek's deleva.m
lookup table): they agree on all 120 entries. The model's links are then rebuilt from this
transcription and the placement rules of human.py's docstring (not from its code), and compared
with the inertias Pinocchio carries, for both sexes.
"""
import numpy as np
import pinocchio as pin
import pytest

from flier_model.models.human import DE_LEVA, SAMPLE_STATURE, human_model

# segment: female (length mm, mass %, CM %, r_sag %, r_trv %, r_lon %), male (the same)
TABLE_4 = {
    "head": ((200.2, 6.68, 58.94, 33.0, 35.9, 31.8), (203.3, 6.94, 59.76, 36.2, 37.6, 31.2)),
    "upper_trunk": ((142.5, 15.45, 20.77, 74.6, 50.2, 71.8), (170.7, 15.96, 29.99, 71.6, 45.4, 65.9)),
    "middle_trunk": ((205.3, 14.65, 45.12, 43.3, 35.4, 41.5), (215.5, 16.33, 45.02, 48.2, 38.3, 46.8)),
    "lower_trunk": ((181.5, 12.47, 49.20, 43.3, 40.2, 44.4), (145.7, 11.17, 61.15, 61.5, 55.1, 58.7)),
    "upper_arm": ((275.1, 2.55, 57.54, 27.8, 26.0, 14.8), (281.7, 2.71, 57.72, 28.5, 26.9, 15.8)),
    "forearm": ((264.3, 1.38, 45.59, 26.1, 25.7, 9.4), (268.9, 1.62, 45.74, 27.6, 26.5, 12.1)),
    "hand": ((78.0, 0.56, 74.74, 53.1, 45.4, 33.5), (86.2, 0.61, 79.00, 62.8, 51.3, 40.1)),
    "thigh": ((368.5, 14.78, 36.12, 36.9, 36.4, 16.2), (422.2, 14.16, 40.95, 32.9, 32.9, 14.9)),
    "shank": ((432.3, 4.81, 44.16, 27.1, 26.7, 9.3), (434.0, 4.33, 44.59, 25.5, 24.9, 10.3)),
    "foot": ((228.3, 1.29, 40.14, 29.9, 27.9, 13.9), (258.1, 1.37, 44.15, 25.7, 24.5, 12.4)),
}
STATURE_MM = {"female": 1735.0, "male": 1741.0}   # de Leva's samples' mean statures
MASS_SUM = {"female": 99.99, "male": 100.00}      # Table 4's masses, single segments once, paired twice
COLUMNS = ("length", "mass", "com", "r_sag", "r_trv", "r_lon")
SEX_COLUMN = {"female": 0, "male": 1}
ANKLE_HEIGHT_RATIO = 0.039  # Drillis and Contini (1966): the ankle above the sole, of stature
PEOPLE = [(1.80, 80.0, "male"), (1.68, 62.0, "female"), (1.55, 48.0, "female"), (2.05, 120.0, "male")]


def published(sex: str, segment: str) -> dict:
    return dict(zip(COLUMNS, TABLE_4[segment][SEX_COLUMN[sex]]))


@pytest.mark.parametrize("sex", ["male", "female"])
def test_every_entry_of_both_tables_is_de_levas(sex):
    """All 60 entries of a sex (10 segments x length, mass, CM, three radii), exactly as printed."""
    assert set(DE_LEVA[sex]) == set(TABLE_4)
    wrong = {(segment, column): (getattr(DE_LEVA[sex][segment], column), value)
             for segment in TABLE_4 for column, value in published(sex, segment).items()
             if getattr(DE_LEVA[sex][segment], column) != value}
    assert not wrong, f"{sex}: (module, de Leva) differ: {wrong}"
    assert SAMPLE_STATURE[sex] * 1000 == pytest.approx(STATURE_MM[sex], abs=1e-9)
    paired = sum(published(sex, s)["mass"] * (1 if s.endswith(("head", "trunk")) else 2) for s in TABLE_4)
    assert paired == pytest.approx(MASS_SUM[sex], abs=1e-9)


def segment(sex: str, name: str, height: float, mass: float):
    """(length m, mass kg, CM from the first endpoint m, (I_sag, I_trv, I_lon) kg m^2) from TABLE_4."""
    row = published(sex, name)
    L = row["length"] / STATURE_MM[sex] * height
    m = mass * row["mass"] / MASS_SUM[sex]
    return L, m, row["com"] / 100 * L, tuple(m * (row[r] / 100 * L) ** 2 for r in ("r_sag", "r_trv", "r_lon"))


def lumped(parts):
    """(mass, CM z, diag inertia about the CM in link axes x, y, z) of parts (m, z, (Ix, Iy, Iz)) on one
    vertical line: parallel axes for x and y."""
    m = sum(p[0] for p in parts)
    z = sum(p[0] * p[1] for p in parts) / m
    return m, z, np.array([sum(p[2][0] + p[0] * (p[1] - z) ** 2 for p in parts),
                           sum(p[2][1] + p[0] * (p[1] - z) ** 2 for p in parts), sum(p[2][2] for p in parts)])


def expected_links(sex: str, height: float, mass: float) -> dict:
    """joint that moves the link -> (mass, lever, 3x3 inertia about the CM, link axes), from the table
    and the placement rules of human.py's docstring: limbs hang along -z from their joints, the trunk
    link (frame at its CM) is head + UPT + MPT on one vertical line with the head's vertex at the
    stature, the forearm carries the hand, the foot's long axis is x (its longitudinal radius about
    x, its sagittal one about z), its CM at half the ankle height, the ankle a quarter of the foot's
    length in front of the heel."""
    seg = {name: segment(sex, name, height, mass) for name in TABLE_4}
    out = {}
    for limb, joint in (("thigh", "hip_pitch"), ("shank", "knee"), ("upper_arm", "shoulder_pitch")):
        L, m, c, inertia = seg[limb]
        for side in ("right", "left"):
            out[f"{side}_{joint}"] = (m, [0.0, 0.0, -c], np.diag(inertia))
    L_fa, m_fa, c_fa, i_fa = seg["forearm"]
    L_h, m_h, c_h, i_h = seg["hand"]
    m, z, i = lumped([(m_fa, -c_fa, i_fa), (m_h, -L_fa - c_h, i_h)])
    for side in ("right", "left"):
        out[f"{side}_elbow"] = (m, [0.0, 0.0, z], np.diag(i))
    L_ft, m_ft, c_ft, (i_sag, i_trv, i_lon) = seg["foot"]
    for side in ("right", "left"):
        out[f"{side}_ankle_roll"] = (m_ft, [-0.25 * L_ft + c_ft, 0.0, -ANKLE_HEIGHT_RATIO * height / 2],
                                     np.diag([i_lon, i_trv, i_sag]))
    L_lpt, m_lpt, c_lpt, i_lpt = seg["lower_trunk"]
    out["waist_roll"] = (m_lpt, [0.0, 0.0, -c_lpt], np.diag(i_lpt))
    # heights above the omphalion (the waist joints): MPT up to the xiphoid, UPT to the suprasternale
    waist = ANKLE_HEIGHT_RATIO * height + seg["shank"][0] + seg["thigh"][0] + L_lpt
    vertex = height - waist
    L_mpt, L_upt = seg["middle_trunk"][0], seg["upper_trunk"][0]
    parts = [(seg["head"][1], vertex - seg["head"][2], seg["head"][3]),
             (seg["upper_trunk"][1], L_mpt + L_upt - seg["upper_trunk"][2], seg["upper_trunk"][3]),
             (seg["middle_trunk"][1], L_mpt - seg["middle_trunk"][2], seg["middle_trunk"][3])]
    m, _, i = lumped(parts)
    out["root_joint"] = (m, [0.0, 0.0, 0.0], np.diag(i))
    return out


@pytest.mark.parametrize("height, mass, sex", PEOPLE)
def test_every_link_inertia_of_the_assembled_person_is_de_levas(height, mass, sex):
    """Mass, mass-centre lever and the full 3x3 inertia about it of every massive link (trunk,
    pelvis, thighs, shanks, feet, upper arms, forearms with the hands) against TABLE_4."""
    model = human_model(height, mass, sex)
    pm = model.pin_model
    expected = expected_links(sex, height, mass)
    massive = {pm.names[j] for j in range(1, pm.njoints) if pm.inertias[j].mass > 0}
    assert massive == set(expected)  # every link with mass is checked
    for joint, (m, lever, inertia) in expected.items():
        got: pin.Inertia = pm.inertias[pm.getJointId(joint)]
        assert got.mass == pytest.approx(m, rel=1e-12), joint
        assert np.allclose(got.lever, lever, rtol=0, atol=1e-12), (joint, got.lever, lever)
        assert np.allclose(got.inertia, inertia, rtol=1e-12, atol=1e-15), (joint, got.inertia, inertia)
    assert sum(e[0] for e in expected.values()) == pytest.approx(mass, rel=1e-12)
