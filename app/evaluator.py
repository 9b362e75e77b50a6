"""Surrogate evaluation for the dashboard's slider moves.

:class:`FastPredictor` is the dashboard's view of a surrogate: all output groups at one
point, as plain arrays, without the input checks of :meth:`Surrogate.predict` (the sliders
keep the point inside the bounds). A single point goes through
:meth:`model.uq.surrogate.Surrogate.predict`'s single-point path: the POD-compressed
coefficients and modes applied by numpy's own single-threaded ``einsum`` loop, a few million
multiply-adds (about 2-4 ms for the degree-4 surrogates), so a slider move does not wait on
BLAS threads competing with other sessions or a running solve.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

__all__ = ["FastPredictor"]


class FastPredictor:
    """Evaluate every output group of a surrogate at one point.

    Parameters
    ----------
    surrogate : Surrogate
        A loaded surrogate (:func:`model.uq.surrogate.load_surrogate`).
    """

    def __init__(self, surrogate):
        self.surrogate = surrogate
        self.names = tuple(surrogate.names)

    @property
    def has_error(self) -> bool:
        """Whether the surrogate gives its own 90 % error band."""
        return bool(getattr(self.surrogate, "has_error_model", False))

    def predict(self, point: Mapping[str, float]) -> dict[str, np.ndarray]:
        """All outputs at ``point``: group -> array of the group's shape. [group units]"""
        x = np.array([float(point[k]) for k in self.names])
        return dict(self.surrogate.predict(x, check=False))

    def predict_with_error(self, point: Mapping[str, float]
                           ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray] | None]:
        """Outputs and the half-widths of their 90 % error band (None without an error
        model). [group units]"""
        x = np.array([float(point[k]) for k in self.names])
        pred = self.surrogate.predict(x, check=False, error=self.has_error)
        return dict(pred), (dict(pred.error) if pred.error is not None else None)


#: Groups whose every value is positive (pressures above zero, time-mean flows, WSS and
#: stretch of the tree profiles, cyclic stretch): their prior bands are clipped at zero,
#: because a polynomial surrogate sampled over the whole prior can dip below it at its edges.
POSITIVE_GROUPS = frozenset({"pressure", "cs", "distal_pressure", "distal_flow", "distal_wss",
                             "distal_cs"})

#: Groups drawn with prior bands in the dashboard.
BAND_GROUPS = ("pressure", "flow", "wss", "distal_pressure", "distal_flow", "distal_wss",
               "distal_cs")


def prior_bands(surrogate, groups=BAND_GROUPS, n: int = 1024, seed: int = 20261215,
                quantiles: tuple[float, float] = (0.05, 0.95)
                ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """5-95 % prior quantiles of outputs, by sampling the surrogate over its whole prior.

    Parameters
    ----------
    surrogate : Surrogate
        Its inputs are sampled uniformly over ``surrogate.bounds`` (the priors).
    groups : sequence of str
        Output groups to summarise.
    n : int
        Scrambled-Sobol' sample points (1024: the 5 % quantile from about 51 points below
        it, good to a few per cent of the band's width).
    seed : int
        Seed of the scrambling (fixed: the same bands every time).
    quantiles : (float, float)
        Lower and upper quantile.

    Returns
    -------
    dict group -> (lower, upper)
        Arrays of the group's shape [group unit]; for :data:`POSITIVE_GROUPS` at least 0.
        Unlike mean +/- 1 sd, quantile bands follow a skewed distribution and never leave
        the range of the outputs.
    """
    from scipy.stats import qmc

    lower = np.array([surrogate.bounds[k][0] for k in surrogate.names])
    upper = np.array([surrogate.bounds[k][1] for k in surrogate.names])
    u = qmc.Sobol(len(lower), scramble=True, seed=seed).random(n)
    x = lower + u * (upper - lower)
    out = {}
    for group in groups:
        y = np.asarray(surrogate.predict(x, check=False, groups=[group])[group],
                       dtype=np.float32)
        lo, hi = np.quantile(y, quantiles, axis=0)
        if group in POSITIVE_GROUPS:
            lo, hi = np.maximum(lo, 0.0), np.maximum(hi, 0.0)
        out[group] = (lo.astype(np.float64), hi.astype(np.float64))
    return out
