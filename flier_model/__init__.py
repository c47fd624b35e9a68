"""flier: dynamics of humanoid robots and human bodies through flight, impact, contact and
tipping over (Potkonjak et al.), with Pinocchio for the rigid-body quantities.

Kept light on purpose: importing the package imports nothing heavy, so the platform FMUs can
use `flier_model.ports` without Pinocchio.
"""
__version__ = "0.1.0"
