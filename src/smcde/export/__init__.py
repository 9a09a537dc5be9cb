"""From simulation to the real loop: the stepping controller, C code, an FMU, python-control."""

from .c_code import export_c
from .control_interop import ControlModels, plant_from_control, to_control
from .fmu import FmuExport, write_fmu
from .stepping import ControllerState, DiscreteController

__all__ = ["ControlModels", "ControllerState", "DiscreteController", "FmuExport", "export_c",
           "plant_from_control", "to_control", "write_fmu"]
