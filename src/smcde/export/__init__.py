"""From simulation to the real loop: the stepping controller, C code, python-control."""

from .c_code import export_c
from .control_interop import ControlModels, plant_from_control, to_control
from .stepping import ControllerState, DiscreteController

__all__ = ["ControlModels", "ControllerState", "DiscreteController", "export_c",
           "plant_from_control", "to_control"]
