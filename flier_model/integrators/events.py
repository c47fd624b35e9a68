"""ROS34PW2 and the "auto" choice as event integrators (event_integrator.py's INTEGRATORS).

Both are DOP853Events (its event location on the dense output, crawl detection, saved state)
with another solver underneath: `RosenbrockEvents` always ROS34PW2 with the problem's W
(`EventProblem.stiffness`, integrators/stiffness.py), `AutoEvents` DOP853 or ROS34PW2 as
`stiffness.choose` decides at its start and every AUTO_SPAN of held inputs. Their saved state
is DOP853Events' (ROS34PW2 has scipy's RK step fields) plus, for AutoEvents, the kind running.
"""
from __future__ import annotations

import numpy as np

from ..event_integrator import INTEGRATORS, DOP853Events
from ..kernel.stepper import KernelRosenbrockW
from .rosenbrock import RosenbrockW
from .stiffness import AUTO_SPAN, choose

__all__ = ["AutoEvents", "RosenbrockEvents", "integrator_kind"]


def integrator_kind(solver) -> str:
    """"rosenbrock" or "dop853": the method `solver` (an event integrator's solver) is."""
    return "rosenbrock" if isinstance(solver, RosenbrockW) else "dop853"


def _rosenbrock(problem, t0, y0, t_bound, **options) -> RosenbrockW:
    if problem.stiffness is None:
        raise ValueError("ROS34PW2 needs the problem's stiffness (EventProblem.stiffness: its W)")
    if problem.native_step is None:
        return RosenbrockW(problem.rhs, t0, y0, t_bound, jacobian=problem.stiffness.w, **options)
    return KernelRosenbrockW(problem.rhs, t0, y0, t_bound, jacobian=problem.stiffness.w,
                             native=problem.native_step, **options)


class RosenbrockEvents(DOP853Events):
    """DOP853Events with ROS34PW2 stepping (Settings.integrator "rosenbrock")."""

    @staticmethod
    def _make_solver(problem, t0, y0, t_bound, **options):
        return _rosenbrock(problem, t0, y0, t_bound, **options)


class AutoEvents(DOP853Events):
    """DOP853Events whose solver is DOP853 or ROS34PW2 by `stiffness.choose` (Settings.integrator
    "auto"): at its start and, with the inputs held, every AUTO_SPAN (docs/integrators.md)."""

    def __init__(self, problem, t0, y0, horizon, *, kind: str | None = None, **kw):
        self._kind = kind  # given: the kind a restored state ran (no choice then)
        super().__init__(problem, t0, y0, horizon, **kw)

    def _make_solver(self, problem, t0, y0, t_bound, **options):
        if self._kind == "rosenbrock":
            return _rosenbrock(problem, t0, y0, t_bound, **options)
        if self._kind == "dop853":
            return DOP853Events._make_solver(problem, t0, y0, t_bound, **options)
        t_bound = min(t_bound, t0 + AUTO_SPAN)
        measured = options.get("first_step")
        if measured is not None:
            options = {**options, "first_step": min(measured, t_bound - t0)}
        dop853 = DOP853Events._make_solver(problem, t0, y0, t_bound, **options)
        if problem.stiffness is None or choose(problem.stiffness, dop853, measured)[0] == "dop853":
            return dop853
        return _rosenbrock(problem, t0, y0, t_bound, **options)

    def step(self) -> None:
        sv = self.solver
        if sv.status == "finished":  # its span reached with the inputs held: choose again from the step reached
            self._kind = None
            options = dict(rtol=sv.rtol, atol=sv.atol, max_step=sv.max_step)
            if self.free_step:
                options["first_step"] = self.free_step
            self.solver = self._make_solver(self.problem, sv.t, sv.y, np.inf, **options)
        super().step()

    def continue_with_new_inputs(self, until: float, y) -> bool:
        return False  # it chooses its method again at each restart for new inputs

    def state(self) -> dict:
        return {**super().state(), "kind": integrator_kind(self.solver)}

    @classmethod
    def restore(cls, problem, state: dict, keep, **kw) -> "AutoEvents":
        def make(*args, **options):  # the kind that ran, not a new choice
            return cls(*args, kind=state.get("kind"), **options)
        return DOP853Events.restore.__func__(make, problem, state, keep, **kw)


INTEGRATORS.update(rosenbrock=RosenbrockEvents, auto=AutoEvents)
