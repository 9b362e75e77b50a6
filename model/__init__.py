"""Multiscale pulmonary arterial and venous hemodynamics (Colebank & Chesler).

Public API
----------
Parameters : PARAMETERS, NAMES, nominal, bounds, validate, ModelParameters, ParameterError
Settings   : Settings, preset, PRESETS
Network    : load_network, Network
Trees      : grand_admittance, impulse_response
"""

from .io import load_inflow, load_la_pressure, load_network
from .network import Network
from .params import (
    NAMES,
    PARAMETERS,
    ModelParameters,
    ParameterError,
    bounds,
    nominal,
    validate,
)
from .settings import PRESETS, Settings, preset

__all__ = [
    "NAMES", "PARAMETERS", "ModelParameters", "ParameterError", "bounds", "nominal",
    "validate", "PRESETS", "Settings", "preset", "Network", "load_network", "load_inflow",
    "load_la_pressure",
]
__version__ = "0.1.0"
