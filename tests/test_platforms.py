"""The platform models against their own equations, written out here (not through the
platforms' helpers): ShipDeck in one regular wave (JONSWAP amplitude, second-order transfer
functions, deep-water slopes, the deck point's rigid-body motion) and the Boat's step response,
each through the FMI-free core and once through its FMU with fmpy.

Tolerances. Every expected value below is the same closed form the platform evaluates, written
in another algebraic form (cosines with |H| and arg H instead of complex exponentials; the
step response's closed form instead of a matrix exponential per step), so the two agree to
round-off: about 1e-14 for phases of up to ~50 rad. The ShipDeck comparisons use 1e-11
(absolute, m, rad, m/s ...; signals are 0.01 to 10), the Boat's 1e-9 of each signal's scale
(F/k, F/k wn, F/m; after 500 exact steps the round-off is ~1e-13). Any error of formula,
sign, phase or amplitude shows as 1e-3 or more.
"""
import math

import numpy as np
import pytest
from test_fmu import Slave

from flier_model.platforms import Boat, ShipDeck
from flier_model.spatial import GRAVITY

G = 9.81  # m/s^2, deep-water dispersion k = w^2 / g
SIGNALS = ("x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz", "wx", "wy", "wz",
           "ax", "ay", "az", "alphax", "alphay", "alphaz")

# One regular wave. ShipDeck spaces its N frequencies evenly over [0.5, 3] x the peak
# frequency wp = 2 pi / Tp; with N = 1 the only one is 0.5 wp, with a band dw = wp, and its
# phase is the first draw of numpy's default_rng(seed).uniform(0, 2 pi). Tp = 4 s puts the
# wave at an 8 s period (wavelength 100 m), at the heave resonance (8 s) and between the pitch
# (7 s) and roll (12 s) natural periods. At 0.5 wp the JONSWAP density is e^-20 of its scale,
# so Hs = 5000 m (not a sea state: a scale factor of this linear model) gives a 0.8 m wave.
WAVE = {"Hs": 5000.0, "Tp": 4.0, "gamma": 3.3, "seed": 11, "components": 1}
VESSEL = {"heave.period": 8.0, "heave.damping": 0.3, "roll.period": 12.0, "roll.damping": 0.08,
          "pitch.period": 7.0, "pitch.damping": 0.25, "deck.x": 10.0, "deck.y": 3.0, "deck.z": 2.0}
HEADINGS_DEG = (0.0, 45.0, 90.0, 135.0, 180.0, float(np.random.default_rng(8).uniform(0.0, 360.0)))
TIMES = np.arange(1, 241) * 0.25  # s: 30 wave periods' worth of communication points

# Phase of the slopes relative to the elevation. ShipDeck's waves come from the heading
# (heading 0: head seas), eta = a cos(w t + phase + k x') with x' towards where they come from:
# the slope leads the elevation by a quarter period, as README and the code say.
SLOPE_PHASE = math.pi / 2


def jonswap_density(w, hs, tp, gamma):
    """JONSWAP S(w) (m^2 s/rad): Pierson-Moskowitz 5/16 Hs^2 wp^4 w^-5 exp(-5/4 (wp/w)^4), times
    gamma^r with r = exp(-(w - wp)^2 / (2 sigma^2 wp^2)), sigma 0.07 (w <= wp) or 0.09, and the
    normalising factor 1 - 0.287 ln(gamma)."""
    wp = 2 * math.pi / tp
    sigma = 0.07 if w <= wp else 0.09
    r = math.exp(-(w - wp) ** 2 / (2 * sigma ** 2 * wp ** 2))
    return ((1 - 0.287 * math.log(gamma)) * 5 / 16 * hs ** 2 * wp ** 4 / w ** 5 * math.exp(-1.25 * (wp / w) ** 4)
            * gamma ** r)


def single_wave():
    wp = 2 * math.pi / WAVE["Tp"]
    w = 0.5 * wp
    a = math.sqrt(2 * jonswap_density(w, WAVE["Hs"], WAVE["Tp"], WAVE["gamma"]) * wp)
    phase = np.random.default_rng(WAVE["seed"]).uniform(0, 2 * math.pi, 1)[0]
    return w, a, phase


def response(t, w, amplitude, phase, period, zeta):
    """x(t) = amplitude |H| cos(w t + phase + arg H) of H = wn^2 / (wn^2 - w^2 + 2 i zeta wn w),
    and its first two time derivatives."""
    wn = 2 * math.pi / period
    gain = wn ** 2 / math.hypot(wn ** 2 - w ** 2, 2 * zeta * wn * w)
    lag = math.atan2(2 * zeta * wn * w, wn ** 2 - w ** 2)
    arg = w * t + phase - lag
    x = amplitude * gain * np.cos(arg)
    return x, -w * amplitude * gain * np.sin(arg), -w * w * x


def expected_deck(t, heading, slope_phase=SLOPE_PHASE):
    """The 18 platform signals of the deck point at times t (arrays), from the equations."""
    w, a, phase = single_wave()
    k = w * w / G
    z, dz, ddz = response(t, w, a, phase, VESSEL["heave.period"], VESSEL["heave.damping"])
    # slope of the elevation along the ship (x, forward) and across it (y, to port):
    # k cos(heading) and k sin(heading) times a, shifted by slope_phase from the elevation.
    # Pitch is the response to minus the along-ship slope (bow up is negative pitch about y),
    # roll the response to the across slope (port side up is positive roll about x).
    th, dth, ddth = response(t, w, -k * a * math.cos(heading), phase + slope_phase,
                             VESSEL["pitch.period"], VESSEL["pitch.damping"])
    ph, dph, ddph = response(t, w, k * a * math.sin(heading), phase + slope_phase,
                             VESSEL["roll.period"], VESSEL["roll.damping"])
    r = np.array([VESSEL["deck.x"], VESSEL["deck.y"], VESSEL["deck.z"]])
    out = {name: np.zeros(len(t)) for name in SIGNALS}
    for j in range(len(t)):
        c, s, cr, sr = math.cos(th[j]), math.sin(th[j]), math.cos(ph[j]), math.sin(ph[j])
        Ry = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
        Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
        rho = Ry @ Rx @ r                      # deck point from the motion centre, world axes
        e_pitch, e_roll = np.array([0.0, 1.0, 0.0]), Ry @ np.array([1.0, 0.0, 0.0])
        omega = dth[j] * e_pitch + dph[j] * e_roll
        alpha = ddth[j] * e_pitch + ddph[j] * e_roll + dph[j] * dth[j] * np.cross(e_pitch, e_roll)
        heave = np.array([0.0, 0.0, 1.0])
        p = z[j] * heave + rho
        v = dz[j] * heave + np.cross(omega, rho)
        acc = ddz[j] * heave + np.cross(alpha, rho) + np.cross(omega, np.cross(omega, rho))
        for name, x in zip(SIGNALS, [*p, ph[j], th[j], 0.0, *v, *omega, *acc, *alpha]):
            out[name][j] = x
    return out


def ship_core(heading):
    deck = ShipDeck()
    for name, value in {**WAVE, **VESSEL, "heading": heading}.items():
        assert deck.set(name, value), deck.refusal
    assert deck.initialize(0.0) == []
    return deck


def compare(got, want, tol, what):
    for name in SIGNALS:
        err = np.max(np.abs(np.asarray(got[name]) - want[name]))
        assert err < tol, f"{what}: platform.{name} off by {err:.3g}"


def test_single_wave_amplitude_and_frequency_are_jonswaps():
    """The regular wave itself (checked through heave at a zero-damping, very stiff heave mode,
    |H| = 1 to 1e-9, so heave is the elevation): amplitude sqrt(2 S(0.5 wp) wp), frequency 0.5 wp."""
    w, a, phase = single_wave()
    assert G == GRAVITY
    assert 0.7 < a < 0.9 and w == pytest.approx(2 * math.pi / 8.0)
    deck = ShipDeck()
    for name, value in {**WAVE, "heave.period": 1e-3, "heave.damping": 0.0, "deck.x": 0.0, "deck.y": 0.0,
                        "deck.z": 0.0}.items():
        assert deck.set(name, value)
    assert deck.initialize(0.0) == []
    z = []
    for t in TIMES:
        assert deck.step(t - 0.25, 0.25) == []
        z.append(deck.get("platform.z"))
    # |H| - 1 = (w / wn)^2 ~ 1.6e-8 at wn = 2 pi / 1 ms: allow 2e-8 relative
    assert np.max(np.abs(np.array(z) - a * np.cos(w * TIMES + phase))) < 2e-8 * a


@pytest.mark.parametrize("heading_deg", HEADINGS_DEG, ids=lambda d: f"{d:.1f}deg")
def test_ship_deck_single_wave_heave_roll_pitch_and_deck_point(heading_deg):
    heading = math.radians(heading_deg)
    deck = ship_core(heading)
    got = {name: [] for name in SIGNALS}
    for t in TIMES:
        assert deck.step(t - 0.25, 0.25) == []
        for name in SIGNALS:
            got[name].append(deck.get(f"platform.{name}"))
    want = expected_deck(TIMES, heading)
    compare(got, want, 1e-11, f"heading {heading_deg} deg")
    # the test means something: the rotations and what they induce at the deck point are large
    if 10 < heading_deg % 180 < 170:
        assert np.ptp(want["roll"]) > 0.02 and np.ptp(want["y"]) > 0.1
    if not 80 < heading_deg % 180 < 100:
        assert np.ptp(want["pitch"]) > 0.02
    assert np.ptp(want["z"] - want["z"].mean()) > 1.0


def test_ship_deck_fmu_gives_the_same_single_wave(fmus):
    heading = math.radians(HEADINGS_DEG[-1])
    s = Slave(fmus["ShipDeck"]).init(**WAVE, **VESSEL, heading=heading)
    got = {name: [] for name in SIGNALS}
    for _ in TIMES:
        s.step(0.25)
        for name in SIGNALS:
            got[name].append(s.get(f"platform.{name}"))
    s.close()
    compare(got, expected_deck(TIMES, heading), 1e-11, "ShipDeck.fmu")


# -- Boat: m z'' + c z' + k z = F, from rest -----------------------------------------------------

BOATS = [dict(mass=300.0, stiffness=40000.0, damping=4000.0),   # the defaults: zeta 0.577
         dict(mass=250.0, stiffness=30000.0, damping=600.0)]    # lightly damped: zeta 0.110


def step_response(t, F, mass, stiffness, damping):
    """z, z', z'' of the underdamped oscillator under a constant F from rest at t = 0."""
    wn = math.sqrt(stiffness / mass)
    zeta = damping / (2 * math.sqrt(stiffness * mass))
    assert zeta < 1
    root = math.sqrt(1 - zeta ** 2)
    wd = wn * root
    decay = np.exp(-zeta * wn * t)
    z = F / stiffness * (1 - decay * (np.cos(wd * t) + zeta / root * np.sin(wd * t)))
    dz = F / stiffness * wn / root * decay * np.sin(wd * t)
    ddz = F / stiffness * wn / root * decay * (wd * np.cos(wd * t) - zeta * wn * np.sin(wd * t))
    return z, dz, ddz, (F / stiffness, F / stiffness * wn, F / mass)


def check_boat(times, z, vz, az, F, params):
    ez, evz, eaz, scales = step_response(np.asarray(times), F, **params)
    for got, want, scale, name in zip((z, vz, az), (ez, evz, eaz), scales, ("z", "vz", "az")):
        err = np.max(np.abs(np.asarray(got) - want)) / abs(scale)
        assert err < 1e-9, f"platform.{name}: {err:.3g} of its scale"


@pytest.mark.parametrize("params", BOATS, ids=("default", "light_damping"))
def test_boat_follows_the_analytic_step_response(params):
    F = -700.0  # N: the flier pushing down
    boat = Boat()
    for k, v in {**params, "wrench.fz": F}.items():
        assert boat.set(k, v)
    assert boat.initialize(0.0) == []
    # uneven communication steps (0.5 to 3 ms) over 1.2 s: the exact hold must not care
    steps = np.random.default_rng(4).uniform(0.5e-3, 3e-3, 600)
    times, z, vz, az = [0.0], [boat.get("platform.z")], [boat.get("platform.vz")], [boat.get("platform.az")]
    for h in steps:
        assert boat.step(times[-1], h) == []
        times.append(times[-1] + h)
        z.append(boat.get("platform.z"))
        vz.append(boat.get("platform.vz"))
        az.append(boat.get("platform.az"))
    check_boat(times, z, vz, az, F, params)
    assert all(boat.get(f"platform.{n}") == 0.0 for n in ("x", "y", "roll", "pitch", "yaw", "wx", "alphay"))


def test_boat_fmu_follows_the_analytic_step_response(fmus):
    params, F = BOATS[1], 1200.0
    s = Slave(fmus["Boat"]).init(**params, **{"wrench.fz": F})
    times, z, vz, az = [], [], [], []
    for _ in range(500):
        s.step(2e-3)
        times.append(s.t)
        z.append(s.get("platform.z"))
        vz.append(s.get("platform.vz"))
        az.append(s.get("platform.az"))
    s.close()
    check_boat(times, z, vz, az, F, params)


# -- the documented convention, written out on its own ----------------------------------------

def test_ship_deck_head_seas_as_documented():
    """Head seas (heading 0): the crest reaches the bow before the motion centre, so the slope
    along the ship leads the elevation by a quarter period and the bow rises (pitch < 0) before
    the crest arrives: pitch = response to -(k a cos(w t + phase + pi/2))."""
    deck = ship_core(0.0)
    got = {name: [] for name in SIGNALS}
    for t in TIMES[:40]:
        assert deck.step(t - 0.25, 0.25) == []
        for name in SIGNALS:
            got[name].append(deck.get(f"platform.{name}"))
    compare(got, expected_deck(TIMES[:40], 0.0, slope_phase=math.pi / 2), 1e-11, "head seas")
