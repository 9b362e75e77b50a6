"""The two boundary inputs: cardiac output and mean left-atrial (wedge) pressure.

The model is driven by a prescribed MPA inflow waveform and a left-atrial pressure waveform
(``assets/waveforms``). Two scalar inputs set their levels without changing their shapes:

* ``cardiac_output`` [L/min] scales the inflow waveform so that its mean over the cycle is the
  given cardiac output (``Q(t) * CO / mean(Q)``: the shape, and so the stroke pattern, kept);
* ``la_mean_pressure`` [mmHg] shifts the left-atrial waveform so that its mean is the given
  value (``p(t) - mean(p) + LAP``: the pulsatile part kept).

Left unset (None) the waveforms are used as loaded, bit for bit: the shipped ones have a
cardiac output of 6.86 L/min and a mean left-atrial pressure of 5.9 mmHg. A user's own
waveform files are rescaled the same way.

Priors (uniform, for ensembles and calibration), chosen to cover rest in health and disease:

* cardiac output 3.5-8.5 L/min: resting values of healthy adults in right-heart
  catheterisation studies (Kovacs et al. 2009, about 4-8 L/min) and the low outputs of
  pulmonary arterial hypertension;
* mean left-atrial pressure 4-22 mmHg: normal pulmonary arterial wedge pressure is at most
  15 mmHg, above it pulmonary hypertension is post-capillary (Humbert et al. 2022, the 2022
  ESC/ERS guidelines), and resting wedge pressures in left-heart disease reach the low 20s.

References
----------
G. Kovacs, A. Berghold, S. Scheidl, H. Olschewski, "Pulmonary arterial pressure during rest
and exercise in healthy subjects: a systematic review", Eur Respir J 34 (2009) 888-894.
M. Humbert et al., "2022 ESC/ERS Guidelines for the diagnosis and treatment of pulmonary
hypertension", Eur Heart J 43 (2022) 3618-3731.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .params import ParameterError

__all__ = [
    "BOUNDARY_NAMES",
    "BOUNDARY_SPECS",
    "BoundaryInputs",
    "BoundarySpec",
    "ML_S_PER_L_MIN",
    "apply_boundary",
    "nominal_boundary",
    "period_mean",
    "split_boundary",
    "validate_boundary",
]

#: mL/s in one L/min.
ML_S_PER_L_MIN = 1000.0 / 60.0


@dataclass(frozen=True, slots=True)
class BoundarySpec:
    """One boundary input: its unit, prior, physically possible range and meaning.

    ``lower``/``upper`` bound the uniform prior [unit]; values outside it are refused unless
    ``allow_outside_prior``; values outside ``(physical_lower, physical_upper)`` always are.
    """

    name: str
    unit: str
    lower: float
    upper: float
    physical_lower: float
    physical_upper: float
    description: str


BOUNDARY_SPECS: dict[str, BoundarySpec] = {
    "cardiac_output": BoundarySpec(
        "cardiac_output", "L/min", 3.5, 8.5, 0.0, 40.0,
        "Cardiac output: the mean of the MPA inflow waveform (its shape kept)"),
    "la_mean_pressure": BoundarySpec(
        "la_mean_pressure", "mmHg", 4.0, 22.0, 0.0, 60.0,
        "Mean left-atrial (wedge) pressure: the mean of the left-atrial waveform (its "
        "pulsatile part kept)"),
}
BOUNDARY_NAMES: tuple[str, ...] = tuple(BOUNDARY_SPECS)


@dataclass(frozen=True, slots=True)
class BoundaryInputs:
    """Validated boundary inputs; None leaves that waveform as loaded.

    Attributes
    ----------
    cardiac_output : float or None
        [L/min]
    la_mean_pressure : float or None
        [mmHg]
    """

    cardiac_output: float | None = None
    la_mean_pressure: float | None = None

    def as_dict(self) -> dict[str, float | None]:
        return {"cardiac_output": self.cardiac_output,
                "la_mean_pressure": self.la_mean_pressure}


def split_boundary(values: Mapping[str, float] | None
                   ) -> tuple[dict[str, float], dict[str, float]]:
    """Split a mapping into (model parameters, boundary inputs) by name."""
    rest, boundary = {}, {}
    for k, v in (values or {}).items():
        (boundary if k in BOUNDARY_SPECS else rest)[k] = v
    return rest, boundary


def validate_boundary(values: Mapping[str, float | None] | BoundaryInputs | None = None, *,
                      allow_outside_prior: bool = False) -> BoundaryInputs:
    """Check boundary inputs before any work; missing or None ones stay unset.

    Raises
    ------
    ParameterError
        Naming the input, its value and the valid range.
    """
    if isinstance(values, BoundaryInputs):
        values = values.as_dict()
    out: dict[str, float | None] = {}
    for name, raw in (values or {}).items():
        if name not in BOUNDARY_SPECS:
            raise ParameterError(f"unknown boundary input {name!r}; valid names: "
                                 f"{', '.join(BOUNDARY_NAMES)}")
        if raw is None:
            out[name] = None
            continue
        spec = BOUNDARY_SPECS[name]
        try:
            value = float(raw)
        except (TypeError, ValueError):
            raise ParameterError(f"boundary input {name} = {raw!r} is not a number") from None
        if not math.isfinite(value) or not spec.physical_lower < value < spec.physical_upper:
            raise ParameterError(
                f"boundary input {name} = {value!r} {spec.unit} is physically impossible "
                f"(must lie in ({spec.physical_lower:g}, {spec.physical_upper:g}) {spec.unit})")
        if not allow_outside_prior and not spec.lower <= value <= spec.upper:
            raise ParameterError(
                f"boundary input {name} = {value:g} {spec.unit} is outside its prior "
                f"[{spec.lower:g}, {spec.upper:g}] {spec.unit}; pass allow_outside_prior / "
                "--allow-outside-prior to use it")
        out[name] = value
    return BoundaryInputs(**out)


def period_mean(waveform: NDArray[np.float64]) -> float:
    """Mean over one period of a periodic waveform sampled at both ends (n + 1 samples).

    The last sample repeats the first, so the mean of the first n is the exact time mean
    of the sampled period (the trapezoidal rule of a periodic function).
    """
    w = np.asarray(waveform, dtype=np.float64)
    return float(np.mean(w[:-1]))


def nominal_boundary(inflow: str = "reconstructed", la: str | None = None) -> dict[str, float]:
    """The boundary inputs of the shipped waveforms (what a run with none set uses):
    ``{'cardiac_output': 6.86 L/min, 'la_mean_pressure': 5.9 mmHg}`` (rounded here)."""
    from . import io

    return {"cardiac_output": period_mean(io.load_inflow(inflow)) / ML_S_PER_L_MIN,
            "la_mean_pressure": period_mean(io.load_la_pressure(la))}


def apply_boundary(q_in: NDArray[np.float64], p_la: NDArray[np.float64],
                   boundary: BoundaryInputs
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The inflow [mL/s] and left-atrial pressure [mmHg] waveforms with the boundary inputs
    applied (module docstring); unset inputs return the waveform object unchanged.

    Raises
    ------
    ParameterError
        If the inflow has no positive mean to scale, or the shifted left-atrial pressure
        would fall to zero or below somewhere in the cycle.
    """
    if boundary.cardiac_output is not None:
        mean = period_mean(q_in)
        if not mean > 0:
            raise ParameterError(f"the inflow waveform has mean {mean:g} mL/s: it cannot be "
                                 "scaled to a cardiac output")
        q_in = np.asarray(q_in, dtype=np.float64) * (
            boundary.cardiac_output * ML_S_PER_L_MIN / mean)
    if boundary.la_mean_pressure is not None:
        p = np.asarray(p_la, dtype=np.float64)
        p_la = p - period_mean(p) + boundary.la_mean_pressure
        if not np.all(p_la > 0):
            raise ParameterError(
                f"boundary input la_mean_pressure = {boundary.la_mean_pressure:g} mmHg makes "
                f"the left-atrial waveform reach {float(p_la.min()):.3g} mmHg (its pulsatile "
                f"part spans {float(p.max() - p.min()):.3g} mmHg); choose a higher mean")
    return q_in, p_la
