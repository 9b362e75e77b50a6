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
