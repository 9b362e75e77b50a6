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

    def predict(self, point: Mapping[str, float]) -> dict[str, np.ndarray]:
        """All outputs at ``point``: group -> array of the group's shape. [group units]"""
        x = np.array([float(point[k]) for k in self.names])
        return dict(self.surrogate.predict(x, check=False))
