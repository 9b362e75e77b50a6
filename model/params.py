"""The eight uncertain model parameters: names, units, priors, nominal point, validation.

Priors are the uniform bounds of the paper's Table 2 (numerics §8.1). The upper bound of K_V is
1.105e6 dyn/cm^2 (+30 % of 8.5e5, which the paper's table rounds to 1.11e6).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np


class ParameterError(ValueError):
    """A model parameter is unknown, malformed, outside its prior or physically impossible."""


@dataclass(frozen=True, slots=True)
class ParameterSpec:
    """One uncertain parameter.

    Parameters
    ----------
    name : str
        Identifier used everywhere (CLI, files, dashboard).
    symbol : str
        Mathematical symbol (LaTeX-free, for labels).
    unit : str
        Unit string; "-" for dimensionless.
    lower, upper : float
        Bounds of the uniform prior. [unit]
    nominal : float
        Nominal value. [unit]
    description : str
        One-line description.
    """

    name: str
    symbol: str
    unit: str
    lower: float
    upper: float
    nominal: float
    description: str


PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("K_A", "K_A", "dyn/cm^2", 5.6e5, 1.04e6, 7.0e5,
                  "Stiffness Eh/r0 of the proximal arteries"),
    ParameterSpec("K_ST", "K_ST", "dyn/cm^2", 1.75e5, 3.25e5, 2.0e5,
                  "Stiffness Eh/r0 of the structured-tree vessels (arterial and venous)"),
    ParameterSpec("K_V", "K_V", "dyn/cm^2", 5.95e5, 1.105e6, 6.0e5,
                  "Stiffness Eh/r0 of the proximal veins"),
    ParameterSpec("alpha", "alpha", "-", 0.80, 0.92, 0.83,
                  "Major radius scaling factor of the structured tree"),
    ParameterSpec("beta", "beta", "-", 0.60, 0.70, 0.67,
                  "Minor radius scaling factor of the structured tree"),
    ParameterSpec("lrr_A", "lrr_A", "-", 10.0, 50.0, 26.0,
                  "Length-to-radius ratio of the arterial tree vessels"),
    ParameterSpec("lrr_V", "lrr_V", "-", 10.0, 50.0, 15.0,
                  "Length-to-radius ratio of the venous tree vessels"),
    ParameterSpec("r_min", "r_min", "cm", 1.0e-3, 1.0e-2, 0.0085,
                  "Radius at which the arterial and venous trees are joined"),
)

NAMES: tuple[str, ...] = tuple(p.name for p in PARAMETERS)
SPECS: dict[str, ParameterSpec] = {p.name: p for p in PARAMETERS}

#: Largest power of alpha or beta allowed in a structured tree (keeps trees finite).
MAX_TREE_GENERATIONS = 1000


@dataclass(frozen=True, slots=True)
class ModelParameters:
    """A validated point in parameter space (see ``PARAMETERS`` for units)."""

    K_A: float
    K_ST: float
    K_V: float
    alpha: float
    beta: float
    lrr_A: float
    lrr_V: float
    r_min: float

    def as_dict(self) -> dict[str, float]:
        return {n: float(getattr(self, n)) for n in NAMES}

    def as_array(self) -> np.ndarray:
        return np.array([getattr(self, n) for n in NAMES], dtype=float)

    def replace(self, **changes: float) -> ModelParameters:
        d = self.as_dict()
        d.update(changes)
        return ModelParameters(**d)


def nominal() -> dict[str, float]:
    """The nominal parameter point as a mapping name -> value."""
    return {p.name: p.nominal for p in PARAMETERS}


def bounds() -> dict[str, tuple[float, float]]:
    """Prior bounds as a mapping name -> (lower, upper)."""
    return {p.name: (p.lower, p.upper) for p in PARAMETERS}


def _fmt_range(spec: ParameterSpec) -> str:
    unit = "" if spec.unit == "-" else f" {spec.unit}"
    return f"[{spec.lower:g}, {spec.upper:g}]{unit}"


def check_physical(name: str, value: float, min_root_radius: float | None = None) -> None:
    """Refuse a value that no model can use, whatever the prior. Raises ParameterError."""
    if name not in SPECS:
        raise ParameterError(f"unknown parameter {name!r}; valid names: {', '.join(NAMES)}")
    if not math.isfinite(value):
        raise ParameterError(f"parameter {name} = {value!r} is not a finite number")
    if name in ("K_A", "K_ST", "K_V", "lrr_A", "lrr_V", "r_min") and value <= 0:
        raise ParameterError(f"parameter {name} = {value:g} must be positive")
    if name in ("alpha", "beta") and not (0.0 < value < 1.0):
        raise ParameterError(
            f"parameter {name} = {value:g} must lie in (0, 1) for the structured tree to end"
        )
    if name == "r_min" and min_root_radius is not None and value >= min_root_radius:
        raise ParameterError(
            f"parameter r_min = {value:g} cm must be below the smallest structured-tree root "
            f"radius {min_root_radius:g} cm"
        )


def validate(
    values: Mapping[str, float] | ModelParameters | None = None,
    *,
    allow_outside_prior: bool = False,
    min_root_radius: float | None = 0.293,
    **kwargs: float,
) -> ModelParameters:
    """Validate a (partial) parameter mapping and fill in nominal values.

    Parameters
    ----------
    values : mapping or ModelParameters, optional
        Parameter values in the units of ``PARAMETERS``; missing names take nominal values.
    allow_outside_prior : bool
        Accept values outside the Table-2 prior (still refusing impossible ones).
    min_root_radius : float or None
        Smallest structured-tree root radius of the network; ``r_min`` must lie below it. [cm]
    **kwargs
        More parameter values, merged over ``values``.

    Returns
    -------
    ModelParameters

    Raises
    ------
    ParameterError
        Naming the parameter, its value and the valid range.
    """
    if isinstance(values, ModelParameters):
        merged: dict[str, float] = values.as_dict()
    else:
        merged = dict(values or {})
    merged.update(kwargs)
    point = nominal()
    for name, raw in merged.items():
        if name not in SPECS:
            raise ParameterError(f"unknown parameter {name!r}; valid names: {', '.join(NAMES)}")
        try:
            value = float(raw)
        except (TypeError, ValueError):
            raise ParameterError(f"parameter {name} = {raw!r} is not a number") from None
        check_physical(name, value, min_root_radius)
        spec = SPECS[name]
        if not allow_outside_prior and not (spec.lower <= value <= spec.upper):
            raise ParameterError(
                f"parameter {name} = {value:g} is outside its prior range {_fmt_range(spec)}"
                " (pass allow_outside_prior=True / --allow-outside-prior to explore it)"
            )
        point[name] = value
    return ModelParameters(**point)


def parse_assignments(items: list[str], extra: tuple[str, ...] = ()) -> dict[str, float]:
    """Parse ``NAME=VALUE`` strings from a command line (``extra``: more accepted names, e.g.
    the boundary inputs). Raises ParameterError."""
    out: dict[str, float] = {}
    valid = ", ".join((*NAMES, *extra))
    for item in items:
        if "=" not in item:
            raise ParameterError(f"expected NAME=VALUE, got {item!r}; names: {valid}")
        name, _, text = item.partition("=")
        name = name.strip()
        if name not in SPECS and name not in extra:
            raise ParameterError(f"unknown parameter {name!r}; valid names: {valid}")
        try:
            out[name] = float(text)
        except ValueError:
            raise ParameterError(f"parameter {name} = {text!r} is not a number") from None
    return out
