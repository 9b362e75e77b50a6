"""Transformed inputs with a polynomial basis that stays orthonormal under the prior.

A PCE may be built in a transformed input ``s = phi(x)`` (for example ``log r_min``, in which
the model's outputs are far closer to polynomial than in ``r_min``) without giving up the
exact statistics of :mod:`model.uq.sensitivity`: the prior of ``x`` stays uniform on
``[lower, upper]``, and the univariate polynomials in ``s`` are made orthonormal under the
*pushforward* of that prior through ``phi``. The tensor basis is then orthonormal under the
prior of the inputs, so the mean is the constant coefficient, the variance the sum of the other
squared coefficients, and every (generalized) Sobol' index follows from the coefficients as
for the Legendre basis (which is the ``'linear'`` map's basis exactly).

The polynomials come from their three-term recurrence
``sqrt(b_{n+1}) p_{n+1}(s) = (s - a_n) p_n(s) - sqrt(b_n) p_{n-1}(s)``, whose coefficients are
computed by the discretised Stieltjes procedure on a Gauss-Legendre rule of
:data:`QUADRATURE_NODES` nodes in ``x`` (W. Gautschi, *Orthogonal Polynomials: Computation and
Approximation*, Oxford 2004, section 2.2.3). The maps used here are analytic on the prior's
interval, so the rule integrates ``p_m(phi(x)) p_n(phi(x))`` to round-off for the degrees of a
surrogate (tested).

Typical use::

    basis = TensorBasis.from_maps({"K_A": "linear", ..., "r_min": "log"}, bounds, alpha)
    psi = basis.evaluate(x)          # (k, P) design matrix at physical points x (k, d)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "MAPS",
    "QUADRATURE_NODES",
    "Marginal",
    "TensorBasis",
    "hyperbolic_indices",
]

#: Input maps: name -> (forward map, which needs positive inputs).
MAPS: dict[str, bool] = {"linear": False, "log": True, "reciprocal": True}

#: Gauss-Legendre nodes of the rule behind the recurrence coefficients.
QUADRATURE_NODES = 200


def _forward(kind: str, x: NDArray[np.float64]) -> NDArray[np.float64]:
    if kind == "linear":
        return x
    if kind == "log":
        return np.log(x)
    if kind == "reciprocal":
        return 1.0 / x
    raise ValueError(f"unknown input map {kind!r}; choose from {', '.join(MAPS)}")


@dataclass(frozen=True)
class Marginal:
    """One input: uniform prior on ``[lower, upper]``, map ``kind``, orthonormal polynomials.

    The mapped variable is scaled affinely onto ``[-1, 1]`` (``s``) before the recurrence, so
    the polynomials are well conditioned whatever the input's units.
    """

    kind: str
    lower: float
    upper: float
    degree: int
    #: recurrence coefficients a_0..a_p, b_0..b_p (b_0 = 1, the measure's mass)
    a: NDArray[np.float64]
    b: NDArray[np.float64]
    #: affine scaling of the mapped variable: s = (phi(x) - centre) / half
    centre: float
    half: float

    @classmethod
    def build(cls, kind: str, lower: float, upper: float, degree: int) -> Marginal:
        """Recurrence coefficients of the orthonormal polynomials up to ``degree``."""
        if kind not in MAPS:
            raise ValueError(f"unknown input map {kind!r}; choose from {', '.join(MAPS)}")
        if not lower < upper:
            raise ValueError(f"empty prior interval [{lower}, {upper}]")
        if MAPS[kind] and lower <= 0:
            raise ValueError(f"the {kind} map needs a positive prior, got [{lower}, {upper}]")
        lo, hi = sorted((float(_forward(kind, np.array(lower))),
                         float(_forward(kind, np.array(upper)))))
        centre, half = 0.5 * (hi + lo), 0.5 * (hi - lo)
        if kind == "linear":  # Legendre, in closed form
            n = np.arange(degree + 1, dtype=np.float64)
            a = np.zeros(degree + 1)
            b = np.where(n == 0, 1.0, n * n / (4.0 * n * n - 1.0))
            return cls(kind, float(lower), float(upper), int(degree), a, b, centre, half)
        t, w = np.polynomial.legendre.leggauss(QUADRATURE_NODES)
        x = lower + (upper - lower) * 0.5 * (t + 1.0)
        s = (_forward(kind, x) - centre) / half
        w = 0.5 * w  # probability weights of U[lower, upper]
        a = np.zeros(degree + 1)
        b = np.zeros(degree + 1)
        b[0] = 1.0
        p_prev = np.zeros_like(s)
        p = np.ones_like(s)  # orthonormal p_0
        for n in range(degree + 1):
            a[n] = float(np.sum(w * s * p * p))
            if n == degree:
                break
            q = (s - a[n]) * p - np.sqrt(b[n]) * p_prev if n else (s - a[n]) * p
            b[n + 1] = float(np.sum(w * q * q))
            p_prev, p = p, q / np.sqrt(b[n + 1])
        return cls(kind, float(lower), float(upper), int(degree), a, b, centre, half)

    def reference(self, x: ArrayLike) -> NDArray[np.float64]:
        """The scaled mapped variable ``s`` in [-1, 1] (for x in the prior). [-]"""
        return (_forward(self.kind, np.asarray(x, dtype=np.float64)) - self.centre) / self.half

    def table(self, x: ArrayLike, degree: int | None = None) -> NDArray[np.float64]:
        """Orthonormal polynomials of degrees 0..p at ``x``: shape ``x.shape + (p + 1,)``."""
        p = self.degree if degree is None else int(degree)
        if p > self.degree:
            raise ValueError(f"degree {p} > the {self.degree} this marginal was built for")
        s = self.reference(x)
        out = np.empty((*s.shape, p + 1))
        out[..., 0] = 1.0
        if p >= 1:
            out[..., 1] = (s - self.a[0]) / np.sqrt(self.b[1])
        for n in range(1, p):
            out[..., n + 1] = ((s - self.a[n]) * out[..., n]
                               - np.sqrt(self.b[n]) * out[..., n - 1]) / np.sqrt(self.b[n + 1])
        return out


def hyperbolic_indices(dimension: int, degree: int, q: float = 1.0) -> NDArray[np.int64]:
    """Multi-indices with ``(sum_i alpha_i^q)^(1/q) <= degree``, sorted by that norm.

    ``q = 1`` is the total-degree set; ``q < 1`` drops high-order interactions first
    (Blatman & Sudret 2011, hyperbolic truncation). Sets of one ``q`` are nested in
    ``degree``, and the order (q-norm, then total degree, then graded lexicographic) makes
    each set a prefix of the next.

    Examples
    --------
    >>> len(hyperbolic_indices(8, 4)), len(hyperbolic_indices(8, 4, 0.75))
    (495, 117)
    """
    from .basis import total_degree_indices

    if not 0 < q <= 1:
        raise ValueError(f"q-norm {q} must be in (0, 1]")
    alpha = total_degree_indices(dimension, degree)
    norm = np.sum(alpha.astype(np.float64) ** q, axis=1) ** (1.0 / q)
    keep = norm <= degree + 1e-9
    alpha, norm = alpha[keep], norm[keep]
    order = np.lexsort((np.arange(len(alpha)), alpha.sum(axis=1), np.round(norm, 9)))
    return alpha[order]


class TensorBasis:
    """Tensor products of :class:`Marginal` polynomials on a multi-index set.

    Parameters
    ----------
    marginals : sequence of Marginal
        One per input, in the column order of the points.
    multi_indices : array_like of int, (P, d)
    """

    def __init__(self, marginals: Sequence[Marginal], multi_indices: ArrayLike):
        self.marginals = tuple(marginals)
        self.multi_indices = np.asarray(multi_indices, dtype=np.int64)
        if self.multi_indices.ndim != 2 or self.multi_indices.shape[1] != len(self.marginals):
            raise ValueError(f"multi-indices of shape {self.multi_indices.shape} do not match "
                             f"{len(self.marginals)} inputs")
        self._degrees = self.multi_indices.max(axis=0, initial=0)
        # the recurrences' coefficients, padded to the largest degree (one-point evaluation)
        top = int(self._degrees.max(initial=0))
        self._a = np.zeros((len(self.marginals), top + 1))
        self._sqrt_b = np.ones((len(self.marginals), top + 2))
        self._one_point = all(int(p) <= m.degree for p, m in zip(self._degrees,
                                                                    self.marginals, strict=True))
        for i, m in enumerate(self.marginals):
            p = min(int(self._degrees[i]), m.degree)
            self._a[i, :p + 1] = m.a[:p + 1]
            self._sqrt_b[i, :p + 1] = np.sqrt(m.b[:p + 1])

    @classmethod
    def from_maps(cls, maps: Mapping[str, str], bounds: Mapping[str, Sequence[float]],
                  multi_indices: ArrayLike) -> TensorBasis:
        """Basis of the inputs ``bounds`` (in order), each with ``maps.get(name, 'linear')``."""
        alpha = np.asarray(multi_indices, dtype=np.int64)
        top = alpha.max(axis=0, initial=0)
        unknown = sorted(set(maps) - set(bounds))
        if unknown:
            raise ValueError(f"input maps name unknown inputs: {', '.join(unknown)}")
        marginals = [Marginal.build(maps.get(name, "linear"), float(lo), float(hi), int(p))
                     for (name, (lo, hi)), p in zip(bounds.items(), top, strict=True)]
        return cls(marginals, alpha)

    @property
    def maps(self) -> tuple[str, ...]:
        return tuple(m.kind for m in self.marginals)

    def evaluate(self, x: ArrayLike) -> NDArray[np.float64]:
        """Design matrix ``Psi[j, a] = prod_i p_{alpha_ai}(x_ji)`` at physical points (k, d)."""
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        if x.shape[0] == 1 and x.shape[1] == len(self.marginals) and self._one_point:
            # one point (a prediction): the tables and products in one compiled pass, the
            # same arithmetic in the same order as below
            s = np.array([float(m.reference(x[0, i])) for i, m in enumerate(self.marginals)])
            psi = np.empty((1, self.multi_indices.shape[0]))
            _one_point(s, self._a, self._sqrt_b, self._degrees, self.multi_indices, psi[0])
            return psi
        psi = np.ones((x.shape[0], self.multi_indices.shape[0]))
        for i, marginal in enumerate(self.marginals):
            column = self.multi_indices[:, i]
            if self._degrees[i]:
                psi *= marginal.table(x[:, i], int(self._degrees[i]))[:, column]
        return psi


@njit(cache=True, error_model="numpy")
def _one_point(s, a, sqrt_b, degrees, alpha, out):
    """``TensorBasis.evaluate`` at one point: ``s`` (d,) the scaled mapped inputs, the
    recurrences ``p_{n+1} = ((s - a_n) p_n - sqrt(b_n) p_{n-1}) / sqrt(b_{n+1})`` of
    :meth:`Marginal.table`, then each term's product over the inputs with a degree, in input
    order (as evaluate's ``psi *=`` loop)."""
    d = s.size
    top = a.shape[1] - 1
    table = np.empty((d, top + 1))
    for i in range(d):
        p = degrees[i]
        table[i, 0] = 1.0
        if p >= 1:
            table[i, 1] = (s[i] - a[i, 0]) / sqrt_b[i, 1]
        for n in range(1, p):
            table[i, n + 1] = ((s[i] - a[i, n]) * table[i, n]
                               - sqrt_b[i, n] * table[i, n - 1]) / sqrt_b[i, n + 1]
    for t in range(alpha.shape[0]):
        v = 1.0
        for i in range(d):
            if degrees[i]:
                v *= table[i, alpha[t, i]]
        out[t] = v
