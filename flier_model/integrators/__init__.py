"""Integrators beside scipy's DOP853 for the hybrid simulation (issue 18).

rosenbrock.py: the Rosenbrock-W method ROS34PW2 with scipy's OdeSolver interface, for any W.
stiffness.py: the W of a Simulator (its PD gains projected on its contacts), the estimate of
its fastest eigenvalue, and the rule that picks DOP853 or ROS34PW2 for a segment.
"""
from .rosenbrock import ROS34PW2, DenseW, HermiteDenseOutput, RosenbrockW

__all__ = ["ROS34PW2", "DenseW", "HermiteDenseOutput", "RosenbrockW"]
