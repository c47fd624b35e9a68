"""Operability of a deck point for a standing person: Graham's estimator, a rigid block's exact
tipping condition, and the standard sea states.

A crew member standing at a point of the deck loses balance (a Motion Induced Interruption,
MII) when the deck's motion tips them over an edge of their stance or makes their soles slide.
Today's criterion is Graham's rigid-body estimator (Graham 1990, "Motion-induced interruptions
as ship operability criteria", Naval Engineers Journal 102(2); adopted by NATO STANAG 4154):

    LFE  = D2'' + g phi   - (h/3) phi''      lateral force estimator (per unit mass)
    LoFE = D1'' - g theta + (h/3) theta''    longitudinal force estimator
    VFE  = D3'' + g                          vertical force estimator
    tipping when |LFE| / VFE > l_y / h (0.25 sideways) or |LoFE| / VFE > l_x / h (0.17 fore-aft)

with D1'', D2'', D3'' the ship-axes acceleration of the ship-fixed point where the standing
person's mass centre is (h above the deck point), phi the roll (port up positive), theta the
pitch (bow down positive), h = 0.91 m, and l the half stance. Axes here are ShipDeck's: x
forward, y to port, z up, all quantities in ship axes at the deck point.

The exact condition of a rigid block (`block_cop`). A uniform box of half base l_x (along the
ship), l_y (across) and mass-centre height h stands on the deck point and, while it stays in
full contact without slipping, moves with the deck: its angular velocity and acceleration are
the deck's (w, alpha, ship axes), its mass centre G's acceleration is a_G = a_P + alpha x r +
w x (w x r) at r = (0, 0, h) above the deck point P. The deck's reaction on its sole is then
the gravito-inertial wrench

    F = m (a_G - g_s)                                   g_s: gravity in ship axes
    M_P = I_G alpha + w x (I_G w) + r x F               about the sole centre P

and the centre of pressure (where the sole's pressure resultant meets the deck) is
y_cop = M_P,x / F_z, x_cop = -M_P,y / F_z. The block tips about an edge (the onset of
rotation: the pressure at the opposite edge reaches zero) exactly when the CoP reaches that
edge, |y_cop| = l_y or |x_cop| = l_x: the moment balance about the edge with the sole's
reaction passing through it. Written as a force ratio, with I_G,xx = m k_x^2 and
k_x^2 = (l_y^2 + h^2) / 3 for the box:

    -y_cop / h = [ (a_G - g_s)_y - (k_x^2 / h) alpha_x - (w x k^2 w)_x / h ] / (a_G - g_s)_z

Linearised (g_s,y = g phi, (a_G - g_s)_z = D3'' + g, no w^2 terms) this is Graham's ratio
LFE / VFE with D2'' = a_G,y and the inertia term (h/3 + l_y^2 / (3 h)) phi'': for a slender
block (l_y << h; a slender rod of length 2 h has k^2 = h^2 / 3) it is Graham's h/3. Graham's
estimator is therefore the block's exact criterion less l_y^2 / (3 h) phi'' ((l_y/h)^2 = 6 %
of the h/3 term at l_y/h = 0.25), less the centripetal and gyroscopic terms, and linearised in the
angles; `tests/test_operability.py` measures how far apart the crossings of the two are.
Fore-aft likewise: -x_cop / h = [ (a_G - g_s)_x + (k_y^2 / h) alpha_y + ... ] / (a_G - g_s)_z.
The sign of the ratio names the side: a positive lateral ratio puts the CoP on the starboard
edge (the block tips to starboard), a positive longitudinal one on the aft edge.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from flier_model.objects import ObjectKinematics, ObjectMotion
from flier_model.platforms import ShipDeck
from flier_model.spatial import GRAVITY

GRAHAM_HEIGHT = 0.91            # m, mass-centre height of the standing person (Graham 1990)
GRAHAM_LATERAL = 0.25           # l/h sideways (Graham 1990; STANAG 4154)
GRAHAM_LONGITUDINAL = 0.17      # l/h fore-aft (Graham 1990; STANAG 4154)
SIDES = {("lateral", 1): "starboard", ("lateral", -1): "port", ("longitudinal", 1): "aft",
         ("longitudinal", -1): "forward"}


@dataclass(frozen=True)
class SeaState:
    """A sea state of the open-ocean North Atlantic table: significant wave height (m, the
    middle of the state's range) and the most probable modal (peak) period (s)."""

    number: int
    hs: float
    tp: float
    hs_range: tuple[float, float]
    name: str


# [choice] NATO STANAG 4154 "Common procedures for seakeeping in the ship design process",
# its open-ocean North Atlantic sea-state table (Bales 1983, also STANAG 4194): Hs the mean of
# the state's range, Tp the most probable modal period. ShipDeck's defaults are sea state 5.
# Checked against the table "Open ocean annual sea state occurrences from Bales (1983) for the
# North Atlantic", as textbooks of offshore hydromechanics reproduce it (Journee and Massie):
# the same Hs ranges and means and most probable periods; its 5 to 95 % modal-period ranges
# are 5.0-14.8, 6.1-15.2, 8.3-15.5 and 9.8-16.2 s, its annual occurrences 22.4, 28.7, 15.5 and
# 18.7 % for sea states 3 to 6.
SEA_STATES = {
    3: SeaState(3, 0.88, 7.5, (0.5, 1.25), "slight"),
    4: SeaState(4, 1.88, 8.8, (1.25, 2.5), "moderate"),
    5: SeaState(5, 3.25, 9.7, (2.5, 4.0), "rough"),
    6: SeaState(6, 5.0, 12.4, (4.0, 6.0), "very rough"),
}


def sea_state(number) -> SeaState:
    """The table's sea state `number` (3 to 6)."""
    try:
        return SEA_STATES[int(number)]
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"sea_state must be one of {sorted(SEA_STATES)} (NATO STANAG 4154 table), got {number!r}; "
                         "or give Hs and Tp") from None


@dataclass(frozen=True)
class StandingBlock:
    """The rigid block a standing person is reduced to: a uniform box of 2 half_length (along
    the ship) x 2 half_width (across) x 2 height, its mass centre `height` (m) above the deck
    point, its sole centred on it and aligned with the ship axes. Defaults: Graham's person
    (h = 0.91 m, l/h = 0.25 across, 0.17 along)."""

    height: float = GRAHAM_HEIGHT
    half_width: float = GRAHAM_LATERAL * GRAHAM_HEIGHT
    half_length: float = GRAHAM_LONGITUDINAL * GRAHAM_HEIGHT
    mass: float = 75.0  # kg; no tipping criterion depends on it

    def __post_init__(self):
        for name in ("height", "half_width", "half_length", "mass"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"block {name} must be finite and > 0, got {value}")

    @property
    def thresholds(self) -> dict[str, float]:
        """l / h per axis: the CoP's reach as a force ratio."""
        return {"lateral": self.half_width / self.height, "longitudinal": self.half_length / self.height}

    @property
    def gyration_squared(self) -> np.ndarray:
        """k^2 = I_G / m about the ship axes x, y, z (m^2) of the uniform box."""
        lx, ly, h = self.half_length, self.half_width, self.height
        return np.array([ly * ly + h * h, lx * lx + h * h, lx * lx + ly * ly]) / 3.0


@dataclass(frozen=True)
class DeckMotion:
    """The motion of a ship-fixed point and of the ship, in ship axes, at the times t (s).

    a: acceleration of the point (m/s^2, no gravity), w, alpha: the ship's angular velocity and
    acceleration (rad/s, rad/s^2), gravity: g in ship axes (m/s^2), each (n, 3); roll, pitch
    (rad) and their second derivatives; heave (m) of the motion centre.
    """

    t: np.ndarray
    a: np.ndarray
    w: np.ndarray
    alpha: np.ndarray
    gravity: np.ndarray
    roll: np.ndarray
    roll_acc: np.ndarray
    pitch: np.ndarray
    pitch_acc: np.ndarray
    heave: np.ndarray


def ship_deck(parameters: dict) -> ShipDeck:
    """A prepared ShipDeck core with `parameters` (its FMU's parameter names), each checked
    against the port's bounds (ValueError naming it and the allowed range)."""
    ship = ShipDeck()
    for name, value in parameters.items():
        if name not in ship.port or ship.port[name].causality != "parameter":
            known = ", ".join(p.name for p in ship.ports if p.causality == "parameter")
            raise ValueError(f"ShipDeck has no parameter {name!r} (parameters: {known})")
        if not ship.set(name, value):
            raise ValueError(ship.refusal)
    problems = ship.initialize(0.0)
    if problems:
        raise ValueError("; ".join(problems))
    return ship


def deck_motion(ship: ShipDeck, t, *, above: float = 0.0) -> DeckMotion:
    """Motion of the ship-fixed point `above` (m) over ShipDeck's deck point (deck.x, deck.y,
    deck.z), in ship axes, at the times t (s): ShipDeck's own kinematics (R = Ry(pitch) Rx(roll),
    w and alpha the exact derivatives, a = heave'' e_z + alpha x r + w x (w x r)) for a whole
    record at once."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    mo = ship.motions(t)
    (hv, _, hv2), (ph, dph, ddph), (th, dth, ddth) = mo["heave"], mo["roll"], mo["pitch"]
    cph, sph, cth, sth = np.cos(ph), np.sin(ph), np.cos(th), np.sin(th)
    zero, one = np.zeros_like(t), np.ones_like(t)
    # R = Ry(th) Rx(ph), world <- ship, as rpy_to_matrix(ph, th, 0)
    R = np.stack([np.stack([cth, sth * sph, sth * cph], -1),
                  np.stack([zero, cph, -sph], -1),
                  np.stack([-sth, cth * sph, cth * cph], -1)], -2)
    e_roll = np.stack([cth, zero, -sth], -1)
    e_pitch = np.stack([zero, one, zero], -1)
    w = e_pitch * dth[:, None] + e_roll * dph[:, None]
    de_roll = np.stack([-sth, zero, -cth], -1) * dth[:, None]
    alpha = e_pitch * ddth[:, None] + e_roll * ddph[:, None] + de_roll * dph[:, None]
    v = ship.values
    r_ship = np.array([v["deck.x"], v["deck.y"], v["deck.z"] + above])
    r = R @ r_ship
    a = np.stack([zero, zero, hv2], -1) + np.cross(alpha, r) + np.cross(w, np.cross(w, r))
    def to_ship(x):
        """World vectors (n, 3) into the ship frame: R^T x, one rotation per sample."""
        return np.einsum("nji,nj->ni", R, x)

    gravity = to_ship(np.broadcast_to([0.0, 0.0, -GRAVITY], a.shape))
    return DeckMotion(t, to_ship(a), to_ship(w), to_ship(alpha), gravity, ph, ddph, th, ddth, hv)


class ShipDeckMotion(ObjectMotion):
    """ShipDeck's deck-point frame as the library's object motion (pose, twist, acceleration in
    world axes; the frame's axes are the ship's), for a flier simulated on it without FMUs: the
    same kinematics as `ShipDeck.signals`, one matrix product per instant instead of sums and
    cross products per degree of freedom."""

    def __init__(self, ship: ShipDeck):
        c = ship._components
        w = c["omega"]
        self._omega, self._phase = w, c["phase"]
        self._coefficients = np.array([c[k] * f for k in ("heave", "roll", "pitch") for f in (1.0, 1j * w, -w * w)])
        v = ship.values
        self._r = np.array([v["deck.x"], v["deck.y"], v["deck.z"]])

    def at(self, t: float) -> ObjectKinematics:
        e = np.exp(1j * (self._omega * t + self._phase))
        hv, dhv, ddhv, ph, dph, ddph, th, dth, ddth = (self._coefficients @ e).real
        cph, sph, cth, sth = math.cos(ph), math.sin(ph), math.cos(th), math.sin(th)
        R = np.array([[cth, sth * sph, sth * cph], [0.0, cph, -sph], [-sth, cth * sph, cth * cph]])
        w = np.array([dph * cth, dth, -dph * sth])
        alpha = np.array([ddph * cth - dph * dth * sth, ddth, -ddph * sth - dph * dth * cth])
        r = R @ self._r
        wr = _cross(w, r)
        return ObjectKinematics(np.array([0.0, 0.0, hv]) + r, R, np.array([0.0, 0.0, dhv]) + wr, w,
                                np.array([0.0, 0.0, ddhv]) + _cross(alpha, r) + _cross(w, wr), alpha)


def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def graham_ratios(ship: ShipDeck, t, *, height: float = GRAHAM_HEIGHT) -> dict[str, np.ndarray]:
    """Graham's LFE / VFE and LoFE / VFE at the times t (s), from the deck motion at the ship-
    fixed point `height` (m) above the deck point (the standing person's mass centre), with
    the estimator's linearised gravity terms g phi, g theta and its h/3 inertia terms."""
    m = deck_motion(ship, t, above=height)
    vfe = m.a[:, 2] + GRAVITY
    lfe = m.a[:, 1] + GRAVITY * m.roll - height / 3.0 * m.roll_acc
    lofe = m.a[:, 0] - GRAVITY * m.pitch + height / 3.0 * m.pitch_acc
    return {"lateral": lfe / vfe, "longitudinal": lofe / vfe, "lfe": lfe, "lofe": lofe, "vfe": vfe}


def block_ratios(ship: ShipDeck, t, block: StandingBlock) -> dict[str, np.ndarray]:
    """The rigid block's exact force ratios -y_cop / h (lateral) and -x_cop / h (longitudinal)
    at the times t (s), while it moves with the deck (see the module docstring), and F_z / m
    (m/s^2: the normal reaction per unit mass; it tips at |ratio| = l / h)."""
    cop_x, cop_y, fz = block_cop(ship, t, block)
    return {"lateral": -cop_y / block.height, "longitudinal": -cop_x / block.height, "fz": fz}


def block_cop(ship: ShipDeck, t, block: StandingBlock):
    """CoP (x, y; m, ship axes, from the sole centre) of the deck's reaction on the rigid block
    moving with the deck, and that reaction's normal component per unit mass (m/s^2)."""
    m = deck_motion(ship, t, above=block.height)
    k2 = block.gyration_squared
    F = m.a - m.gravity
    dL = k2 * m.alpha + np.cross(m.w, k2 * m.w)
    r = np.array([0.0, 0.0, block.height])
    M = dL + np.cross(r, F)
    return -M[:, 1] / F[:, 2], M[:, 0] / F[:, 2], F[:, 2]


@dataclass(frozen=True)
class Crossing:
    """A tipping onset of a criterion: the time (s), the axis (lateral, longitudinal) and the
    side it tips to (port, starboard, forward, aft)."""

    t: float
    axis: str
    side: str


def tipping_crossings(ratios, t_grid: np.ndarray, thresholds: dict[str, float], *, tol: float = 1e-12
                      ) -> list[Crossing]:
    """Upward crossings of |ratio| through the threshold l/h of each axis, on the record
    `ratios(t)` (a function of a time array returning {axis: array}) sampled on t_grid and
    refined by Brent's method on the continuous function to `tol` s.

    The grid must resolve the motion (a step well below the shortest wave period: a crossing
    and its return within one step are missed; `operability_step` below)."""
    values = ratios(t_grid)
    found = []
    for axis, c in thresholds.items():
        x = values[axis]
        for sign in (1, -1):
            f = sign * x - c
            idx = np.nonzero((f[:-1] < 0) & (f[1:] >= 0))[0]
            for i in idx:
                def excess_over_threshold(s, axis=axis, sign=sign, c=c):
                    return float(sign * ratios(np.array([s]))[axis][0] - c)

                t = brentq(excess_over_threshold, t_grid[i], t_grid[i + 1], xtol=tol, rtol=4 * np.finfo(float).eps)
                found.append(Crossing(float(t), axis, SIDES[(axis, sign)]))
    return sorted(found, key=lambda c: c.t)


def operability_step(ship: ShipDeck) -> float:
    """A sampling step for the crossings (s): 1/40 of the shortest period in the wave
    spectrum (3 x the peak frequency; 0.08 s at sea state 5) [choice: only a crossing that
    returns within one step is missed, an excursion over the threshold of at most
    1 - cos(pi / 40) = 0.3 % of the amplitude of the spectrum's fastest component]."""
    return ship.values["Tp"] / 3.0 / 40.0


def graham_crossings(ship: ShipDeck, duration: float, *, height: float = GRAHAM_HEIGHT,
                     lateral: float = GRAHAM_LATERAL, longitudinal: float = GRAHAM_LONGITUDINAL,
                     t0: float = 0.0) -> list[Crossing]:
    """Graham's tipping MIIs over [t0, t0 + duration] (s) at the deck point."""
    grid = np.arange(t0, t0 + duration + 1e-12, operability_step(ship))
    return tipping_crossings(lambda t: graham_ratios(ship, t, height=height), grid,
                             {"lateral": lateral, "longitudinal": longitudinal})


def block_crossings(ship: ShipDeck, duration: float, block: StandingBlock, *, t0: float = 0.0) -> list[Crossing]:
    """The rigid block's exact tipping onsets over [t0, t0 + duration] (s), as if it stood
    in full contact throughout (each one is an MII of a block re-stood at once)."""
    grid = np.arange(t0, t0 + duration + 1e-12, operability_step(ship))
    return tipping_crossings(lambda t: block_ratios(ship, t, block), grid, block.thresholds)


def per_minute(count: int, seconds: float) -> float:
    """A count over `seconds` (s) as a rate per minute."""
    return 60.0 * count / seconds if seconds > 0 else float("nan")
