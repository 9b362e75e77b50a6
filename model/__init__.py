"""Multiscale pulmonary arterial and venous hemodynamics (Colebank & Chesler).

Public API
----------
Parameters : PARAMETERS, NAMES, nominal, bounds, validate, ModelParameters, ParameterError
Settings   : Settings, preset, PRESETS
Network    : load_network, Network
Trees      : grand_admittance, impulse_response
Failures   : SimulationError and its subclasses (model.errors)

The names are loaded on first use (PEP 562), so that ``python -m model`` can set up the
process (thread pools) before numpy is imported.

Citations in the docstrings, "numerics §x.y" and the quirk ids "Qn", refer to the
numerical conventions in ``docs/numerics.md``.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "NAMES": "params", "PARAMETERS": "params", "ModelParameters": "params",
    "ParameterError": "params", "bounds": "params", "nominal": "params",
    "validate": "params", "PRESETS": "settings", "Settings": "settings",
    "preset": "settings", "Network": "network", "load_network": "io", "load_inflow": "io",
    "load_la_pressure": "io", "grand_admittance": "structured_tree",
    "impulse_response": "structured_tree",
    "SimulationError": "errors", "StepError": "errors", "CFLError": "errors",
    "JunctionNewtonError": "errors", "MatchingNewtonError": "errors",
    "NonFiniteStateError": "errors", "NoPeriodicConvergenceError": "errors",
}

__all__ = sorted(_EXPORTS)
__version__ = "0.1.0"


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
