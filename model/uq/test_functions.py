"""Analytic test functions with known Sobol' indices (Ishigami, Sobol' G, linear).

Each function maps inputs ``x (n, d)`` to outputs; a companion returns the exact moments
and indices. The constants and formulas are collected in ``shared/UQ_REFERENCES.md``.

References
----------
T. Ishigami, T. Homma, "An importance quantification technique in uncertainty analysis for
computer models", ISUMA 1990, 398-403. https://doi.org/10.1109/ISUMA.1990.151285

A. Saltelli, I. M. Sobol', "About the use of rank transformation in sensitivity analysis of
model output", Reliability Engineering & System Safety 50 (1995) 225-239.
https://doi.org/10.1016/0951-8320(95)00099-2
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "ISHIGAMI_BOUNDS",
    "SOBOL_G_A",
    "AnalyticIndices",
    "ishigami",
    "ishigami_indices",
    "ishigami_time",
    "ishigami_time_generalized",
    "linear",
    "linear_generalized",
    "sobol_g",
    "sobol_g_bounds",
    "sobol_g_indices",
]

#: Ishigami inputs are independent U(-pi, pi).
ISHIGAMI_BOUNDS: tuple[tuple[float, float], ...] = ((-np.pi, np.pi),) * 3

#: Saltelli & Sobol' (1995) coefficients for 8 inputs: two important, two moderately, four
#: negligible inputs.
SOBOL_G_A: tuple[float, ...] = (0.0, 1.0, 4.5, 9.0, 99.0, 99.0, 99.0, 99.0)


@dataclass(frozen=True, slots=True)
class AnalyticIndices:
    """Exact moments and Sobol' indices of a test function.

    Attributes
    ----------
    mean, variance : float
        Mean and variance of the output.
    first, total : ndarray, shape (d,)
        First-order and total Sobol' indices. [-]
    """

    mean: float
    variance: float
    first: NDArray[np.float64]
    total: NDArray[np.float64]


def _inputs(x: ArrayLike, d: int) -> NDArray[np.float64]:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != d:
        raise ValueError(f"inputs must have shape (n, {d}), got {x.shape}")
    return x


def ishigami(x: ArrayLike, a: float = 7.0, b: float = 0.1) -> NDArray[np.float64]:
    """Ishigami function ``sin x1 + a sin^2 x2 + b x3^4 sin x1``.

    Parameters
    ----------
    x : array_like, shape (n, 3)
        Points in [-pi, pi]^3.
    a, b : float
        Coefficients (7 and 0.1 are the usual values).

    Returns
    -------
    ndarray, shape (n,)
    """
    x = _inputs(x, 3)
    return np.sin(x[:, 0]) * (1.0 + b * x[:, 2] ** 4) + a * np.sin(x[:, 1]) ** 2


def _ishigami_parts(a: float, b: float) -> tuple[float, float, float]:
    """Partial variances V1, V2, V13 of the Ishigami function."""
    v1 = 0.5 * (1.0 + b * np.pi**4 / 5.0) ** 2
    v2 = a**2 / 8.0
    v13 = b**2 * np.pi**8 * (1.0 / 18.0 - 1.0 / 50.0)
    return v1, v2, v13


def ishigami_indices(a: float = 7.0, b: float = 0.1) -> AnalyticIndices:
    """Exact moments and indices of :func:`ishigami`.

    Examples
    --------
    >>> ref = ishigami_indices()
    >>> round(ref.variance, 6), np.round(ref.total, 6).tolist()
    (13.844588, [0.557589, 0.442411, 0.243684])
    """
    v1, v2, v13 = _ishigami_parts(a, b)
    var = v1 + v2 + v13
    return AnalyticIndices(
        mean=a / 2.0,
        variance=var,
        first=np.array([v1, v2, 0.0]) / var,
        total=np.array([v1 + v13, v2, v13]) / var,
    )


def ishigami_time(
    x: ArrayLike, t: ArrayLike, a: float = 7.0, b: float = 0.1
) -> NDArray[np.float64]:
    """Time-dependent Ishigami function ``sin x1 + a t sin^2 x2 + b x3^4 sin x1``.

    Parameters
    ----------
    x : array_like, shape (n, 3)
        Points in [-pi, pi]^3.
    t : array_like, shape (k,)
        Times (the reference uses [0, 1]). [-]
    a, b : float
        Coefficients.

    Returns
    -------
    ndarray, shape (n, k)
    """
    x = _inputs(x, 3)
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    static = np.sin(x[:, 0]) * (1.0 + b * x[:, 2] ** 4)
    return static[:, None] + a * np.sin(x[:, 1])[:, None] ** 2 * t[None, :]


def ishigami_time_generalized(
    t: ArrayLike, a: float = 7.0, b: float = 0.1
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact generalized indices of :func:`ishigami_time` over [0, t].

    Parameters
    ----------
    t : array_like, shape (k,)
        Upper integration limits (> 0). [-]
    a, b : float
        Coefficients.

    Returns
    -------
    first, total : ndarray, shape (3, k)
        ``GS_i(t)`` and ``GS_Ti(t)``. [-]

    Notes
    -----
    ``V1`` and ``V13`` do not depend on time and ``V2(t) = a^2 t^2 / 8``, so with
    ``D(t) = (V1 + V13) t + a^2 t^3 / 24``: ``GS1 = V1 t / D``, ``GS2 = a^2 t^3 / (24 D)``,
    ``GS3 = 0``, ``GST1 = (V1 + V13) t / D``, ``GST3 = V13 t / D``.

    Examples
    --------
    >>> first, total = ishigami_time_generalized([1.0])
    >>> np.round(first[:, 0], 6).tolist(), np.round(total[:, 0], 6).tolist()
    ([0.445218, 0.20916, 0.0], [0.79084, 0.20916, 0.345622])
    """
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    v1, _, v13 = _ishigami_parts(a, b)
    d2 = a**2 * t**3 / 24.0
    den = (v1 + v13) * t + d2
    zero = np.zeros_like(t)
    first = np.vstack([v1 * t, d2, zero]) / den
    total = np.vstack([(v1 + v13) * t, d2, v13 * t]) / den
    return first, total


def sobol_g_bounds(dimension: int = len(SOBOL_G_A)) -> tuple[tuple[float, float], ...]:
    """Bounds of the Sobol' G inputs, U(0, 1) each."""
    return ((0.0, 1.0),) * dimension


def sobol_g(x: ArrayLike, a: ArrayLike = SOBOL_G_A) -> NDArray[np.float64]:
    """Sobol' G function ``prod_i (|4 x_i - 2| + a_i) / (1 + a_i)``.

    Parameters
    ----------
    x : array_like, shape (n, d)
        Points in [0, 1]^d.
    a : array_like, shape (d,)
        Non-negative coefficients; small a_i means an important input.

    Returns
    -------
    ndarray, shape (n,)
    """
    a = np.asarray(a, dtype=np.float64)
    x = _inputs(x, a.size)
    return np.prod((np.abs(4.0 * x - 2.0) + a) / (1.0 + a), axis=1)


def sobol_g_indices(a: ArrayLike = SOBOL_G_A) -> AnalyticIndices:
    """Exact moments and indices of :func:`sobol_g`.

    Notes
    -----
    ``V_i = 1 / (3 (1 + a_i)^2)``, ``D = prod (1 + V_i) - 1``, ``S_i = V_i / D`` and
    ``S_Ti = V_i prod_{j != i} (1 + V_j) / D``.

    Examples
    --------
    >>> ref = sobol_g_indices()
    >>> round(float(ref.first[0]), 6), round(float(ref.total[0]), 6)
    (0.716192, 0.787144)
    """
    a = np.asarray(a, dtype=np.float64)
    v = 1.0 / (3.0 * (1.0 + a) ** 2)
    prod = np.prod(1.0 + v)
    var = prod - 1.0
    return AnalyticIndices(mean=1.0, variance=float(var), first=v / var,
                           total=v * (prod / (1.0 + v)) / var)


def linear(x: ArrayLike, coefficients: ArrayLike) -> NDArray[np.float64]:
    """Linear model ``f = sum_i c_i x_i`` with coefficients that may vary along an axis.

    Parameters
    ----------
    x : array_like, shape (n, d)
        Points in [-1, 1]^d.
    coefficients : array_like, shape (d,) or (d, k)
        ``c_i``, or ``c_i(t_j)`` for k output points.

    Returns
    -------
    ndarray, shape (n,) or (n, k)
    """
    c = np.asarray(coefficients, dtype=np.float64)
    x = _inputs(x, c.shape[0])
    return x @ c


def linear_generalized(
    coefficients: ArrayLike, coordinate: ArrayLike | None = None
) -> NDArray[np.float64]:
    """Generalized indices of :func:`linear` over all k points (first = total).

    Parameters
    ----------
    coefficients : array_like, shape (d, k)
        ``c_i(t_j)``.
    coordinate : array_like, shape (k,), optional
        ``t_j``; default unit spacing.

    Returns
    -------
    ndarray, shape (d,)
        ``GS_i = int c_i^2 / sum_j int c_j^2``, the integrals by the trapezoid rule (so
        the value is exact for the discretised definition of numerics §8.5). [-]
    """
    c2 = np.asarray(coefficients, dtype=np.float64) ** 2
    seg = c2[:, 1:] + c2[:, :-1]
    if coordinate is not None:
        seg = seg * np.diff(np.asarray(coordinate, dtype=np.float64))
    integral = seg.sum(axis=1)
    return integral / integral.sum()
