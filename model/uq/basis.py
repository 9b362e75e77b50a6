"""Orthonormal Legendre tensor basis with total-degree truncation.

The basis is orthonormal with respect to the uniform probability measure on the
hypercube [-1, 1]^d (density 2^-d). Physical inputs are mapped affinely onto it by
:func:`to_reference`. Orthonormality is the precondition of everything in
:mod:`model.uq.sensitivity`: there the mean is ``c_0`` and the variance is the sum of the
other squared coefficients.
"""

from __future__ import annotations

from collections.abc import Iterator
from math import comb

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "evaluate_basis",
    "legendre_table",
    "n_terms",
    "to_reference",
    "total_degree_indices",
]


def n_terms(dimension: int, degree: int) -> int:
    """Number of terms in a total-degree basis, ``C(d + p, p)``.

    Parameters
    ----------
    dimension : int
        Number of inputs d (>= 1).
    degree : int
        Total degree p (>= 0).

    Returns
    -------
    int
        Number of multi-indices with ``|alpha| <= p``.

    Examples
    --------
    >>> [n_terms(8, p) for p in (2, 3, 4)]
    [45, 165, 495]
    """
    _check_dimension_degree(dimension, degree)
    return comb(dimension + degree, degree)


def _check_dimension_degree(dimension: int, degree: int) -> None:
    if int(dimension) != dimension or dimension < 1:
        raise ValueError(f"dimension must be a positive integer, got {dimension!r}")
    if int(degree) != degree or degree < 0:
        raise ValueError(f"degree must be a non-negative integer, got {degree!r}")


def _compositions(total: int, parts: int) -> Iterator[tuple[int, ...]]:
    """Weak compositions of ``total`` into ``parts`` parts, first part descending."""
    if parts == 1:
        yield (total,)
        return
    for first in range(total, -1, -1):
        for rest in _compositions(total - first, parts - 1):
            yield (first, *rest)


def total_degree_indices(dimension: int, degree: int) -> NDArray[np.int64]:
    """Multi-indices of the total-degree set ``{alpha : |alpha| <= p}``, graded order.

    Parameters
    ----------
    dimension : int
        Number of inputs d.
    degree : int
        Total degree p.

    Returns
    -------
    ndarray of int64, shape (P, d)
        ``P = C(d + p, p)`` rows. Rows are sorted by total degree; within one degree they
        are in descending lexicographic order (graded lexicographic order), so row 0 is
        the constant term and rows 1..d are the linear terms of inputs 1..d.

    Examples
    --------
    >>> total_degree_indices(2, 2).tolist()
    [[0, 0], [1, 0], [0, 1], [2, 0], [1, 1], [0, 2]]
    """
    _check_dimension_degree(dimension, degree)
    rows = [c for k in range(degree + 1) for c in _compositions(k, dimension)]
    return np.array(rows, dtype=np.int64).reshape(len(rows), dimension)


def to_reference(
    x: ArrayLike, lower: ArrayLike, upper: ArrayLike
) -> NDArray[np.float64]:
    """Map physical inputs affinely from [lower, upper] onto [-1, 1].

    Parameters
    ----------
    x : array_like, shape (..., d)
        Inputs. [physical units of each input]
    lower, upper : array_like, shape (d,)
        Bounds of the uniform priors. [physical units]

    Returns
    -------
    ndarray, shape (..., d)
        ``u = 2 (x - lower) / (upper - lower) - 1``. [-]
    """
    x = np.asarray(x, dtype=np.float64)
    lower = np.asarray(lower, dtype=np.float64)
    upper = np.asarray(upper, dtype=np.float64)
    return (2.0 * (x - lower)) / (upper - lower) - 1.0


def legendre_table(u: ArrayLike, degree: int) -> NDArray[np.float64]:
    """Orthonormal Legendre polynomials of degrees 0..p at every point.

    Parameters
    ----------
    u : array_like, any shape S
        Points in the reference interval [-1, 1] (values outside are extrapolated). [-]
    degree : int
        Highest degree p.

    Returns
    -------
    ndarray, shape S + (p + 1,)
        ``psi_n(u) = sqrt(2 n + 1) P_n(u)``, where ``P_n`` is the classical Legendre
        polynomial. ``E[psi_m psi_n] = delta_mn`` for u ~ U(-1, 1).

    Notes
    -----
    Bonnet's three-term recurrence ``(n + 1) P_{n+1} = (2 n + 1) u P_n - n P_{n-1}``,
    vectorised over the points; it is stable on [-1, 1].

    Examples
    --------
    >>> np.round(legendre_table([0.5], 2), 6).tolist()
    [[1.0, 0.866025, -0.279508]]
    """
    if int(degree) != degree or degree < 0:
        raise ValueError(f"degree must be a non-negative integer, got {degree!r}")
    u = np.asarray(u, dtype=np.float64)
    table = np.empty((*u.shape, degree + 1), dtype=np.float64)
    table[..., 0] = 1.0
    if degree >= 1:
        table[..., 1] = u
    for n in range(1, degree):
        table[..., n + 1] = ((2 * n + 1) * u * table[..., n] - n * table[..., n - 1]) / (n + 1)
    table *= np.sqrt(2.0 * np.arange(degree + 1) + 1.0)
    return table


def evaluate_basis(u: ArrayLike, multi_indices: ArrayLike) -> NDArray[np.float64]:
    """Evaluate the tensor-product basis at reference points (the design matrix).

    Parameters
    ----------
    u : array_like, shape (k, d)
        Points in [-1, 1]^d. [-]
    multi_indices : array_like of int, shape (P, d)
        One multi-index per basis function.

    Returns
    -------
    ndarray, shape (k, P)
        ``Psi[j, a] = prod_i psi_{alpha_ai}(u_ji)``, C-contiguous.

    Examples
    --------
    >>> alpha = total_degree_indices(2, 1)
    >>> np.round(evaluate_basis([[0.5, -1.0]], alpha), 6).tolist()
    [[1.0, 0.866025, -1.732051]]
    """
    u = np.asarray(u, dtype=np.float64)
    alpha = np.asarray(multi_indices)
    if u.ndim != 2 or alpha.ndim != 2 or u.shape[1] != alpha.shape[1]:
        raise ValueError(
            f"need u of shape (k, d) and multi-indices of shape (P, d), got {u.shape} and "
            f"{alpha.shape}"
        )
    degree = int(alpha.max(initial=0))
    table = legendre_table(u, degree)  # (k, d, p + 1)
    psi = np.ones((u.shape[0], alpha.shape[0]), dtype=np.float64)
    for i in range(u.shape[1]):
        column = alpha[:, i]
        if column.any():  # psi_0 = 1: dimensions a term does not use cost nothing
            psi *= table[:, i, column]
    return psi
