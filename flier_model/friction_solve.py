"""The friction modes of every rigid contact solved together with the dynamics (docs/friction-solve.md).

At an instant (t, q, v) the sticking rows of all contacts are stacked, and their accelerations
are affine in the reactions F on those rows:

    y = W F + y0,      W = J H^-1 J^T (the Delassus operator of the stacked rows)

(y the rows' stabilised accelerations, as dynamics.evaluate solves them). Per contact the
tangential rows (x, y and, for FULL and EDGE, the rotation about the normal) carry the
generalised friction f = D^-1 F_t and accelerate as w_dot = D y_t, D = diag(1, 1, rho)
(friction.py's generalised vectors), with F_n the normal row's reaction. Each contact is in one
of three modes:

    stick               y = 0 on every row, and |f| <= mu_s F_n
    sliding (|w| > 0)   y = 0 on the other rows, f = -mu_k F_n d with d its known slip direction
    slip from rest      y = 0 on the other rows, f = -mu_k F_n d and w_dot = lambda_ d, lambda_ >= 0

The last is the principle of maximal dissipation on the friction ellipsoid: the friction of a
contact that starts to slip opposes the acceleration it starts to slip with, whatever the other
contacts do, so its direction is solved together with the normal forces and the other contacts'
modes, not assumed as -f/|f| of the sticking reaction. For a given split (which contacts at rest
slip) the modes are a square nonlinear system in (F, lambda_), solved by Newton's method with a
minimum-norm step (rank-robust: two soles may restrict the same freedom). The splits of the
contacts at rest are tried fewest slipping first (they are few: one per sole); the consistent one
is kept that leaves no contact sticking on the edge of its cone (where no slip event can be
armed) and, of those, has the fewest slipping contacts (a contact that can stick sticks), so the
search stops at the first consistent split with no contact on its cone's edge.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from .dynamics import minimum_norm_solve

NORMAL = 2  # the normal row's index among a contact's sticking rows


def _norm(v: np.ndarray) -> float:
    """The 2-norm as np.linalg.norm computes it for a contiguous real vector, sqrt(v . v),
    without its dispatch (a solve takes hundreds; the same bits; numpy copies a strided view
    first, which can change the dot's rounding: pass contiguous arrays)."""
    return math.sqrt(v.dot(v))


@dataclass(frozen=True)
class ContactBlock:
    """One contact's place among the stacked sticking rows and what is known of its mode.

    start, size: its rows in the stack; tangential: the local indices of its tangential rows
    (x, y, and the rotation about the normal if it has one); rho: its torsional radius (m);
    sliding: the unit generalised slip direction of a contact that clearly slides (its friction
    is known), None for a contact at rest; must_slip: a contact at rest that may not stick (its
    sticking reaction has just left the cone: its slip event); static, kinetic: mu_s, mu_k."""

    start: int
    size: int
    tangential: tuple[int, ...]
    rho: float
    static: float
    kinetic: float
    sliding: np.ndarray | None = None
    must_slip: bool = False

    def rows(self, local) -> np.ndarray:
        return self.start + np.asarray(local, dtype=int)

    @property
    def scale(self) -> np.ndarray:
        """D: row values of the tangential rows -> the generalised vector (x, y, rho * rotation)."""
        d = np.ones(len(self.tangential))
        if len(d) == 3:
            d[2] = self.rho
        return d

    @property
    def others(self) -> tuple[int, ...]:
        return tuple(r for r in range(self.size) if r not in self.tangential)


@dataclass
class ModeSolution:
    """The contacts' modes: per contact "stick" or "slip", the unit generalised direction d of
    the slip (the friction is -mu_k F_n d), the reactions F on the stacked sticking rows, the
    stick margins mu_s F_n - |f| of the sticking ones, the rate lambda_ >= 0 at which a slip from
    rest accelerates along d (w_dot = lambda_ d, per unit of |f|), and whether the split is
    consistent (False: none was; the least inconsistent one is returned)."""

    modes: list[str]
    directions: list[np.ndarray | None]
    F: np.ndarray
    margins: list[float]
    rates: list[float]
    consistent: bool
    residual: float


def friction_of(block: ContactBlock, F: np.ndarray) -> np.ndarray:
    """The generalised friction f = D^-1 F_t of one contact's reactions."""
    Ft = F[block.rows(block.tangential)]
    return Ft / block.scale


def _mode_system(W, y0, blocks, slipping, lam_index):
    """(residual, jacobian) of the modes for one split (slipping: the contacts at rest that
    slip). Unknowns x = (F, lambda_ of each slipping contact); y = W F + y0.

    The rows' layout depends on the split only, so it is laid out here once and each call fills
    slices (Newton calls it a hundred times a solve; row by row it was most of a solve's time).
    Apart, since the backtracking needs the residual alone at each trial."""
    m = len(y0)
    n = m + len(lam_index)
    constrained, sliding, from_rest, count = [], [], [], 0
    for i, b in enumerate(blocks):
        slips = i in slipping or b.sliding is not None
        rows = b.start + np.asarray(b.others if slips else range(b.size), dtype=int)
        constrained.append((count, rows))
        count += len(rows)
        if not slips:
            continue
        t_idx, D = b.rows(b.tangential), b.scale
        if b.sliding is not None:  # f = -mu_k F_n d: F_t + mu_k F_n D d = 0 (linear)
            sliding.append((count, t_idx, b.start + NORMAL, b.kinetic, D, np.asarray(b.sliding, dtype=float)))
            count += len(t_idx)
        else:  # slip from rest: w_dot + lambda_ f = 0 and |f| = mu_k F_n
            from_rest.append((count, t_idx, b.start + NORMAL, D, b.kinetic, m + lam_index[i]))
            count += len(t_idx) + 1
    J0 = np.zeros((count, n))   # the parts that do not depend on x
    for at, rows in constrained:
        J0[at:at + len(rows), :m] = W[rows]
    for at, t_idx, n_idx, mu, D, d in sliding:
        J0[at + np.arange(len(t_idx)), t_idx] = 1.0
        J0[at:at + len(t_idx), n_idx] += mu * D * d
    for at, t_idx, n_idx, D, mu, li in from_rest:
        J0[at:at + len(t_idx), :m] = D[:, None] * W[t_idx]
        J0[at + len(t_idx), n_idx] -= mu

    def residual(x):
        F = x[:m]
        y = W @ F + y0
        r = np.empty(count)
        for at, rows in constrained:
            r[at:at + len(rows)] = y[rows]
        for at, t_idx, n_idx, mu, D, d in sliding:
            r[at:at + len(t_idx)] = F[t_idx] + mu * F[n_idx] * D * d
        for at, t_idx, n_idx, D, mu, li in from_rest:
            k = len(t_idx)
            f = F[t_idx] / D
            r[at:at + k] = D * y[t_idx] + x[li] * f
            r[at + k] = _norm(f) - mu * F[n_idx]
        return r

    def jacobian(x):
        F = x[:m]
        J = J0.copy()
        for at, t_idx, n_idx, D, mu, li in from_rest:
            k = len(t_idx)
            f = F[t_idx] / D
            J[at + np.arange(k), t_idx] += x[li] / D
            J[at:at + k, li] = f
            norm = _norm(f)
            if norm > 0:
                J[at + k, t_idx] = f / norm / D
        return J

    return residual, jacobian


def _acceleration_scale(y0) -> float:
    """A typical acceleration of the problem (m/s^2, at least 1), for the convergence test."""
    return max(float(np.max(np.abs(y0))) if len(y0) else 0.0, 1.0)


def solve_split(W, y0, blocks, slipping, F_start, iterations: int = 40):
    """Newton's method on one split's modes from the reactions F_start. Returns (F, lambdas,
    scaled residual)."""
    slipping = frozenset(slipping)
    order = [i for i in range(len(blocks)) if i in slipping]
    lam_index = {i: j for j, i in enumerate(order)}
    m = len(y0)
    x = np.concatenate([F_start, np.zeros(len(order))])
    for i in order:  # start on the kinetic cone, in the sticking reaction's direction
        b = blocks[i]
        t_idx = b.rows(b.tangential)
        f = x[t_idx] / b.scale
        fn = max(x[b.start + NORMAL], 0.0)
        norm = _norm(f)
        f = f / norm * b.kinetic * fn if norm > 0 else -b.kinetic * fn * np.eye(len(f))[0]
        x[t_idx] = f * b.scale
    residual, jacobian = _mode_system(W, y0, blocks, slipping, lam_index)
    acc_scale = _acceleration_scale(y0)
    r = residual(x)
    size = _norm(r)
    for _ in range(iterations):
        if size / acc_scale < 1e-14:
            break
        step = np.linalg.lstsq(jacobian(x), -r, rcond=1e-13)[0]
        t = 1.0
        for _ in range(20):  # backtracking on the residual's norm
            x_new = x + t * step
            r_new = residual(x_new)
            size_new = _norm(r_new)
            if size_new < size or t < 1e-5:
                break
            t /= 2
        if size_new >= size:
            break  # no descent left: round-off reached (or stuck; solve_modes judges the residual)
        x, r, size = x_new, r_new, size_new
    return x[:m], {i: float(x[m + lam_index[i]]) for i in order}, size / acc_scale


def _splits(forced: frozenset, free: list[int]):
    """The splits to try (the contacts at rest that slip): the forced ones with each subset of
    the free ones, fewest slipping first (solve_modes' choice relies on that order)."""
    for k in range(len(free) + 1):
        for extra in itertools.combinations(free, k):
            yield forced | frozenset(extra)


def _candidate(W, y0, blocks, slipping, F_stick, force_tolerance, arm, acceleration_tolerance) -> tuple:
    """One split solved and judged: (inconsistent, edge sticks, slipping contacts, violation,
    slipping, F, lambdas, margins, residual); see solve_modes."""
    F, lams, res = solve_split(W, y0, blocks, slipping, F_stick)
    margins, violation, edge_sticks = [], 0.0, 0
    for i, b in enumerate(blocks):
        fn = float(F[b.start + NORMAL])
        if i in slipping or b.sliding is not None:
            margins.append(np.nan)
            if i in slipping:
                f = friction_of(b, F)
                accel_against = -lams[i] * _norm(f)  # < 0: w_dot along d
                violation = max(violation, accel_against / acceleration_tolerance - 1.0 if
                                accel_against > acceleration_tolerance else 0.0)
            continue
        margin = b.static * fn - _norm(friction_of(b, F))
        margins.append(margin)
        if margin < -force_tolerance:
            violation = max(violation, -margin / force_tolerance)
        elif margin < arm and fn > arm:
            edge_sticks += 1
    if not res <= 1e-6:  # a NaN residual (a non-finite system) is no solution either
        violation = max(violation, res * 1e6) if math.isfinite(res) else math.inf
    return (violation > 0, edge_sticks, len(slipping), violation, slipping, F, lams, margins, res)


def _choice(candidate) -> tuple:
    """solve_modes' order of the candidates: consistent first (else the least violation), then
    the fewest contacts sticking on their cone's edge, then the fewest slipping (a contact that
    can stick sticks); min keeps the first of equals, i.e. the first split tried."""
    inconsistent, edge_sticks, n_slipping, violation = candidate[:4]
    return inconsistent, violation if inconsistent else 0.0, edge_sticks, n_slipping


def solve_modes(W: np.ndarray, y0: np.ndarray, blocks: list[ContactBlock], *, force_tolerance: float,
                arm: float, acceleration_tolerance: float = 1e-7) -> ModeSolution:
    """The modes of all contacts at one instant (see the module docstring).

    Args:
        W, y0: the stacked sticking rows' Delassus operator and their stabilised accelerations
            at zero reaction (y = W F + y0).
        blocks: the contacts.
        force_tolerance: N; a sticking reaction this far outside its cone still sticks.
        arm: N; a sticking reaction closer to its cone than this is on its edge (its slip event
            cannot be armed): such a contact slips if slipping is consistent.
        acceleration_tolerance: m/s^2; a slip from rest that would accelerate against its
            friction by less than this is consistent (the onset of slip with mu_s = mu_k starts
            at zero acceleration).
    """
    F_stick = minimum_norm_solve(W, -y0) if len(y0) else np.zeros(0)  # the evaluation's reactions
    at_rest = [i for i, b in enumerate(blocks) if b.sliding is None]
    forced = frozenset(i for i in at_rest if blocks[i].must_slip)
    free = [i for i in at_rest if i not in forced]
    candidates = []
    for slipping in _splits(forced, free):
        if candidates and not candidates[-1][0] and candidates[-1][1] == 0:
            # a consistent split with no contact sticking on its cone's edge: no later split
            # (as many slipping contacts or more) can come first in the choice below, and the
            # inconsistent ones are most of a solve's cost (Newton's 40 iterations on no root)
            break
        candidates.append(_candidate(W, y0, blocks, slipping, F_stick, force_tolerance, arm, acceleration_tolerance))
    best = min(candidates, key=_choice)
    inconsistent, _, _, _, slipping, F, lams, margins, res = best
    modes, directions, rates = [], [], []
    for i, b in enumerate(blocks):
        if b.sliding is not None:
            modes.append("slip")
            directions.append(np.asarray(b.sliding, dtype=float))
            rates.append(np.nan)
        elif i in slipping:
            f = friction_of(b, F)
            norm = _norm(f)
            modes.append("slip")
            directions.append(-f / norm if norm > 0 else np.eye(len(f))[0])
            rates.append(lams[i])
        else:
            modes.append("stick")
            directions.append(None)
            rates.append(np.nan)
    return ModeSolution(modes, directions, F, margins, rates, not inconsistent, res)


REST_SPEED = 1e-9  # m/s: a slipping contact slower than this is at rest (its slip has just begun)


def contact_blocks(stick_slip, ev) -> tuple[dict[int, int], list[ContactBlock], np.ndarray, np.ndarray]:
    """The rigid contacts of an evaluation as blocks of the stacked sticking rows, with W and y0.

    y0 comes from the evaluation's own solution: its constrained rows accelerate at zero (their
    stabilised targets), a slipping contact's freed tangential rows at J a + A, and its reactions
    F are known, so y0 = y - W F; no second solve of the dynamics is needed."""
    from scipy.linalg import cho_factor, cho_solve

    from .friction import slip_direction, torsion_row

    index, blocks, Js, ys, Fs = {}, [], [], [], []
    start = 0
    for i, c in enumerate(ev.contacts):
        if c is None or ev.rows[i] is None:
            continue
        full = ev.rows[i].all_rows
        k = torsion_row(c, full)
        tangential = (0, 1) if k is None else (0, 1, k)
        rho = stick_slip.radius(c, i)
        sliding, must_slip = None, False
        y = np.zeros(len(full.A))
        if c.slip is not None:
            y[list(tangential)] = (full.J @ ev.a + full.A)[list(tangential)]
            direction, speed = slip_direction(c, full, rho)
            if stick_slip.creeping(c, i, ev):
                pass  # in the stiction band: at rest, it may stick (friction.STICTION_SPEED)
            elif speed > REST_SPEED:
                sliding = direction
            else:
                must_slip = True
        fr = stick_slip.friction
        blocks.append(ContactBlock(start, len(full.A), tangential, rho if k is not None else 0.0, fr.static,
                                   fr.kinetic, sliding, must_slip))
        index[i] = len(blocks) - 1
        Js.append(full.J)
        ys.append(y)
        Fs.append(ev.reactions[i].F)
        start += len(full.A)
    if not blocks:
        return index, blocks, np.zeros((0, 0)), np.zeros(0)
    J = np.vstack(Js)
    W = J @ cho_solve(cho_factor(ev.H), J.T)
    y0 = np.concatenate(ys) - W @ np.concatenate(Fs)
    return index, blocks, W, y0
