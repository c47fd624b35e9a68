"""Event integrators: one integration between restarts, with its terminal events located.

An event integrator knows the model only through an `EventProblem` (after fmpy's solver
interface and Drake's IntegratorBase): the right-hand side, the event functions (terminal,
falling through zero) and optionally a native step (the compiled kernel's, kernel/stepper.py).
It owns its saved state (`state` / `restore`). The simulator picks one by name
(`Settings.integrator`, `INTEGRATORS`), so a second method sits beside DOP853 without the
contact automaton knowing.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from scipy.integrate import DOP853
from scipy.optimize import brentq

from .kernel.stepper import KernelDOP853


@dataclass(frozen=True)
class EventProblem:
    """What an event integrator knows of the model.

    rhs: (t, y) -> dy/dt. events: (t, y) -> float, each an event where it falls through zero.
    native_step: (t0, y0) -> a NativeStep or None (kernel/stepper.py); None: scipy's steps only.
    stiffness: what makes the problem stiff (w(t, y), the auto rule's memory) or None.
    """

    rhs: Callable[[float, np.ndarray], np.ndarray]
    events: Sequence[Callable[[float, np.ndarray], float]]
    native_step: Callable | None = None
    stiffness: object | None = None  # integrators/stiffness.Stiffness: the W of the implicit integrators


class LazyDense:
    """The last step's dense output, made when it is first asked for: DOP853's costs three more
    evaluations a step (its extra stages), and only a step with an event in it, a sample or the
    run's end inside it is asked (as scipy's own solve_ivp makes it only where it is needed).
    `detach` before the solver steps again: the solver's buffers are the next step's then."""

    __slots__ = ("_solver", "_dense")

    def __init__(self, solver):
        self._solver, self._dense = solver, None

    def made(self):
        """The dense output itself (made now if it was not yet)."""
        if self._dense is None:
            if self._solver is None:
                raise RuntimeError("the dense output of a step before the solver's last one")
            self._dense = self._solver.dense_output()
        return self._dense

    def detach(self) -> None:
        self._solver = None

    def __call__(self, t):
        return self.made()(t)


class DOP853Events:
    """scipy's DOP853 stepped one step at a time (its steps the kernel's where `native_step`
    gives one), the event functions checked after every step and the earliest root located on
    the step's dense output with brentq, as solve_ivp does (xtol = rtol = 4 eps).

    `hit` is the earliest event (time, index into problem.events) in the last step, or None; the
    owner handles it when it reaches it, which may be several calls later."""

    EPS = np.finfo(float).eps
    CRAWL_STEPS, CRAWL_SPAN = 200, 1e-6  # accepted steps, s: steps below 5e-9 s are a crawl

    def __init__(self, problem: EventProblem, t0: float, y0: np.ndarray, horizon: float, *, rtol: float,
                 atol: float, max_step: float, first_step: float | None = None):
        self.problem = problem
        options = dict(rtol=rtol, atol=atol, max_step=max_step)
        if first_step is not None and first_step > 0 and horizon > t0:
            options["first_step"] = min(first_step, horizon - t0, max_step)  # else scipy's heuristic
        self.solver = self._make_solver(problem, t0, y0, horizon, **options)
        self.g = [f(t0, self.solver.y) for f in problem.events]
        self.dense = None
        self.hit = None
        self.crawl = (t0, 0)  # (time of the last mark, accepted steps since)
        self.free_step = None  # s: see step(); what a restart for new inputs starts with (Simulator.set_inputs)

    @staticmethod
    def _make_solver(problem: EventProblem, t0, y0, t_bound, **options):
        if problem.native_step is None:
            return DOP853(problem.rhs, t0, y0, t_bound, **options)
        return KernelDOP853(problem.rhs, t0, y0, t_bound, native=problem.native_step, **options)

    @property
    def t(self) -> float:
        return self.solver.t

    @property
    def y(self) -> np.ndarray:
        return self.solver.y

    def step(self) -> None:
        """One accepted step (going on past a bound reached with the inputs held); raises
        RuntimeError if the integration fails."""
        sv = self.solver
        if sv.status == "finished":  # reached its bound with the inputs held: go on
            sv.t_bound, sv.status = np.inf, "running"
        free = sv.t + sv.h_abs < sv.t_bound  # a step its bound does not cut short
        if isinstance(self.dense, LazyDense):
            self.dense.detach()
        message = sv.step()
        if sv.status == "failed":
            raise RuntimeError(f"integration failed at t = {sv.t} s: {message}")
        if free:
            self.free_step = sv.h_abs  # the error control's proposal after a step of its own size
        self.dense = LazyDense(sv)
        events = self.problem.events
        g_new = [f(sv.t, sv.y) for f in events]
        roots = []
        for j, (g0, g1) in enumerate(zip(self.g, g_new)):
            if g0 >= 0 and g1 <= 0:  # direction -1, as find_active_events
                te = brentq(lambda t, f=events[j]: f(t, self.dense(t)), sv.t_old, sv.t,
                            xtol=4 * self.EPS, rtol=4 * self.EPS)
                roots.append((te, j))
        self.g = g_new
        self.hit = min(roots) if roots else None
        mark, steps = self.crawl
        self.crawl = (sv.t, 0) if sv.t - mark > self.CRAWL_SPAN else (mark, steps + 1)

    def continue_with_new_inputs(self, until: float, y: np.ndarray) -> bool:
        """Go on from the end of the last step, at the state `y` there (the owner's projection of
        the step's end), with inputs that changed there (the problem's right-hand side, events and
        native step see them now): the solver's state, f, kernel stepper and the event functions'
        values are made again there, and its steps end at `until`. False, and nothing changed,
        where an event function is not clearly positive there (it could not fall through zero: the
        owner restarts and settles instead)."""
        sv = self.solver
        t, y = sv.t, np.array(y, dtype=float)
        g = [f(t, y) for f in self.problem.events]
        if not all(x > 0 for x in g):
            return False
        sv.y = y
        sv.f = sv.fun(t, y)
        if hasattr(sv, "_stepper"):  # the kernel's stepper holds the inputs: made for the new ones
            native = self.problem.native_step
            sv._stepper = native(t, y) if native is not None else None
        if hasattr(sv, "_W_of"):
            sv._W_of = None  # ROS34PW2's W from the new inputs' evaluation
        sv.t_bound, sv.status = float(until), "running"
        self.g, self.hit = g, None
        return True

    @property
    def crawling(self) -> bool:
        """CRAWL_STEPS accepted steps within CRAWL_SPAN."""
        return self.crawl[1] > self.CRAWL_STEPS

    # scipy's RungeKutta fields that carry a DOP853 integration on bit for bit
    SOLVER_STATE = ("t", "y", "f", "h_abs", "t_old", "h_previous", "y_old", "status", "t_bound", "nfev")

    def state(self) -> dict:
        """Plain copies of everything the integration evolves (picklable)."""
        sv = self.solver
        out = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k in self.SOLVER_STATE
               for v in [getattr(sv, k)]}
        dense = self.dense.made() if isinstance(self.dense, LazyDense) else self.dense
        return {"solver": out, "g": list(self.g), "dense": dense, "hit": self.hit, "crawl": self.crawl,
                "free_step": self.free_step}

    @classmethod
    def restore(cls, problem: EventProblem, state: dict, keep: Sequence[int], *, rtol: float, atol: float,
                max_step: float) -> "DOP853Events":
        """The integration of `state` going on with `problem`, whose events are the saved ones
        at the indices `keep` (the owner may drop some, e.g. a stop function it cannot save)."""
        st = state["solver"]
        new = cls(problem, st["t"], st["y"], st["t_bound"], rtol=rtol, atol=atol, max_step=max_step)
        for k, v in st.items():
            setattr(new.solver, k, v.copy() if isinstance(v, np.ndarray) else v)
        keep = list(keep)
        new.g = [state["g"][j] for j in keep]
        new.dense = state["dense"]
        hit = state["hit"]
        new.hit = None if hit is None or hit[1] not in keep else (hit[0], keep.index(hit[1]))
        new.crawl = state.get("crawl", (st["t"], 0))
        new.free_step = state.get("free_step")
        return new


INTEGRATORS: dict[str, type] = {"dop853": DOP853Events}
from .integrators import events as _events  # noqa: E402,F401 - adds "rosenbrock" and "auto" (built on DOP853Events)


def make_integrator(name: str, problem: EventProblem, t0: float, y0: np.ndarray, horizon: float, *, rtol: float,
                    atol: float, max_step: float, first_step: float | None = None):
    """The event integrator `name` (INTEGRATORS) for `problem` from (t0, y0) up to `horizon`."""
    try:
        cls = INTEGRATORS[name]
    except KeyError:
        raise ValueError(f"unknown integrator {name!r}: give one of {', '.join(sorted(INTEGRATORS))}") from None
    return cls(problem, t0, y0, horizon, rtol=rtol, atol=atol, max_step=max_step, first_step=first_step)


def restore_integrator(name: str, problem: EventProblem, state: dict, keep: Sequence[int], *, rtol: float,
                       atol: float, max_step: float):
    """The event integrator `name` restored from its `state` (see DOP853Events.restore)."""
    return INTEGRATORS[name].restore(problem, state, keep, rtol=rtol, atol=atol, max_step=max_step)
