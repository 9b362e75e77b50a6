"""Least-squares polynomial chaos expansions of many outputs on one design.

One PCE per output component, all on the same total-degree Legendre basis and the same
training design (numerics §8.3). The design matrix is factorised once (thin QR) and applied to
every output with a single matrix product, so ten thousand outputs cost about as much as
one product of shape ``(P, n) x (n, m)``.

Typical use::

    pce = fit_pce(X, Y, model.params.bounds(), degree=4)
    pce.mean, pce.variance                    # (m,)
    pce.first_order(), pce.total_order()      # (d, m)
    pce.generalized("pressure", axis="time")  # paper eq. 30
    pce.loo_error().relative                  # (m,)
    pce.save("pce.npz"); load_pce("pce.npz")

References
----------
G. Blatman, B. Sudret, "Adaptive sparse polynomial chaos expansion based on least angle
regression", Journal of Computational Physics 230 (2011) 2345-2367 (leave-one-out error
from the hat matrix, eq. 38). https://doi.org/10.1016/j.jcp.2010.12.021
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from .. import io
from .basis import evaluate_basis, n_terms, to_reference, total_degree_indices
from .sensitivity import (
    GeneralizedIndices,
    PartialVariances,
    generalized_indices,
    partial_variances,
    sobol_indices,
    zero_variance,
)

__all__ = [
    "PCE",
    "DegreeSelection",
    "ErrorReport",
    "fit_pce",
    "load_pce",
    "select_degree",
]

#: Relative slack (of each input's range) allowed when checking inputs against the bounds,
#: so that values rounded onto a bound are not refused.
BOUNDS_RTOL = 1e-9

#: Leverages this close to 1 make the leave-one-out residual r / (1 - h) meaningless
#: (the design interpolates that sample); the LOO error is then reported as +inf.
_LEVERAGE_ONE_TOL = 1e-10

#: Output columns per block when residuals are formed (LOO, validation): bounds the
#: temporary to ``n * 4096`` doubles.
_CHUNK_COLUMNS = 4096

_FORMAT = "model.uq.PCE"
_FORMAT_VERSION = 1


@dataclass(frozen=True, slots=True)
class ErrorReport:
    """Accuracy of every output of a PCE.

    Attributes
    ----------
    mse : ndarray, shape (m,)
        Mean squared error ``(1/N) sum_i (Z_i - M(theta_i))^2`` (paper eq. 35; for the
        leave-one-out error ``M`` is the fit without sample i). [output unit^2]
    relative : ndarray, shape (m,)
        ``sum_i res_i^2 / sum_i (Z_i - mean(Z))^2``, i.e. the MSE divided by the
        (population) variance of the data; 1 - R^2. NaN where the data are constant to
        round-off. [-]
    """

    mse: NDArray[np.float64]
    relative: NDArray[np.float64]

    @property
    def r2(self) -> NDArray[np.float64]:
        """Coefficient of determination ``1 - relative``, shape (m,). [-]"""
        return 1.0 - self.relative


@dataclass(frozen=True, slots=True)
class DegreeSelection:
    """Result of :func:`select_degree`.

    Attributes
    ----------
    degree : int
        Degree with the smallest mean relative LOO error.
    pce : PCE
        The fit at that degree.
    loo : dict of int to float
        Mean over outputs of the relative LOO error for each degree tried (degrees with
        fewer samples than terms are left out). [-]
    """

    degree: int
    pce: PCE
    loo: dict[int, float]


@dataclass(frozen=True, slots=True)
class _Training:
    """What the LOO error needs from the fit (kept by reference, not copied)."""

    design: NDArray[np.float64]  # (n, P) basis at the training points
    leverage: NDArray[np.float64]  # (n,) diagonal of the hat matrix
    outputs: NDArray[np.float64]  # (n, m) training outputs


# ---------------------------------------------------------------------------------------
# input checks
# ---------------------------------------------------------------------------------------


def _resolve_bounds(
    bounds: Mapping[str, Sequence[float]] | ArrayLike, names: Sequence[str] | None
) -> tuple[NDArray[np.float64], NDArray[np.float64], tuple[str, ...]]:
    """Bounds as (lower (d,), upper (d,), names)."""
    if isinstance(bounds, Mapping):
        keys = tuple(str(k) for k in bounds)
        chosen = keys if names is None else tuple(names)
        missing = [k for k in chosen if k not in bounds]
        if missing:
            raise ValueError(f"no bounds for input(s) {missing}; bounds are given for {keys}")
        pairs = [bounds[k] for k in chosen]
    else:
        pairs = bounds
        chosen = None if names is None else tuple(names)
    try:
        arr = np.asarray(pairs, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError("bounds must be a sequence of (lower, upper) pairs") from None
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] == 0:
        raise ValueError(f"bounds must have shape (d, 2) (one (lower, upper) per input), "
                         f"got {arr.shape}")
    d = arr.shape[0]
    if chosen is None:
        chosen = tuple(f"x{i + 1}" for i in range(d))
    if len(chosen) != d:
        raise ValueError(f"{len(chosen)} names given for {d} inputs")
    if len(set(chosen)) != d:
        raise ValueError(f"input names must be unique, got {chosen}")
    lower, upper = arr[:, 0].copy(), arr[:, 1].copy()
    for name, lo, hi in zip(chosen, lower, upper):
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ValueError(f"bounds of input {name!r} must be finite with lower < upper, "
                             f"got ({lo:g}, {hi:g})")
    return lower, upper, tuple(str(n) for n in chosen)


def _as_inputs(x: ArrayLike, names: tuple[str, ...], what: str) -> NDArray[np.float64]:
    """Inputs as a finite (k, d) float array."""
    x = np.asarray(x, dtype=np.float64)
    d = len(names)
    if x.ndim == 1 and x.shape[0] == d:
        x = x[None, :]
    if x.ndim != 2 or x.shape[1] != d:
        raise ValueError(f"{what} must have shape (n, {d}) (inputs {', '.join(names)}), "
                         f"got {x.shape}")
    bad = ~np.isfinite(x)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise ValueError(f"{what} contains {int(bad.sum())} non-finite value(s), first "
                         f"{x[row, col]} for input {names[col]!r} in row {row}")
    return x


def _check_within(
    x: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    names: tuple[str, ...],
    what: str,
) -> None:
    slack = BOUNDS_RTOL * (upper - lower)
    outside = (x < lower - slack) | (x > upper + slack)
    if outside.any():
        row, col = np.argwhere(outside)[0]
        raise ValueError(
            f"{what}: input {names[col]!r} = {x[row, col]:g} (row {row}) is outside its range "
            f"[{lower[col]:g}, {upper[col]:g}] ({int(outside.sum())} value(s) outside); "
            "pass check=False to extrapolate"
        )


def _as_outputs(y: ArrayLike, n: int, what: str) -> NDArray[np.float64]:
    """Outputs as an (n, m) float64 array, without copying float64 input."""
    y = np.asarray(y, dtype=np.float64)
    if y.ndim == 1:
        y = y[:, None]
    if y.ndim != 2 or y.shape[0] != n:
        raise ValueError(f"{what} must have shape ({n},) or ({n}, m) to match the inputs, "
                         f"got {y.shape}")
    if y.shape[1] == 0:
        raise ValueError(f"{what} has no output columns")
    return y


def _raise_nonfinite_outputs(y: NDArray[np.float64], what: str) -> None:
    bad = ~np.isfinite(y)
    if not bad.any():
        raise ValueError(f"{what}: the fit overflowed (outputs of magnitude up to "
                         f"{np.abs(y).max():g}); rescale the outputs")
    row, col = np.argwhere(bad)[0]
    raise ValueError(f"{what} contains {int(bad.sum())} non-finite value(s) in "
                     f"{int(bad.any(axis=0).sum())} output(s), first {y[row, col]} at sample "
                     f"{row}, output {col}")


def _normalise_layout(layout: Mapping[str, Any] | None, m: int) -> dict[str, Any] | None:
    """Check an output layout and return a JSON-normalised copy."""
    if layout is None:
        return None
    if not isinstance(layout, Mapping):
        raise ValueError("output_layout must be a mapping group name -> {'shape': [...], ...}")
    try:
        out = json.loads(json.dumps(dict(layout)))
    except TypeError as exc:
        raise ValueError(f"output_layout is not JSON-serialisable: {exc}") from None
    total = 0
    for name, group in out.items():
        if not isinstance(group, dict) or "shape" not in group:
            raise ValueError(f"output group {name!r} needs a 'shape' entry")
        shape = group["shape"]
        if not isinstance(shape, list) or not all(
            isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in shape
        ):
            raise ValueError(f"shape of output group {name!r} must be a list of non-negative "
                             f"integers, got {shape!r}")
        dims = group.get("dims")
        if dims is not None and (
            not isinstance(dims, list) or len(dims) != len(shape) or len(set(dims)) != len(dims)
        ):
            raise ValueError(f"dims of output group {name!r} must be {len(shape)} unique "
                             f"names, got {dims!r}")
        for dim, labels in (group.get("coords") or {}).items():
            if dims is None or dim not in dims:
                raise ValueError(f"coords of output group {name!r} name dimension {dim!r}, "
                                 f"which is not in its dims {dims!r}")
            if not isinstance(labels, list) or len(labels) != shape[dims.index(dim)]:
                raise ValueError(f"coords {dim!r} of output group {name!r} need "
                                 f"{shape[dims.index(dim)]} labels")
        total += math.prod(shape)
    if total != m:
        raise ValueError(f"output_layout describes {total} outputs, but there are {m}")
    return out


# ---------------------------------------------------------------------------------------
# the expansion
# ---------------------------------------------------------------------------------------


class PCE:
    """Polynomial chaos expansions of m outputs on one orthonormal Legendre basis.

    Parameters
    ----------
    multi_indices : array_like of int, shape (P, d)
        Multi-indices of the basis functions (distinct, non-negative).
    coefficients : array_like, shape (P, m) or (P,)
        Coefficients of each output in that basis. [output unit]
    bounds : mapping name -> (lower, upper), or sequence of (lower, upper)
        Uniform prior of every input. [input units]
    names : sequence of str, optional
        Input names, in column order (default: the mapping's keys, or x1..xd).
    output_layout : mapping, optional
        Named groups of outputs, laid out one after another in the output axis in mapping
        order, each C-ordered: ``{"pressure": {"shape": [27, 128], "dims": ["vessel",
        "time"], "coords": {"vessel": ["MPA", ...]}, ...}, "CS": {"shape": [27]}}``.
        Entries other than ``shape``, ``dims`` and ``coords`` are kept as they are. Must be
        JSON-serialisable and describe exactly m outputs.

    Notes
    -----
    The basis is orthonormal for independent uniform inputs, so (paper eq. 28)
    ``E = c_0`` and ``Var = sum_{alpha != 0} c_alpha^2``. Sobol' indices come from
    :mod:`model.uq.sensitivity`. Outputs whose standard deviation is below
    ``ZERO_VARIANCE_RTOL * |mean|`` (constant outputs) get NaN Sobol' indices, without a
    warning.

    Instances are built by :func:`fit_pce` or :func:`load_pce`; their arrays are read-only.
    """

    def __init__(
        self,
        multi_indices: ArrayLike,
        coefficients: ArrayLike,
        bounds: Mapping[str, Sequence[float]] | ArrayLike,
        names: Sequence[str] | None = None,
        output_layout: Mapping[str, Any] | None = None,
    ) -> None:
        lower, upper, resolved = _resolve_bounds(bounds, names)
        alpha = np.asarray(multi_indices)
        if alpha.ndim != 2 or alpha.shape[1] != len(resolved) or alpha.shape[0] == 0:
            raise ValueError(f"multi-indices must have shape (P, {len(resolved)}), "
                             f"got {alpha.shape}")
        if not np.issubdtype(alpha.dtype, np.integer) or alpha.min() < 0:
            raise ValueError("multi-indices must be non-negative integers")
        alpha = alpha.astype(np.int64)
        if np.unique(alpha, axis=0).shape[0] != alpha.shape[0]:
            raise ValueError("multi-indices must be distinct")
        coef = np.asarray(coefficients, dtype=np.float64)
        if coef.ndim == 1:
            coef = coef[:, None]
        if coef.ndim != 2 or coef.shape[0] != alpha.shape[0]:
            raise ValueError(f"coefficients must have shape ({alpha.shape[0]}, m), "
                             f"got {coef.shape}")
        # Read-only views: the caller's arrays stay writeable, ours cannot be changed.
        alpha, coef, lower, upper = (a.view() for a in (alpha, coef, lower, upper))
        for arr in (alpha, coef, lower, upper):
            arr.flags.writeable = False
        self._alpha = alpha
        self._coef = coef
        self._lower = lower
        self._upper = upper
        self._names = resolved
        self._layout = _normalise_layout(output_layout, coef.shape[1])
        constant = np.flatnonzero(~alpha.any(axis=1))
        self._mean = coef[constant[0]] if constant.size else np.zeros(coef.shape[1])
        self._mean.flags.writeable = False
        self._partial: PartialVariances | None = None
        self._constant: NDArray[np.bool_] | None = None
        self._training: _Training | None = None
        self._loo: ErrorReport | None = None

    # --- description ------------------------------------------------------------------

    @property
    def multi_indices(self) -> NDArray[np.int64]:
        """Multi-indices of the basis, shape (P, d)."""
        return self._alpha

    @property
    def coefficients(self) -> NDArray[np.float64]:
        """Coefficients, shape (P, m). [output unit]"""
        return self._coef

    @property
    def bounds(self) -> dict[str, tuple[float, float]]:
        """Input bounds as a mapping name -> (lower, upper). [input units]"""
        return {n: (float(lo), float(hi))
                for n, lo, hi in zip(self._names, self._lower, self._upper)}

    @property
    def names(self) -> tuple[str, ...]:
        """Input names, in column order."""
        return self._names

    @property
    def output_layout(self) -> dict[str, Any] | None:
        """The output layout (a copy), or None."""
        return None if self._layout is None else json.loads(json.dumps(self._layout))

    @property
    def degree(self) -> int:
        """Largest total degree of the basis."""
        return int(self._alpha.sum(axis=1).max())

    @property
    def n_inputs(self) -> int:
        """Number of inputs d."""
        return self._alpha.shape[1]

    @property
    def n_terms(self) -> int:
        """Number of basis functions P."""
        return self._alpha.shape[0]

    @property
    def n_outputs(self) -> int:
        """Number of outputs m."""
        return self._coef.shape[1]

    def __repr__(self) -> str:
        groups = "" if self._layout is None else f", groups={list(self._layout)}"
        return (f"PCE(inputs={list(self._names)}, degree={self.degree}, terms={self.n_terms}, "
                f"outputs={self.n_outputs}{groups})")

    # --- moments and Sobol' indices -----------------------------------------------------

    def _partials(self) -> PartialVariances:
        if self._partial is None:
            partial = partial_variances(self._coef, self._alpha)
            for arr in (partial.first, partial.total, partial.variance):
                arr.flags.writeable = False  # cached and handed out: keep it intact
            self._constant = zero_variance(self._mean, partial.variance)
            self._partial = partial
        return self._partial

    @property
    def mean(self) -> NDArray[np.float64]:
        """Mean of every output, ``c_0``, shape (m,). [output unit]"""
        return self._mean

    @property
    def variance(self) -> NDArray[np.float64]:
        """Variance of every output, ``sum_{alpha != 0} c_alpha^2``, shape (m,).

        [output unit^2]
        """
        return self._partials().variance

    @property
    def constant_outputs(self) -> NDArray[np.bool_]:
        """Outputs treated as having zero variance (NaN Sobol' indices), shape (m,)."""
        self._partials()
        assert self._constant is not None
        return self._constant

    def first_order(self) -> NDArray[np.float64]:
        """First-order Sobol' indices ``S_i``, shape (d, m); NaN for constant outputs. [-]"""
        p = self._partials()
        return sobol_indices(p.first, p.variance, self._constant)

    def total_order(self) -> NDArray[np.float64]:
        """Total Sobol' indices ``S_Ti``, shape (d, m); NaN for constant outputs. [-]"""
        p = self._partials()
        return sobol_indices(p.total, p.variance, self._constant)

    def generalized(
        self,
        group: str | None = None,
        *,
        axis: int | str = -1,
        coordinate: ArrayLike | None = None,
        cumulative: bool = False,
        outputs: ArrayLike | None = None,
    ) -> GeneralizedIndices:
        """Generalized Sobol' indices over an ordered output axis (paper eq. 30, numerics §8.5).

        Parameters
        ----------
        group : str, optional
            Output group of ``output_layout`` (its outputs take the group's shape). Default:
            all m outputs as one ordered axis.
        axis : int or str
            Axis of the group's shape to integrate over, or its name in the group's
            ``dims`` (for example ``"time"``).
        coordinate : array_like, shape (n,), optional
            Coordinate along the axis (for example time [s]); default unit spacing.
        cumulative : bool
            Return the curve for upper limits J = 2..n (last axis, length n - 1) instead
            of the value at the last index.
        outputs : array_like of int, optional
            Instead of ``group``: indices of the outputs, of any shape S; ``axis`` is an
            axis of S.

        Returns
        -------
        GeneralizedIndices
            ``first`` and ``total``, shape ``(d,)`` + the remaining axes (+ ``(n - 1,)``
            when cumulative). NaN where the integrated variance is zero.

        Examples
        --------
        Per vessel, over time, for a group ``"pressure"`` of shape (27, 128) with dims
        ``["vessel", "time"]``: ``pce.generalized("pressure", axis="time").total`` has
        shape (d, 27).
        """
        p = self._partials()
        assert self._constant is not None
        keep = ~self._constant
        if outputs is not None:
            if group is not None:
                raise ValueError("give either group or outputs, not both")
            index = np.asarray(outputs)
            if not np.issubdtype(index.dtype, np.integer):
                raise ValueError("outputs must be integer indices")
        elif group is not None:
            index = self.output_indices(group)
        else:
            index = np.arange(self.n_outputs)
        if isinstance(axis, str):
            dims = None if group is None else self._group(group).get("dims")
            if dims is None or axis not in dims:
                raise ValueError(f"axis {axis!r} is not a named dimension of "
                                 f"{'the outputs' if group is None else repr(group)}"
                                 f" (dims: {dims})")
            axis = dims.index(axis)
        var = np.where(keep, p.variance, 0.0)[index]
        first = np.where(keep, p.first, 0.0)[:, index]
        total = np.where(keep, p.total, 0.0)[:, index]
        return generalized_indices(first, total, var, axis=axis, coordinate=coordinate,
                                   cumulative=cumulative)

    # --- output groups ------------------------------------------------------------------

    def _group(self, group: str) -> dict[str, Any]:
        if self._layout is None:
            raise ValueError("this PCE has no output_layout; pass one to fit_pce")
        if group not in self._layout:
            raise ValueError(f"unknown output group {group!r}; groups: {list(self._layout)}")
        return self._layout[group]

    def output_slice(self, group: str) -> slice:
        """Position of an output group in the output axis.

        Parameters
        ----------
        group : str
            Name of a group of ``output_layout``.

        Returns
        -------
        slice
            ``values[..., pce.output_slice(group)]`` are the group's outputs, flattened.
        """
        self._group(group)
        assert self._layout is not None
        start = 0
        for name, spec in self._layout.items():
            size = math.prod(spec["shape"])
            if name == group:
                return slice(start, start + size)
            start += size
        raise AssertionError("unreachable")  # pragma: no cover

    def output_indices(self, group: str, **selection: Any) -> NDArray[np.int64]:
        """Indices of a group's outputs, shaped like the group, optionally sub-selected.

        Parameters
        ----------
        group : str
            Name of a group of ``output_layout``.
        **selection
            ``dim=label`` pairs: a label of the dimension's ``coords`` (or an integer
            position if the dimension has none), for example ``vessel="MPA"``.

        Returns
        -------
        ndarray of int64
            Output indices, of the group's shape without the selected dimensions.

        Examples
        --------
        ``pce.predict(x)[pce.output_indices("pressure", vessel="MPA")]`` is the MPA
        pressure curve.
        """
        spec = self._group(group)
        sl = self.output_slice(group)
        index = np.arange(sl.start, sl.stop).reshape(spec["shape"])
        dims = spec.get("dims")
        coords = spec.get("coords") or {}
        take: list[Any] = [slice(None)] * index.ndim
        for dim, label in selection.items():
            if dims is None or dim not in dims:
                raise ValueError(f"output group {group!r} has no dimension {dim!r} "
                                 f"(dims: {dims})")
            ax = dims.index(dim)
            if dim in coords:
                if label not in coords[dim]:
                    raise ValueError(f"{label!r} is not a {dim!r} of output group {group!r}; "
                                     f"choose from {coords[dim]}")
                take[ax] = coords[dim].index(label)
            elif isinstance(label, int | np.integer) and abs(int(label)) < index.shape[ax]:
                take[ax] = int(label)
            else:
                raise ValueError(f"{dim!r} of output group {group!r} has no coords; give an "
                                 f"integer position below {index.shape[ax]}, not {label!r}")
        return index[tuple(take)]

    def output_group(self, values: ArrayLike, group: str) -> NDArray[Any]:
        """Reshape the outputs of one group out of an array over all outputs.

        Parameters
        ----------
        values : array_like, shape (..., m)
            Anything indexed by output last: ``mean``, ``first_order()``, ``predict(X)``.
        group : str
            Name of a group of ``output_layout``.

        Returns
        -------
        ndarray, shape (...,) + group shape
        """
        values = np.asarray(values)
        if values.shape[-1:] != (self.n_outputs,):
            raise ValueError(f"values must have {self.n_outputs} outputs on the last axis, "
                             f"got shape {values.shape}")
        shape = self._group(group)["shape"]
        return values[..., self.output_slice(group)].reshape(*values.shape[:-1], *shape)

    # --- evaluation and errors ----------------------------------------------------------

    def design(self, x: ArrayLike, *, check: bool = True) -> NDArray[np.float64]:
        """Basis functions at physical points (the design matrix), shape (k, P).

        Parameters
        ----------
        x : array_like, shape (k, d) or (d,)
            Points. [input units]
        check : bool
            Raise ValueError (naming the input, value and range) for points outside the
            bounds; with False they are extrapolated.
        """
        x = _as_inputs(x, self._names, "X")
        if check:
            _check_within(x, self._lower, self._upper, self._names, "X")
        return evaluate_basis(to_reference(x, self._lower, self._upper), self._alpha)

    def predict(self, x: ArrayLike, *, check: bool = True) -> NDArray[np.float64]:
        """Evaluate all outputs.

        Parameters
        ----------
        x : array_like, shape (k, d) or (d,)
            Points. [input units]
        check : bool
            Raise ValueError (naming the input, its value and range) when a point lies
            outside the bounds (more than ``BOUNDS_RTOL`` of the range); with
            ``check=False`` such points are allowed and extrapolated.

        Returns
        -------
        ndarray, shape (k, m), or (m,) for a single point of shape (d,)
            [output unit]
        """
        single = np.ndim(x) == 1
        y = self.design(x, check=check) @ self._coef
        return y[0] if single else y

    def validation_error(self, x: ArrayLike, y: ArrayLike, *, check: bool = True
                         ) -> ErrorReport:
        """Error on a held-out set (paper eq. 35).

        Parameters
        ----------
        x : array_like, shape (k, d)
            Validation inputs. [input units]
        y : array_like, shape (k, m) or (k,)
            Model outputs at ``x``. [output unit]
        check : bool
            As in :meth:`predict`.

        Returns
        -------
        ErrorReport
            Per output; ``mse.mean()`` is the paper's reported number.
        """
        x = _as_inputs(x, self._names, "validation X")
        y = _as_outputs(y, x.shape[0], "validation Y")
        if y.shape[1] != self.n_outputs:
            raise ValueError(f"validation Y has {y.shape[1]} outputs, the PCE has "
                             f"{self.n_outputs}")
        if not np.all(np.isfinite(y)):
            _raise_nonfinite_outputs(y, "validation Y")
        psi = self.design(x, check=check)
        return _error_report(y, psi, self._coef, None)

    def loo_error(self) -> ErrorReport:
        """Leave-one-out error of every output, in closed form.

        Returns
        -------
        ErrorReport
            ``mse`` is ``(1/n) sum_i (r_i / (1 - h_i))^2`` with the training residuals
            ``r`` and the leverages ``h_i`` (diagonal of ``Q Q^T`` from the thin QR);
            ``relative`` divides by the population variance of the training outputs (the
            usual normalised LOO error). Both are +inf if some sample has leverage 1
            (n = P, for instance).

        Raises
        ------
        ValueError
            For a loaded PCE whose LOO error was not computed before it was saved.

        Notes
        -----
        For ordinary least squares the fit without sample i predicts it with residual
        ``r_i / (1 - h_i)`` exactly (Sherman-Morrison), so no refit is needed. The result
        is cached; computing it costs one more product of the size of the fit.
        """
        if self._loo is None:
            if self._training is None:
                raise ValueError("the LOO error needs the training data: compute it "
                                 "(pce.loo_error()) before saving, or refit")
            t = self._training
            self._loo = _error_report(t.outputs, t.design, self._coef, t.leverage)
        return self._loo

    # --- persistence --------------------------------------------------------------------

    def save(self, path: str | Path) -> Path:
        """Save the expansion (npz file if ``path`` ends in ``.npz``, else a directory).

        Holds the multi-indices, coefficients, bounds, input names, output layout and, if
        it has been computed, the LOO error. The training data are not saved.

        Parameters
        ----------
        path : str or Path
            Target file (``*.npz``) or directory.

        Returns
        -------
        Path
            What was written.
        """
        arrays = {"multi_indices": self._alpha, "coefficients": self._coef,
                  "lower": self._lower, "upper": self._upper}
        if self._loo is not None:
            arrays["loo_mse"] = self._loo.mse
            arrays["loo_relative"] = self._loo.relative
        meta = {"format": _FORMAT, "version": _FORMAT_VERSION, "names": list(self._names),
                "output_layout": self._layout, "degree": self.degree}
        return io.write_array_bundle(path, arrays, meta)


def _error_report(
    y: NDArray[np.float64],
    psi: NDArray[np.float64],
    coef: NDArray[np.float64],
    leverage: NDArray[np.float64] | None,
) -> ErrorReport:
    """MSE and relative error of ``y - psi @ coef`` (LOO-corrected when leverage given)."""
    n, m = y.shape
    sq = np.empty(m)
    ss = np.empty(m)
    mean = np.empty(m)
    scale = None
    if leverage is not None:
        one_minus = 1.0 - leverage
        if np.any(one_minus <= _LEVERAGE_ONE_TOL):
            inf = np.full(m, np.inf)
            return ErrorReport(mse=inf, relative=inf.copy())
        scale = (1.0 / one_minus)[:, None]
    for start in range(0, m, _CHUNK_COLUMNS):
        sl = slice(start, min(start + _CHUNK_COLUMNS, m))
        yb = y[:, sl]
        res = yb - psi @ coef[:, sl]
        if scale is not None:
            res *= scale
        sq[sl] = np.einsum("ij,ij->j", res, res)
        mean[sl] = yb.mean(axis=0)
        dev = yb - mean[sl]
        ss[sl] = np.einsum("ij,ij->j", dev, dev)
    relative = np.full(m, np.nan)
    valid = ~zero_variance(mean, ss / n)
    np.divide(sq, ss, out=relative, where=valid)
    return ErrorReport(mse=sq / n, relative=relative)


# ---------------------------------------------------------------------------------------
# fitting
# ---------------------------------------------------------------------------------------


def fit_pce(
    X: ArrayLike,
    Y: ArrayLike,
    bounds: Mapping[str, Sequence[float]] | ArrayLike,
    degree: int,
    names: Sequence[str] | None = None,
    output_layout: Mapping[str, Any] | None = None,
    *,
    check: bool = True,
) -> PCE:
    """Fit a total-degree Legendre PCE to every output by ordinary least squares.

    Parameters
    ----------
    X : array_like, shape (n, d)
        Training inputs in physical units, columns in the order of ``names``.
        [input units]
    Y : array_like, shape (n, m) or (n,)
        Training outputs, one column per output component (a 1-D Y is one output).
        [output unit] Kept by reference for :meth:`PCE.loo_error`, not copied.
    bounds : mapping name -> (lower, upper), or sequence of (lower, upper)
        Uniform prior of each input, e.g. :func:`model.params.bounds`. [input units]
    degree : int
        Total degree p; the basis has ``C(d + p, p)`` terms.
    names : sequence of str, optional
        Input names (default: the mapping's keys in order, or x1..xd). With a mapping,
        selects and orders its entries.
    output_layout : mapping, optional
        Named output groups, see :class:`PCE`.
    check : bool
        Refuse training inputs outside the bounds.

    Returns
    -------
    PCE

    Raises
    ------
    ValueError
        For inconsistent shapes, non-finite inputs or outputs, inputs outside the bounds,
        fewer samples than basis terms (n < P) or a rank-deficient design.

    Notes
    -----
    With the thin QR ``Psi = Q R`` of the (n, P) design matrix, the coefficients are
    ``C = (R^-1 Q^T) Y`` (paper eq. 27): the (P, n) pseudo-inverse is formed once by a
    triangular solve and applied to all m outputs in a single matrix product, which is
    the whole cost for many outputs (2 P n m flops). The result equals any other OLS
    solver's to round-off (``numpy.linalg.lstsq``, chaospy ``fit_regression``, UQLab
    'OLS').

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> x = rng.uniform(-1, 1, size=(20, 2))
    >>> pce = fit_pce(x, 1 + x[:, 0] * x[:, 1], [(-1, 1), (-1, 1)], degree=2)
    >>> np.round(pce.mean, 12).tolist(), np.round(pce.variance, 12).tolist()
    ([1.0], [0.111111111111])
    """
    lower, upper, resolved = _resolve_bounds(bounds, names)
    x = _as_inputs(X, resolved, "X")
    if check:
        _check_within(x, lower, upper, resolved, "X")
    y = _as_outputs(Y, x.shape[0], "Y")
    n, d = x.shape
    if int(degree) != degree or degree < 0:
        raise ValueError(f"degree must be a non-negative integer, got {degree!r}")
    n_basis = n_terms(d, int(degree))
    if n < n_basis:
        raise ValueError(
            f"underdetermined design: {n} samples for {n_basis} basis terms (d = {d}, "
            f"degree {degree}); OLS needs n >= P (2-3 P is usual) or a lower degree"
        )
    alpha = total_degree_indices(d, int(degree))
    psi = evaluate_basis(to_reference(x, lower, upper), alpha)
    q, r = np.linalg.qr(psi, mode="reduced")
    rcond, _ = scipy.linalg.lapack.dtrcon(r, norm="1", uplo="U", diag="N")
    if not rcond > n_basis * np.finfo(np.float64).eps:
        raise ValueError(
            f"the design matrix is rank deficient (reciprocal condition {rcond:.1e}): "
            "duplicate samples, or too few distinct values of an input for the degree"
        )
    pseudo_inverse = scipy.linalg.solve_triangular(r, q.T, check_finite=False)  # (P, n)
    # Checking the (P, m) result is cheaper than scanning the (n, m) outputs, and
    # complete: every coefficient of output j is a combination of all of Y[:, j], and IEEE
    # arithmetic propagates NaN and inf through it (even when multiplied by zero). The
    # floating-point warnings that this raises are replaced by the error below.
    with np.errstate(invalid="ignore", over="ignore"):
        coef = pseudo_inverse @ y  # the one big product, (P, n) x (n, m)
    if not np.isfinite(coef).all():
        _raise_nonfinite_outputs(y, "Y")
    pce = PCE(alpha, coef, np.column_stack([lower, upper]), resolved, output_layout)
    leverage = np.einsum("ij,ij->i", q, q)
    pce._training = _Training(design=psi, leverage=leverage, outputs=y)
    return pce


def select_degree(
    X: ArrayLike,
    Y: ArrayLike,
    bounds: Mapping[str, Sequence[float]] | ArrayLike,
    degrees: Sequence[int] = (2, 3, 4),
    names: Sequence[str] | None = None,
    output_layout: Mapping[str, Any] | None = None,
    *,
    check: bool = True,
) -> DegreeSelection:
    """Fit every degree and keep the one with the smallest leave-one-out error.

    Parameters
    ----------
    X, Y, bounds, names, output_layout, check
        As in :func:`fit_pce`.
    degrees : sequence of int
        Candidate total degrees. Those with more basis terms than samples are skipped.

    Returns
    -------
    DegreeSelection

    Raises
    ------
    ValueError
        If no candidate degree has at least as many samples as terms.

    Notes
    -----
    The criterion is the mean over outputs of the relative LOO error (constant outputs
    left out; if every output is constant, the mean absolute LOO MSE). Ties go to the
    lower degree.
    """
    x = np.asarray(X, dtype=np.float64)
    n = x.shape[0] if x.ndim == 2 else 0
    d = x.shape[1] if x.ndim == 2 else 0
    scores: dict[int, float] = {}
    best: PCE | None = None
    best_score = math.inf
    for p in sorted(set(int(p) for p in degrees)):
        if d and n < n_terms(d, p):
            continue
        pce = fit_pce(x, Y, bounds, p, names, output_layout, check=check)
        loo = pce.loo_error()
        finite = ~np.isnan(loo.relative)
        score = float(loo.relative[finite].mean()) if finite.any() else float(loo.mse.mean())
        scores[p] = score
        if best is None or score < best_score:
            best, best_score = pce, score
    if best is None:
        raise ValueError(f"no candidate degree in {tuple(degrees)} has at most {n} basis "
                         f"terms for d = {d} inputs; lower the degree or add samples")
    return DegreeSelection(degree=best.degree, pce=best, loo=scores)


def load_pce(path: str | Path) -> PCE:
    """Load a PCE written by :meth:`PCE.save` (npz file or directory).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    PCE
        Without training data; :meth:`PCE.loo_error` works if it was computed before
        saving.

    Raises
    ------
    ValueError
        If the file is not a saved PCE.
    """
    arrays, meta = io.read_array_bundle(path)
    if meta.get("format") != _FORMAT:
        raise ValueError(f"{path} is not a saved PCE (format {meta.get('format')!r})")
    if meta.get("version") != _FORMAT_VERSION:
        raise ValueError(f"{path}: unsupported PCE file version {meta.get('version')!r}")
    missing = {"multi_indices", "coefficients", "lower", "upper"} - set(arrays)
    if missing:
        raise ValueError(f"{path}: saved PCE lacks {sorted(missing)}")
    pce = PCE(arrays["multi_indices"], arrays["coefficients"],
              np.column_stack([arrays["lower"], arrays["upper"]]), meta["names"],
              meta.get("output_layout"))
    if "loo_mse" in arrays and "loo_relative" in arrays:
        pce._loo = ErrorReport(mse=arrays["loo_mse"], relative=arrays["loo_relative"])
    return pce
