"""Sobol' indices from the coefficients of an orthonormal polynomial chaos expansion.

Precondition: the basis is **orthonormal** under the input distribution (for example the
Legendre basis of :mod:`model.uq.basis` on uniform inputs). Then the partial variance of a
set of terms is the sum of their squared coefficients (Sudret 2008); with a merely
orthogonal basis every ``c_alpha^2`` would have to be weighted by the norm ``E[Psi_alpha^2]``
(paper eq. 28-29), which these functions do not do.

All outputs are handled at once: the partial variances of ``m`` outputs are one product of
a small ``(2 d + 1, P)`` 0/1 mask matrix with the squared coefficients ``(P, m)``.

References
----------
B. Sudret, "Global sensitivity analysis using polynomial chaos expansions", Reliability
Engineering & System Safety 93 (2008) 964-979. https://doi.org/10.1016/j.ress.2007.04.002

F. Gamboa, A. Janon, T. Klein, A. Lagnoux, "Sensitivity analysis for multidimensional and
functional outputs", Electronic Journal of Statistics 8 (2014) 575-603.
https://doi.org/10.1214/14-EJS895
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "ZERO_VARIANCE_RTOL",
    "GeneralizedIndices",
    "PartialVariances",
    "generalized_indices",
    "partial_variances",
    "sobol_indices",
    "sobol_masks",
    "zero_variance",
]

#: An output counts as constant (its Sobol' indices are NaN) when its standard deviation is
#: at most this fraction of its mean's magnitude. A least-squares fit of exactly constant
#: data leaves coefficients of order ``cond(Psi) * eps * |mean|`` (about 1e-14 relative for
#: the designs used here), whose "indices" would be round-off noise.
ZERO_VARIANCE_RTOL = 1e-10

#: Columns of the coefficient matrix squared per block in :func:`partial_variances`
#: (bounds the temporary to ``P * 4096`` doubles, 16 MB for P = 495).
_CHUNK_COLUMNS = 4096


@dataclass(frozen=True, slots=True)
class PartialVariances:
    """Partial variances of many outputs.

    Attributes
    ----------
    first : ndarray, shape (d, m)
        ``D_i``: variance of the terms that depend on input i only. [output unit^2]
    total : ndarray, shape (d, m)
        ``D_Ti``: variance of all terms that depend on input i. [output unit^2]
    variance : ndarray, shape (m,)
        Total variance ``D = sum_{alpha != 0} c_alpha^2``. [output unit^2]
    """

    first: NDArray[np.float64]
    total: NDArray[np.float64]
    variance: NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class GeneralizedIndices:
    """Generalized (variance-weighted, integrated) first and total Sobol' indices.

    Attributes
    ----------
    first, total : ndarray
        Shape ``(d, ...)`` for the value at the last index, or ``(d, ..., n - 1)`` for the
        cumulative curve, whose entry ``k`` integrates over indices ``0..k + 1`` (upper
        limit J = k + 2 in the 1-based notation of numerics §8.5). NaN where the integrated
        variance is zero. [-]
    """

    first: NDArray[np.float64]
    total: NDArray[np.float64]


def sobol_masks(multi_indices: ArrayLike) -> NDArray[np.float64]:
    """0/1 selection matrix of the first-order, total and variance term sets.

    Parameters
    ----------
    multi_indices : array_like of int, shape (P, d)
        Multi-indices of the basis.

    Returns
    -------
    ndarray, shape (2 d + 1, P)
        Rows ``0..d-1``: terms with ``alpha_i > 0`` and ``alpha_j = 0`` for ``j != i``
        (the set A_i of paper eq. 29). Rows ``d..2d-1``: terms with ``alpha_i > 0``
        (A_Ti). Last row: every non-constant term.

    Examples
    --------
    >>> sobol_masks([[0, 0], [1, 0], [0, 1], [1, 1]]).astype(int).tolist()
    [[0, 1, 0, 0], [0, 0, 1, 0], [0, 1, 0, 1], [0, 0, 1, 1], [0, 1, 1, 1]]
    """
    alpha = np.asarray(multi_indices)
    if alpha.ndim != 2:
        raise ValueError(f"multi-indices must have shape (P, d), got {alpha.shape}")
    uses = alpha > 0  # (P, d)
    only = uses & (uses.sum(axis=1) == 1)[:, None]
    return np.vstack([only.T, uses.T, uses.any(axis=1)[None, :]]).astype(np.float64)


def partial_variances(coefficients: ArrayLike, multi_indices: ArrayLike) -> PartialVariances:
    """First-order, total and full variances of every output from its coefficients.

    Parameters
    ----------
    coefficients : array_like, shape (P, m) or (P,)
        Coefficients in an orthonormal basis, one column per output. [output unit]
    multi_indices : array_like of int, shape (P, d)
        Multi-index of each row of ``coefficients``.

    Returns
    -------
    PartialVariances

    Notes
    -----
    ``[D_1..D_d, D_T1..D_Td, D] = M @ (c * c)`` with the mask ``M`` of :func:`sobol_masks`:
    one matrix product per block of columns.
    """
    c = np.asarray(coefficients, dtype=np.float64)
    if c.ndim == 1:
        c = c[:, None]
    masks = sobol_masks(multi_indices)
    d = (masks.shape[0] - 1) // 2
    if c.ndim != 2 or c.shape[0] != masks.shape[1]:
        raise ValueError(
            f"coefficients of shape {c.shape} do not match {masks.shape[1]} multi-indices"
        )
    m = c.shape[1]
    out = np.empty((masks.shape[0], m), dtype=np.float64)
    width = min(m, _CHUNK_COLUMNS)
    squares = np.empty((c.shape[0], width), dtype=np.float64)
    for start in range(0, m, width):
        stop = min(start + width, m)
        block = squares[:, : stop - start]
        np.square(c[:, start:stop], out=block)
        np.matmul(masks, block, out=out[:, start:stop])
    return PartialVariances(first=out[:d], total=out[d : 2 * d], variance=out[2 * d])


def zero_variance(
    mean: ArrayLike, variance: ArrayLike, rtol: float = ZERO_VARIANCE_RTOL
) -> NDArray[np.bool_]:
    """Which outputs are constant to round-off.

    Parameters
    ----------
    mean, variance : array_like, same shape
        Mean [output unit] and variance [output unit^2] of each output.
    rtol : float
        Relative threshold on the standard deviation (see ``ZERO_VARIANCE_RTOL``).

    Returns
    -------
    ndarray of bool
        True where ``sqrt(variance) <= rtol * |mean|`` (this includes ``variance == 0``
        at zero mean).
    """
    mean = np.asarray(mean, dtype=np.float64)
    variance = np.asarray(variance, dtype=np.float64)
    return np.sqrt(np.maximum(variance, 0.0)) <= rtol * np.abs(mean)


def sobol_indices(
    partial: ArrayLike, variance: ArrayLike, constant: ArrayLike | None = None
) -> NDArray[np.float64]:
    """Divide partial variances by the total variance, NaN for constant outputs.

    Parameters
    ----------
    partial : array_like, shape (d, m)
        Partial variances (``PartialVariances.first`` or ``.total``). [output unit^2]
    variance : array_like, shape (m,)
        Total variances. [output unit^2]
    constant : array_like of bool, shape (m,), optional
        Outputs to treat as having zero variance (see :func:`zero_variance`); outputs with
        ``variance <= 0`` always are.

    Returns
    -------
    ndarray, shape (d, m)
        Sobol' indices; NaN (with no warning) for constant outputs. [-]
    """
    partial = np.asarray(partial, dtype=np.float64)
    variance = np.asarray(variance, dtype=np.float64)
    valid = variance > 0
    if constant is not None:
        valid &= ~np.asarray(constant, dtype=bool)
    out = np.full(np.broadcast_shapes(partial.shape, variance.shape), np.nan)
    np.divide(partial, variance, out=out, where=np.broadcast_to(valid, out.shape))
    return out


def _integrate(
    f: NDArray[np.float64], dx: NDArray[np.float64] | None, cumulative: bool
) -> NDArray[np.float64]:
    """Twice the trapezoid rule along the last axis (the factor 1/2 cancels in ratios).

    ``cumulative`` gives the integrals up to indices 1..n-1.
    """
    segments = f[..., 1:] + f[..., :-1]
    if dx is not None:
        segments = segments * dx
    return np.cumsum(segments, axis=-1) if cumulative else segments.sum(axis=-1)


def generalized_indices(
    partial_first: ArrayLike,
    partial_total: ArrayLike,
    variance: ArrayLike,
    *,
    axis: int = -1,
    coordinate: ArrayLike | None = None,
    cumulative: bool = False,
) -> GeneralizedIndices:
    """Generalized Sobol' indices over an ordered output axis (paper eq. 30).

    Parameters
    ----------
    partial_first, partial_total : array_like, shape (d,) + S
        Partial variances ``D_i`` and ``D_Ti`` at every output point. [output unit^2]
    variance : array_like, shape S
        Total variance at every output point. [output unit^2] Points that should count as
        zero variance must already be zero here and in the partial variances.
    axis : int
        Axis of ``S`` (not counting the leading parameter axis) to integrate over, with
        n >= 2 points.
    coordinate : array_like, shape (n,), optional
        Coordinate of the points along ``axis`` (for example time [s]); default unit
        spacing, which is what the reference does (the spacing cancels when uniform).
    cumulative : bool
        Return the whole curve for upper limits J = 2..n instead of the value at J = n.

    Returns
    -------
    GeneralizedIndices
        ``first`` and ``total`` of shape ``(d,) + S`` without ``axis`` (moved to the end,
        of length n - 1, when ``cumulative``). NaN, with no warning, where the integrated
        variance is zero.

    Notes
    -----
    ``GS_i(J) = trapz_{j<=J}(D_i,j) / trapz_{j<=J}(D_j)`` with ``D_i,j = Var_j S_i,j``
    (numerics §8.5); likewise ``GS_Ti`` with ``D_Ti,j``. Because partial variances are used
    directly, points with zero variance simply contribute nothing.

    Examples
    --------
    Input 1 explains all of the variance at the first point and none at the second, where
    the variance is three times larger; pointwise ``S_1 = (1, 0)``, generalized 0.25:

    >>> d1 = np.array([[1.0, 0.0]]); var = np.array([1.0, 3.0])
    >>> float(generalized_indices(d1, d1, var).first[0])
    0.25
    """
    first = np.asarray(partial_first, dtype=np.float64)
    total = np.asarray(partial_total, dtype=np.float64)
    var = np.asarray(variance, dtype=np.float64)
    if first.shape != total.shape or first.shape[1:] != var.shape:
        raise ValueError(
            f"partial variances {first.shape}, {total.shape} do not match variance "
            f"{var.shape} (expected (d,) + variance.shape)"
        )
    if var.ndim == 0:
        raise ValueError("generalized indices need at least one output axis")
    ax = axis if axis >= 0 else var.ndim + axis
    if not 0 <= ax < var.ndim:
        raise ValueError(f"axis {axis} is out of range for outputs of shape {var.shape}")
    n = var.shape[ax]
    if n < 2:
        raise ValueError(f"generalized indices need at least 2 points along the axis, got {n}")
    dx = None
    if coordinate is not None:
        x = np.asarray(coordinate, dtype=np.float64)
        if x.shape != (n,):
            raise ValueError(f"coordinate must have shape ({n},), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError("coordinate contains non-finite values")
        dx = np.diff(x)
        if not (np.all(dx > 0) or np.all(dx < 0)):
            raise ValueError("coordinate must be strictly monotonic")
    first = np.moveaxis(first, ax + 1, -1)
    total = np.moveaxis(total, ax + 1, -1)
    var = np.moveaxis(var, ax, -1)
    den = _integrate(var, dx, cumulative)
    valid = den != 0
    results = []
    for part in (first, total):
        num = _integrate(part, dx, cumulative)
        out = np.full(num.shape, np.nan)
        np.divide(num, den, out=out, where=np.broadcast_to(valid, num.shape))
        results.append(out)
    return GeneralizedIndices(first=results[0], total=results[1])
