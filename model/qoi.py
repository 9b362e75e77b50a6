"""Proximal quantities of interest: wall shear stress, cyclic stretch, QoI time grid.

Pure array functions (numerics §7.1-7.2). Time is always the **last** axis; any leading axes
(draws, locations, vessels) broadcast. Inputs are in the internal CGS units: flow in mL/s
(= cm^3/s), area in cm^2, viscosity in g/(cm s).

Venous flows come out of the solver negative, because each vein's x axis runs from the left
atrium towards its structured tree (numerics §3.4, Q5). The post-processing negates them first;
:func:`physiological_flow` does that.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .units import PERIOD_S, SAMPLES_PER_PERIOD

#: Keep every 4th of the 512 output samples for the time-series QoIs (numerics §7.1, Q25).
QOI_SUBSAMPLE_STEP: int = 4

#: Number of QoI time points: 512 / 4. (Older reference scripts used 64, Q25.)
QOI_TIME_POINTS: int = SAMPLES_PER_PERIOD // QOI_SUBSAMPLE_STEP


def physiological_flow(q_ml_s: ArrayLike, is_vein: ArrayLike) -> NDArray[np.float64]:
    """Flip the sign of venous flows so that flow towards the heart is positive.

    Parameters
    ----------
    q_ml_s : array_like, (..., V, T)
        Flow as written by the solver, vessels on the second-to-last axis, time last. [mL/s]
    is_vein : array_like of bool, (V,)
        True for the veins (``Network.is_vein``).

    Returns
    -------
    ndarray, (..., V, T)
        Flow with the veins negated (numerics Q5). [mL/s]

    Examples
    --------
    >>> physiological_flow([[1.0, 2.0], [-3.0, -4.0]], [False, True]).tolist()
    [[1.0, 2.0], [3.0, 4.0]]
    """
    q = np.asarray(q_ml_s, dtype=float)
    sign = np.where(np.asarray(is_vein, dtype=bool), -1.0, 1.0)
    return q * sign[:, np.newaxis]


def wall_shear_stress(
    q_ml_s: ArrayLike, area_cm2: ArrayLike, mu: float = 0.032, gamma: float = 9.0
) -> NDArray[np.float64]:
    r"""Proximal wall shear stress of the power-law velocity profile (paper eq. 31).

    Parameters
    ----------
    q_ml_s : array_like
        Volumetric flow (venous sign already flipped, numerics Q5). [mL/s]
    area_cm2 : array_like
        Lumen area, broadcastable against ``q_ml_s``. [cm^2]
    mu : float
        Blood dynamic viscosity. [g/(cm s)]
    gamma : float
        Exponent of the axial velocity profile; 9 is the blunt profile of the solver, 2 the
        Poiseuille parabola. [-]

    Returns
    -------
    ndarray
        Wall shear stress, signed like the flow. [dyn/cm^2]

    Notes
    -----
    With the profile ``u(r) = U (gamma+2)/gamma (1 - (r/R)^gamma)`` and mean velocity
    ``U = Q/A``, the wall shear stress is

    .. math:: \tau_w = -\mu \, \partial u/\partial r |_{r=R} = \mu (\gamma + 2) U / R,

    evaluated with the *dynamic* radius ``R = sqrt(A/pi)`` at each time (numerics §7.2). For
    ``gamma = 2`` it reduces to Poiseuille's ``4 mu Q / (pi R^3)``.

    References
    ----------
    M. J. Colebank and N. C. Chesler, "Efficient uncertainty quantification in a multiscale
    model of pulmonary arterial and venous hemodynamics", eq. (31).

    Examples
    --------
    >>> round(float(wall_shear_stress(10.0, np.pi * 0.5**2, gamma=2.0)), 4)  # 4 mu Q/(pi R^3)
    3.2595
    """
    q = np.asarray(q_ml_s, dtype=float)
    A = np.asarray(area_cm2, dtype=float)
    U = q / A
    r = np.sqrt(A / np.pi)
    return mu * (gamma + 2.0) * U / r


def cyclic_stretch(area_cm2: ArrayLike, axis: int = -1) -> NDArray[np.float64]:
    """Cyclic stretch ``(max r - min r)/min r`` over one period, as a fraction (eq. 33).

    Parameters
    ----------
    area_cm2 : array_like
        Lumen area time series. [cm^2]
    axis : int
        Time axis.

    Returns
    -------
    ndarray
        Cyclic stretch of the radius ``r = sqrt(A/pi)``, the time axis reduced. [-]

    Notes
    -----
    The reference macro post-processing reports a fraction while its micro post-processing
    and the paper report percent (numerics Q21); use :func:`cyclic_stretch_percent` for the latter.

    Examples
    --------
    >>> r = np.array([1.0, 1.1, 1.2, 1.1])
    >>> round(float(cyclic_stretch(np.pi * r**2)), 12)
    0.2
    """
    r = np.sqrt(np.asarray(area_cm2, dtype=float) / np.pi)
    r_min = r.min(axis=axis)
    return (r.max(axis=axis) - r_min) / r_min


def cyclic_stretch_percent(area_cm2: ArrayLike, axis: int = -1) -> NDArray[np.float64]:
    """Cyclic stretch in percent: ``100 * cyclic_stretch(area_cm2, axis)``. [%]"""
    return 100.0 * cyclic_stretch(area_cm2, axis=axis)


def subsample(
    series: ArrayLike, step: int = QOI_SUBSAMPLE_STEP, axis: int = -1
) -> NDArray[np.float64]:
    """Every ``step``-th sample along ``axis``, starting with the first.

    With the 512 output samples of a period and ``step = 4`` this keeps the 0-based samples
    0, 4, ..., 508 (MATLAB 1, 5, ..., 509), i.e. 128 points (numerics §7.1).

    Parameters
    ----------
    series : array_like
        Time series, time on ``axis``.
    step : int
        Subsampling stride (4 for the 128-point QoIs, 8 for the older 64-point files, Q25).
    axis : int
        Time axis.

    Returns
    -------
    ndarray
        The subsampled series (a view when ``series`` is already a float array).

    Raises
    ------
    ValueError
        If ``step`` is not a positive integer.

    Examples
    --------
    >>> subsample(np.arange(512)).shape, subsample(np.arange(512))[[0, 1, -1]].tolist()
    ((128,), [0.0, 4.0, 508.0])
    """
    if int(step) != step or step < 1:
        raise ValueError(f"step = {step!r} must be a positive integer")
    x = np.asarray(series, dtype=float)
    index = [slice(None)] * x.ndim
    index[axis] = slice(None, None, int(step))
    return x[tuple(index)]


def qoi_times(n: int = QOI_TIME_POINTS, period_s: float = PERIOD_S) -> NDArray[np.float64]:
    """Time labels of the QoI series: ``linspace(0, period_s, n)``. [s]

    The reference post-processing ignores the solver's own time stamps (which start one output
    interval after the period start, numerics Q11) and labels the subsampled series with ``n``
    equally spaced points from 0 to the period *inclusive*. The implied spacing
    ``period_s/(n - 1)`` (0.85/127 s for 128 points) is 0.8 % larger than the true spacing
    ``4 * 0.85/512`` of the subsampled samples. Wave intensities, which divide by ``dt^2``,
    inherit that factor; it is kept for parity with the reference.

    Parameters
    ----------
    n : int
        Number of points.
    period_s : float
        Cardiac period. [s]

    Returns
    -------
    ndarray, (n,)
        Times. [s]

    Examples
    --------
    >>> t = qoi_times()
    >>> t.shape, float(t[-1]), bool(np.isclose(t[1] - t[0], 0.85 / 127))
    ((128,), 0.85, True)
    """
    return np.linspace(0.0, period_s, n)
