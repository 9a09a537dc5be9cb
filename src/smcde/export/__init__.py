"""From simulation to the real loop: the stepping controller, C code, python-control."""

from .stepping import ControllerState, DiscreteController

__all__ = ["ControllerState", "DiscreteController"]
