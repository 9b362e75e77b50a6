"""Surrogates of the whole record: POD-compressed polynomial chaos expansions.

A :class:`Surrogate` predicts every entry of a sample record (:data:`model.records.
RECORD_LAYOUT`: proximal pressure, flow, WSS, CS, the four wave intensities and the distal
profiles, about 79,000 numbers) at once from the eight parameters. It is what the study ships
in ``assets/surrogates/<preset>/`` and what the dashboard evaluates on every slider move.

Construction (:func:`build_surrogate`)
--------------------------------------
For each record group g with training outputs ``Y_g`` (n, m_g):

1. **POD**: centre by the training mean ``mu_g`` and take the thin SVD
   ``Y_g - mu_g = U S V^T``; keep the r_g leading modes whose discarded energy is at most
   ``pod_tol^2`` of the group's total (so the RMS reconstruction error of the training set is
   at most ``pod_tol`` times the group's RMS deviation from its mean).
2. **PCE** of the r_g modal coordinates ``Z_g = (Y_g - mu_g) V_r`` by least squares
   (:func:`model.uq.pce.fit_pce`).

Because least squares commutes with a fixed linear map, the surrogate of the outputs,
``mu_g + PCE(Z_g) V_r^T``, is exactly the full per-output PCE projected onto the kept modes:
the only cost of the compression is the discarded POD energy, which is reported per group
(``compression`` in the metadata) next to the validation error.

Statistics and sensitivity follow exactly from the compressed coefficients: the per-output
coefficients are ``B = C_g V_r^T`` (+ ``mu_g`` on the constant term), so means, standard
deviations and (generalized) Sobol' indices of any selection of outputs are those of an
ordinary :class:`~model.uq.pce.PCE` built from ``B`` (:meth:`Surrogate.pce`).

Typical use::

    sur = load_surrogate("corrected")
    out = sur.predict(sur.nominal())          # Prediction: group -> array (group shape)
    out["pressure"][sur.index("vessel", "MPA"), 0]   # MPA inlet pressure over the cycle
    sur.mean["pressure"], sur.sd["pressure"]  # prior mean and standard deviation
    sur.sobol("cs", vessel="MPA")             # first and total indices, (8,) + rest
"""

from __future__ import annotations

import datetime as _dt
import functools
import json
import math
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import io
from ..params import ModelParameters
from ..params import bounds as prior_bounds
from ..params import nominal as nominal_params
from .marginals import TensorBasis
from .pce import PCE, fit_pce

__all__ = [
    "SURROGATE_FORMAT",
    "ErrorModel",
    "OutputTransform",
    "Prediction",
    "Surrogate",
    "build_surrogate",
    "group_errors",
    "load_surrogate",
    "pod_errors",
    "record_output_layout",
    "surrogate_dir",
]

#: Format tag of a saved surrogate.
SURROGATE_FORMAT = "pulmo-surrogate/1"

#: Default POD tolerance: RMS reconstruction error of the training set relative to the group's
#: RMS deviation from its mean.
POD_TOL = 1e-2

#: QMC points of the sampled prior mean and sd of transformed groups.
STAT_SAMPLES = 1 << 14
#: Base points (each of A and B) of the sampled Sobol' indices of transformed groups.
SOBOL_SAMPLES = 1 << 14
#: Seed of the scrambled Sobol' points of both.
STAT_SEED = 20261214

_ARRAYS = "surrogate.npz"
_METADATA = "metadata.json"


def surrogate_dir(preset: str) -> Path:
    """Directory of the shipped surrogate of a preset: ``assets/surrogates/<preset>``."""
    return io.ASSETS / "surrogates" / preset


def record_output_layout(network=None) -> dict[str, dict[str, Any]]:
    """Output layout (``dims``, ``shape``, ``coords``, ``unit``) of the record groups.

    Parameters
    ----------
    network : Network, optional
        Labels the vessels and trees (default ``model.io.load_network()``).
    """
    from ..records import RECORD_LAYOUT, record_coords

    if network is None:
        network = io.load_network()
    coords = record_coords(network)
    layout: dict[str, dict[str, Any]] = {}
    for name, field in RECORD_LAYOUT.items():
        layout[name] = {
            "dims": list(field.dims),
            "shape": list(field.shape),
            "unit": field.unit,
            "coords": {d: [c.item() if hasattr(c, "item") else c for c in coords[d]]
                       for d in field.dims if d in coords},
        }
    return layout


# --------------------------------------------------------------------------- prediction


class Prediction(Mapping):
    """Outputs of one surrogate evaluation: a read-only mapping group -> ndarray.

    Each array has the group's shape (``layout[group]['shape']``), or a leading point axis
    when several points were evaluated; ``layout`` gives dims, coords and units, and
    :meth:`to_xarray` a labelled :class:`xarray.Dataset`.
    """

    def __init__(self, arrays: dict[str, NDArray[np.float64]], layout: dict[str, Any],
                 error: dict[str, NDArray[np.float64]] | None = None):
        self._arrays = arrays
        self.layout = layout
        #: group -> half-width of the surrogate's 90 % error band (same shape and unit), when
        #: asked for with ``predict(..., error=True)``; None otherwise.
        self.error: Prediction | None = (Prediction(error, layout) if error is not None
                                         else None)

    def __getitem__(self, key: str) -> NDArray[np.float64]:
        return self._arrays[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._arrays)

    def __len__(self) -> int:
        return len(self._arrays)

    def __repr__(self) -> str:
        shapes = ", ".join(f"{k}{tuple(v.shape)}" for k, v in self._arrays.items())
        return f"Prediction({shapes})"

    def to_xarray(self):
        """The outputs as an :class:`xarray.Dataset` (dims and coords of the layout)."""
        import xarray as xr

        data = {}
        for name, arr in self._arrays.items():
            spec = self.layout[name]
            dims = list(spec["dims"])
            if arr.ndim == len(dims) + 1:
                dims = ["point", *dims]
            coords = {d: spec["coords"][d] for d in spec["dims"] if d in spec.get("coords", {})}
            data[name] = xr.DataArray(arr, dims=dims, coords=coords,
                                      attrs={"units": spec.get("unit", "")})
        return xr.Dataset(data)


@dataclass(frozen=True)
class OutputTransform:
    """Map of a group's outputs before POD and regression: ``t = log(y - b + shift)`` or none.

    Pressure rises steeply toward the prior's corners (8-170 mmHg mean PA pressure): its
    logarithm is far closer to a low-degree polynomial, and the back-transformed prediction
    can never fall below ``b - shift``. ``base`` names an input whose value ``b`` is
    subtracted first (``""``: b = 0): with the mean left-atrial pressure as an input, pressure
    is fitted above the left-atrial side, where the outlet condition adds it, so the
    left-atrial pressure enters additively as it does in the model.
    """

    kind: str = "none"
    shift: float = 0.0
    base: str = ""

    def __post_init__(self):
        if self.kind not in ("none", "log"):
            raise ValueError(f"unknown output transform {self.kind!r}; choose none or log")
        if self.base and self.kind == "none":
            raise ValueError("an output transform with a base input needs kind 'log'")

    @property
    def identity(self) -> bool:
        return self.kind == "none"

    def _base(self, base: NDArray[np.float64] | None, ndim: int) -> NDArray[np.float64] | float:
        """The base values shaped to broadcast against (k, ...) outputs (0 without base)."""
        if not self.base:
            return 0.0
        if base is None:
            raise ValueError(f"this transform subtracts the input {self.base!r}: pass its "
                             "values at the points")
        b = np.asarray(base, dtype=np.float64)
        return b.reshape(b.shape + (1,) * (ndim - b.ndim))

    def forward(self, y: NDArray[np.float64], base: NDArray[np.float64] | None = None
                ) -> NDArray[np.float64]:
        """``t`` of outputs ``y`` (k, ...); ``base``: the base input's values (k,)."""
        if self.identity:
            return y
        v = y - self._base(base, y.ndim) + self.shift
        if not np.all(v > 0):
            below = f" - {self.base}" if self.base else ""
            raise ValueError(f"log transform with shift {self.shift}: outputs{below} reach "
                             f"{float(np.min(v) - self.shift):.4g}, not above -{self.shift}")
        return np.log(v)

    def inverse(self, t: NDArray[np.floating], base: NDArray[np.float64] | None = None
                ) -> NDArray[np.float64]:
        if self.identity:
            return t
        return np.exp(t) - self.shift + self._base(base, t.ndim)

    def slope(self, y: NDArray[np.float64], base: NDArray[np.float64] | None = None
              ) -> NDArray[np.float64]:
        """dy/dt at the output y (1 for none): turns transformed errors into output units."""
        if self.identity:
            return np.ones_like(y)
        return y - self._base(base, y.ndim) + self.shift

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"kind": self.kind, "shift": self.shift}
        if self.base:
            out["base"] = self.base
        return out


@dataclass(frozen=True)
class ErrorModel:
    """A group's own error estimate: the 90 % half-width ``z90 * sigma * w(x)`` (transformed
    units, times the transform's slope in output units).

    ``sigma`` (m_g,) is each output's leave-one-out RMS residual over the training runs,
    ``w(x) = exp(psi(x) . coef)`` a low-degree fit of where in the prior the group is hard
    (the per-run RMS of the normalised residuals), and ``z90`` the 90 % quantile of the
    normalised leave-one-out residuals (see :func:`model.uq.accurate.fit_error_model`).
    """

    sigma: NDArray[np.floating]
    basis: TensorBasis
    coef: NDArray[np.float64]
    z90: float

    def half_width(self, x: NDArray[np.float64], psi: NDArray[np.float64] | None = None
                   ) -> NDArray[np.float64]:
        """(k, m_g) transformed-space half-widths at k points (``psi``: the basis at x)."""
        psi = self.basis.evaluate(x) if psi is None else psi
        w = np.exp(np.clip(psi @ self.coef, -20.0, 20.0))
        return (self.z90 * w)[:, None] * np.asarray(self.sigma, dtype=np.float64)[None, :]


@dataclass(frozen=True)
class _Group:
    offset: NDArray[np.float64]  # (m_g,) training mean
    modes: NDArray[np.floating]  # (r_g, m_g) POD modes (rows); float32 when loaded
    coef: NDArray[np.float64]  # (P, r_g) PCE coefficients of the modal coordinates
    transform: OutputTransform = OutputTransform()
    error: ErrorModel | None = None


class Surrogate:
    """POD-compressed PCEs of all record groups on one basis (see the module docstring).

    Built by :func:`build_surrogate` or :func:`load_surrogate`. Attributes: ``names`` (the
    eight inputs), ``bounds`` (their uniform priors), ``degree``, ``layout`` (groups),
    ``metadata`` (preset, sizes, validation, settings, ...).
    """

    def __init__(self, multi_indices: NDArray[np.int64], bounds: Mapping[str, Sequence[float]],
                 groups: dict[str, _Group], layout: dict[str, Any],
                 metadata: dict[str, Any] | None = None, *,
                 input_maps: Mapping[str, str] | None = None,
                 statistics: Mapping[str, tuple[NDArray, NDArray]] | None = None):
        self._alpha = np.asarray(multi_indices, dtype=np.int64)
        self.names: tuple[str, ...] = tuple(bounds)
        self.bounds = {k: (float(v[0]), float(v[1])) for k, v in bounds.items()}
        self._lower = np.array([b[0] for b in self.bounds.values()])
        self._upper = np.array([b[1] for b in self.bounds.values()])
        #: input -> map of the basis variable ('linear', 'log', ...; model.uq.marginals)
        self.input_maps = {k: (input_maps or {}).get(k, "linear") for k in self.names}
        self.basis = TensorBasis.from_maps(self.input_maps, self.bounds, self._alpha)
        self._groups = groups
        self.layout = {k: layout[k] for k in groups}
        self.metadata = dict(metadata or {})
        self.degree = int(self._alpha.sum(axis=1).max())
        self._coef_all = np.concatenate([g.coef for g in groups.values()], axis=1)
        splits = np.cumsum([g.coef.shape[1] for g in groups.values()])[:-1]
        self._splits = splits
        self._modes32 = {k: np.ascontiguousarray(g.modes, dtype=np.float32)
                         for k, g in groups.items()}
        #: group -> ErrorModes: the error's correlation over the group's outputs, where
        #: the directory holds them (model.uq.error_modes; used by the calibration)
        self.error_modes: dict[str, Any] = {}
        self.error_modes_info: dict[str, Any] = {}
        self._mean: Prediction | None = None
        self._sd: Prediction | None = None
        #: prior mean and sd of the groups with an output transform (sampled at build time)
        self._sampled_stats = {k: (np.asarray(m, np.float64), np.asarray(v, np.float64))
                               for k, (m, v) in (statistics or {}).items()}
        self._pick_freeze: dict[str, Any] = {}
        #: (group, axis, vessel) -> sampled generalized indices, filled by save/load
        self._generalized_cache: dict[tuple[str, str, str], Any] = {}

    # --- description ------------------------------------------------------------------

    @property
    def preset(self) -> str | None:
        return self.metadata.get("preset")

    @property
    def groups(self) -> tuple[str, ...]:
        return tuple(self._groups)

    @property
    def ranks(self) -> dict[str, int]:
        """Kept POD modes per group."""
        return {k: int(g.modes.shape[0]) for k, g in self._groups.items()}

    @property
    def n_terms(self) -> int:
        return int(self._alpha.shape[0])

    @property
    def has_error_model(self) -> bool:
        """Whether ``predict(..., error=True)`` can give error bands (every group has one)."""
        return all(g.error is not None for g in self._groups.values())

    def transform(self, group: str) -> OutputTransform:
        """The output transform of a group (identity for the paper's surrogates)."""
        return self._groups[group].transform

    def __repr__(self) -> str:
        m = sum(math.prod(s["shape"]) for s in self.layout.values())
        return (f"Surrogate(preset={self.preset!r}, degree={self.degree}, terms={self.n_terms}, "
                f"outputs={m}, modes={sum(self.ranks.values())})")

    def nominal(self) -> dict[str, float]:
        """The nominal parameter point (Table 2; the shipped waveforms' cardiac output and
        left-atrial pressure for the boundary inputs), a mapping accepted by :meth:`predict`."""
        from ..boundary import BOUNDARY_SPECS, nominal_boundary

        nom = dict(nominal_params())
        if any(k in BOUNDARY_SPECS for k in self.names):  # a ten-input surrogate
            nom.update(nominal_boundary())
        return {k: float(nom[k]) for k in self.names}

    def index(self, dim: str, label: Any, group: str = "pressure") -> int:
        """Position of a coordinate label (e.g. ``index('vessel', 'MPA')``)."""
        labels = self.layout[group]["coords"][dim]
        try:
            return labels.index(label)
        except ValueError:
            raise ValueError(f"{label!r} is not a {dim!r}; choose from {labels}") from None

    # --- evaluation -------------------------------------------------------------------

    def _base_values(self, g: _Group, x: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """The values (k,) at points x of the input a group's transform subtracts, or None."""
        if not g.transform.base:
            return None
        return x[:, self.names.index(g.transform.base)]

    @functools.cached_property
    def _boundary_fill(self) -> dict[str, float]:
        """Values of the boundary inputs a caller may leave out (a ten-input surrogate): the
        cardiac output and mean left-atrial pressure of the shipped waveforms, the values a
        solve without them uses (read once: the waveforms are files)."""
        from ..boundary import BOUNDARY_SPECS, nominal_boundary

        tail = [k for k in self.names if k in BOUNDARY_SPECS]
        if not tail or list(self.names[-len(tail):]) != tail:
            return {}
        return {k: float(v) for k, v in nominal_boundary().items() if k in tail}

    def _points(self, params: Any, check: bool) -> tuple[NDArray[np.float64], bool]:
        if isinstance(params, ModelParameters):
            params = params.as_dict()
        fill = self._boundary_fill
        if isinstance(params, Mapping):
            unknown = sorted(set(params) - set(self.names))
            missing = [k for k in self.names if k not in params and k not in fill]
            params = {**fill, **params}
            if unknown or missing:
                raise ValueError(f"parameters must name exactly {', '.join(self.names)}"
                                 + (f"; unknown: {', '.join(unknown)}" if unknown else "")
                                 + (f"; missing: {', '.join(missing)}" if missing else ""))
            x = np.array([[float(params[k]) for k in self.names]])
            single = True
        else:
            x = np.asarray(params, dtype=np.float64)
            single = x.ndim == 1
            x = np.atleast_2d(x)
            if fill and x.ndim == 2 and x.shape[1] == len(self.names) - len(fill):
                # the eight parameters only: the boundary inputs at the shipped waveforms'
                x = np.hstack([x, np.tile([fill[k] for k in self.names[x.shape[1]:]],
                                          (len(x), 1))])
            if x.ndim != 2 or x.shape[1] != len(self.names):
                raise ValueError(f"points must have shape (k, {len(self.names)}) in the order "
                                 f"{', '.join(self.names)}, got {np.shape(params)}")
        if not np.isfinite(x).all():
            raise ValueError("parameter values must be finite")
        if check:
            span = self._upper - self._lower
            bad = (x < self._lower - 1e-9 * span) | (x > self._upper + 1e-9 * span)
            if bad.any():
                i, j = np.argwhere(bad)[0]
                lo, hi = self.bounds[self.names[j]]
                raise ValueError(f"parameter {self.names[j]} = {x[i, j]:.6g} is outside the "
                                 f"surrogate's range [{lo:.6g}, {hi:.6g}] (the prior it was "
                                 "trained on); pass check=False to extrapolate")
        return x, single

    def predict(self, params: Any, *, check: bool = True,
                groups: Sequence[str] | None = None, error: bool = False) -> Prediction:
        """All outputs at one or several points.

        Parameters
        ----------
        params : mapping name -> value, ModelParameters, or array (k, d) / (d,)
            Parameter values [units of ``model.params.PARAMETERS``]; arrays in the order
            ``names``. A ten-input surrogate also takes the eight parameters alone (a
            mapping without ``cardiac_output`` / ``la_mean_pressure``, or (k, 8) arrays):
            the boundary inputs are then those of the shipped waveforms (6.86 L/min,
            5.9 mmHg), as in a solve without them.
        check : bool
            Refuse points outside the training prior (naming the parameter, its value and
            the range); with False they are extrapolated.
        groups : sequence of str, optional
            Evaluate only these groups (default all).
        error : bool
            Also estimate the surrogate's own error: ``result.error[group]`` is the
            half-width of its 90 % band around each output (same shape and unit). Needs a
            surrogate built with an error model (``has_error_model``).

        Returns
        -------
        Prediction
            group -> array of the group's shape (with a leading point axis for arrays of
            points), in the group's unit.
        """
        x, single = self._points(params, check)
        if error and not self.has_error_model:
            raise ValueError("this surrogate has no error model (the paper's OLS surrogates "
                             "do not); build one with `python -m model surrogate build`")
        psi = self.basis.evaluate(x)
        # One point is a chain of matrix-vector products of a few million multiply-adds:
        # numpy's own einsum loop runs them on one core in ~2 ms, where a threaded BLAS
        # gemv stalls (tens of ms) whenever the other cores are busy (a server, an ensemble).
        # Several points are real matrix products: BLAS.
        if len(x) == 1:
            z = np.einsum("kp,pr->kr", psi, self._coef_all)
        else:
            z = psi @ self._coef_all
        parts = np.split(z.astype(np.float32), self._splits, axis=1)
        out, err = {}, {}
        weights: dict[int, NDArray[np.float64]] = {}  # error-model basis values, per basis
        for (name, g), zg in zip(self._groups.items(), parts, strict=True):
            if groups is not None and name not in groups:
                continue
            # the mode product in single precision (the modes are stored so; 1e-7 relative)
            modes = self._modes32[name]
            y = (np.einsum("kr,rm->km", zg, modes) if len(x) == 1 else zg @ modes
                 ).astype(np.float64)
            y += g.offset
            base = self._base_values(g, x)
            y = g.transform.inverse(y, base)
            shape = tuple(self.layout[name]["shape"])
            out[name] = y[0].reshape(shape) if single else y.reshape(len(x), *shape)
            if error:
                assert g.error is not None
                key = id(g.error.basis)
                if key not in weights:
                    weights[key] = g.error.basis.evaluate(x)
                e = g.error.half_width(x, weights[key]) * g.transform.slope(y, base)
                err[name] = e[0].reshape(shape) if single else e.reshape(len(x), *shape)
        return Prediction(out, self.layout, err if error else None)

    def predict_columns(self, x: NDArray[np.float64],
                        columns: Mapping[str, Sequence[tuple[int, int]]], *, error: bool = False
                        ) -> tuple[dict[str, NDArray[np.float64]],
                                   dict[str, NDArray[np.float64]] | None]:
        """Some outputs at one point, without the input checks of :meth:`predict`.

        Only the named column ranges of each group's flattened outputs are reconstructed
        from its POD modes (the dashboard's view of one vessel and one tree is about a
        fifth of the outputs, and the mode products are most of a prediction's cost). The
        products go through BLAS: run it with one thread in a server process (``python -m
        app`` does), where threads waiting on busy cores stall a small product.

        Parameters
        ----------
        x : ndarray (d,)
            One point in the order ``names`` (inside the bounds: not checked).
        columns : mapping group -> sequence of (start, stop)
            Ranges of flat indices into each group's outputs (C order of
            ``layout[group]['shape']``); contiguous ranges are read from the modes in place.
        error : bool
            Also return the half-widths of the 90 % error band (``has_error_model``).

        Returns
        -------
        values, errors : dict group -> ndarray
            The ranges' outputs one after the other, in the group's unit; ``errors`` is None
            unless asked for.
        """
        x = np.asarray(x, dtype=np.float64).reshape(1, -1)
        psi = self.basis.evaluate(x)
        z = (psi[0] @ self._coef_all).astype(np.float32)
        parts = dict(zip(self._groups, np.split(z, self._splits), strict=True))
        values: dict[str, NDArray[np.float64]] = {}
        errors: dict[str, NDArray[np.float64]] = {}
        weights: dict[int, NDArray[np.float64]] = {}
        for name, ranges in columns.items():
            g = self._groups[name]
            modes, zg = self._modes32[name], parts[name]
            y = np.concatenate([zg @ modes[:, a:b] + g.offset[a:b] for a, b in ranges])[None, :]
            base = self._base_values(g, x)
            y = g.transform.inverse(y.astype(np.float64), base)
            values[name] = y[0]
            if error:
                if g.error is None:
                    raise ValueError("this surrogate has no error model")
                key = id(g.error.basis)
                if key not in weights:
                    weights[key] = g.error.basis.evaluate(x)
                w = float(np.exp(np.clip(weights[key] @ g.error.coef, -20.0, 20.0))[0])
                sigma = np.concatenate([g.error.sigma[a:b] for a, b in ranges])
                errors[name] = (g.error.z90 * w * sigma.astype(np.float64)
                                * g.transform.slope(y, base)[0])
        return values, (errors if error else None)

    # --- statistics and sensitivity ---------------------------------------------------

    def pce(self, group: str, **selection: Any) -> PCE:
        """The exact per-output PCE of a group (or of a selection of it, e.g. vessel='MPA').

        Returns
        -------
        PCE
            Outputs of the group's shape without the selected dims (``output_layout`` has
            one group of that name), so all of :class:`~model.uq.pce.PCE` applies. Its
            coefficients are on this surrogate's basis (``basis``); for transformed inputs
            use them for statistics, and :meth:`predict` for values.

        Raises
        ------
        ValueError
            For a group with an output transform (its outputs are not a polynomial; use
            :meth:`sobol`, :meth:`generalized`, ``mean`` and ``sd``, which sample).
        """
        g = self._groups[group]
        if not g.transform.identity:
            raise ValueError(f"group {group!r} is fitted as {g.transform.kind}(y + "
                             f"{g.transform.shift:g}): it has no PCE in its own units; "
                             "sobol(), generalized(), mean and sd sample it instead")
        index, kept, coords = self._selection(group, selection)
        spec = self.layout[group]
        coef = g.coef @ g.modes[:, index.ravel()]
        coef[0] += g.offset[index.ravel()]
        layout = {group: {"dims": kept, "shape": list(index.shape), "unit": spec.get("unit"),
                          "coords": {d: coords[d] for d in kept if d in coords}}}
        return PCE(self._alpha, coef, self.bounds, self.names, layout)

    def _statistics(self) -> None:
        mean, sd = {}, {}
        const = np.flatnonzero(~self._alpha.any(axis=1))[0]
        for name, g in self._groups.items():
            shape = tuple(self.layout[name]["shape"])
            if not g.transform.identity:
                m, v = self._sampled_stats.get(name) or self._sample_statistics(name)
                mean[name], sd[name] = m.reshape(shape), v.reshape(shape)
                continue
            mean[name] = (g.offset + g.coef[const] @ g.modes).reshape(shape)
            rest = np.delete(g.coef, const, axis=0)
            # Var = sum_alpha (rest @ modes)^2 = diag(modes^T (rest^T rest) modes)
            gram = rest.T @ rest
            var = np.einsum("ij,ik,kj->j", g.modes, gram, g.modes, optimize=True)
            sd[name] = np.sqrt(np.maximum(var, 0.0)).reshape(shape)
        self._mean = Prediction(mean, self.layout)
        self._sd = Prediction(sd, self.layout)

    # --- sampled statistics (groups with an output transform) -------------------------

    def _modal_samples(self, group: str, x: NDArray[np.float64], chunk: int = 8192
                       ) -> NDArray[np.float32]:
        """Modal coordinates (k, r_g) of a group at k points, in chunks."""
        g = self._groups[group]
        out = np.empty((len(x), g.coef.shape[1]), dtype=np.float32)
        for i in range(0, len(x), chunk):
            out[i:i + chunk] = self.basis.evaluate(x[i:i + chunk]) @ g.coef
        return out

    def _sample_statistics(self, group: str, n: int = STAT_SAMPLES
                           ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Prior mean and sd of a transformed group by scrambled-Sobol' QMC (n points)."""
        from scipy.stats import qmc

        g = self._groups[group]
        u = qmc.Sobol(len(self.names), scramble=True, seed=STAT_SEED).random(n)
        x = self._lower + u * (self._upper - self._lower)
        z = self._modal_samples(group, x)
        s1 = np.zeros(g.offset.size)
        s2 = np.zeros(g.offset.size)
        for i in range(0, n, 1024):
            y = g.transform.inverse(z[i:i + 1024].astype(np.float64) @ g.modes + g.offset,
                                    self._base_values(g, x[i:i + 1024]))
            s1 += y.sum(axis=0)
            s2 += (y * y).sum(axis=0)
        m = s1 / n
        v = np.maximum(s2 / n - m * m, 0.0) * n / (n - 1)
        self._sampled_stats[group] = (m, np.sqrt(v))
        return self._sampled_stats[group]

    def _pick_freeze_partials(self, group: str, index: NDArray[np.int64]
                              ) -> tuple[NDArray, NDArray, NDArray]:
        """Sampled partial variances ``(D_i, D_Ti, V)`` of selected outputs of a group.

        Pick-freeze on scrambled Sobol' points (A, B and A with column i from B, N =
        :data:`SOBOL_SAMPLES` each): ``D_i = mean(f_B (f_ABi - f_A))`` (Saltelli et al.
        2010), ``D_Ti = mean((f_A - f_ABi)^2) / 2`` (Jansen 1999), ``V`` the variance of
        ``f_A`` and ``f_B`` together. The modal coordinates at the points are computed once
        per group and reused for every selection.
        """
        from scipy.stats import qmc

        g = self._groups[group]
        if group not in self._pick_freeze:
            d = len(self.names)
            n = SOBOL_SAMPLES
            ab = qmc.Sobol(2 * d, scramble=True, seed=STAT_SEED).random(n)
            a = self._lower + ab[:, :d] * (self._upper - self._lower)
            b = self._lower + ab[:, d:] * (self._upper - self._lower)
            pts = [a, b]
            for i in range(d):
                abi = a.copy()
                abi[:, i] = b[:, i]
                pts.append(abi)
            pts = np.concatenate(pts)
            z = self._modal_samples(group, pts)
            base = self._base_values(g, pts)
            self._pick_freeze[group] = (z.reshape(d + 2, n, -1),
                                        None if base is None else base.reshape(d + 2, n))
        z, base = self._pick_freeze[group]
        z = z.astype(np.float64)
        flat = index.ravel()
        d = len(self.names)
        var = np.empty(flat.size)
        first = np.empty((d, flat.size))
        total = np.empty((d, flat.size))
        for j in range(0, flat.size, 64):  # (d + 2) N x 64 outputs at a time
            cols = flat[j:j + 64]
            f = g.transform.inverse(np.einsum("snr,rm->snm", z, g.modes[:, cols])
                                    + g.offset[cols], base)
            fa, fb, fab = f[0], f[1], f[2:]
            var[j:j + 64] = np.concatenate([fa, fb]).var(axis=0, ddof=1)
            first[:, j:j + 64] = np.mean(fb[None] * (fab - fa[None]), axis=1)
            total[:, j:j + 64] = 0.5 * np.mean((fa[None] - fab) ** 2, axis=1)
        shape = index.shape
        return (first.reshape(-1, *shape), total.reshape(-1, *shape), var.reshape(shape))

    def _selection(self, group: str, selection: Mapping[str, Any]
                   ) -> tuple[NDArray[np.int64], list[str], dict[str, Any]]:
        spec = self.layout[group]
        g = self._groups[group]
        index = np.arange(g.offset.size).reshape(spec["shape"])
        dims = list(spec["dims"])
        take: list[Any] = [slice(None)] * len(dims)
        coords = dict(spec.get("coords", {}))
        for dim, label in selection.items():
            if dim not in dims:
                raise ValueError(f"group {group!r} has no dimension {dim!r} (dims {dims})")
            ax = dims.index(dim)
            take[ax] = (self.index(dim, label, group) if dim in coords else int(label))
        index = index[tuple(take)]
        kept = [d for d, t in zip(dims, take, strict=True) if isinstance(t, slice)]
        return index, kept, coords

    @property
    def mean(self) -> Prediction:
        """Prior mean of every output (uniform priors on ``bounds``)."""
        if self._mean is None:
            self._statistics()
        assert self._mean is not None
        return self._mean

    @property
    def sd(self) -> Prediction:
        """Prior standard deviation of every output."""
        if self._sd is None:
            self._statistics()
        assert self._sd is not None
        return self._sd

    def sobol(self, group: str, **selection: Any) -> tuple[NDArray, NDArray]:
        """First-order and total Sobol' indices of a group's outputs, each (8,) + shape.

        Exact from the coefficients for an untransformed group; sampled (pick-freeze,
        :meth:`_pick_freeze_partials`) for a group with an output transform.
        """
        if not self._groups[group].transform.identity:
            index, _, _ = self._selection(group, selection)
            first, total, var = self._pick_freeze_partials(group, index)
            with np.errstate(invalid="ignore", divide="ignore"):
                flat = var > 0
                s1 = np.where(flat, first / np.where(flat, var, 1.0), 0.0)
                st = np.where(flat, total / np.where(flat, var, 1.0), 0.0)
            return np.clip(s1, 0.0, 1.0), np.clip(st, 0.0, 1.0)
        p = self.pce(group, **selection)
        shape = tuple(p.output_layout[group]["shape"])
        return (p.first_order().reshape(len(self.names), *shape),
                p.total_order().reshape(len(self.names), *shape))

    def generalized(self, group: str, axis: str = "time", **selection: Any):
        """Generalized Sobol' indices over one dim (paper eq. 30), e.g. time per vessel.

        Returns
        -------
        GeneralizedIndices
            ``first`` and ``total`` of shape (8,) + the remaining dims.
        """
        if not self._groups[group].transform.identity:
            from .sensitivity import generalized_indices

            key = (group, axis, str(selection.get("vessel")))
            if set(selection) == {"vessel"} and key in self._generalized_cache:
                return self._generalized_cache[key]
            index, kept, coords = self._selection(group, selection)
            if axis not in kept:
                raise ValueError(f"axis {axis!r} is not a remaining dimension of {group!r} "
                                 f"(dims {kept})")
            first, total, var = self._pick_freeze_partials(group, index)
            coord = coords.get(axis)
            coordinate = (np.asarray(coord, dtype=np.float64) if coord is not None and all(
                isinstance(c, int | float) for c in coord) else None)
            result = generalized_indices(np.maximum(first, 0.0), total, var,
                                         axis=kept.index(axis), coordinate=coordinate)
            if set(selection) == {"vessel"}:
                self._generalized_cache[key] = result
            return result

        p = self.pce(group, **selection)
        coord = p.output_layout[group]["coords"].get(axis)
        coordinate = None
        if coord is not None and all(isinstance(c, int | float) for c in coord):
            coordinate = np.asarray(coord, dtype=np.float64)
        return p.generalized(group, axis=axis, coordinate=coordinate)

    def _vessel_time_indices(self, group: str) -> tuple[NDArray, NDArray] | None:
        """Sampled generalized indices over time of every vessel of a transformed group,
        stacked (vessels, d, ...), for shipping (the dashboard reads them instantly)."""
        spec = self.layout[group]
        if "vessel" not in spec["dims"] or "time" not in spec["dims"]:
            return None
        vessels = spec["coords"]["vessel"]
        out = [self.generalized(group, axis="time", vessel=v) for v in vessels]
        return (np.stack([np.asarray(g.first) for g in out]),
                np.stack([np.asarray(g.total) for g in out]))

    # --- persistence ------------------------------------------------------------------

    def save(self, directory: str | Path) -> Path:
        """Write ``surrogate.npz`` and metadata.json.

        The POD modes (orthonormal rows, entries of magnitude <= 1) are stored in float16
        (relative rounding 5e-4 of each entry, far below the 1 % POD tolerance and the PCE
        error; it halves the files), as two byte planes that compress better, offsets and
        coefficients in float32. Validation errors
        should be measured on the loaded copy (as :func:`model.uq.study.run_study` does).
        """
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, np.ndarray] = {
            "multi_indices": self._alpha.astype(np.int8),
            "lower": self._lower, "upper": self._upper,
        }
        transforms, errors = {}, {}
        for name, g in self._groups.items():
            arrays[f"{name}__offset"] = g.offset.astype(np.float32)
            # float16 bits split into high and low byte planes: the exponent bytes then
            # deflate well (lossless; 20 % smaller files than the plain float16 array)
            bits = np.ascontiguousarray(g.modes, dtype=np.float16).view(np.uint16)
            arrays[f"{name}__modes_hi"] = (bits >> 8).astype(np.uint8)
            arrays[f"{name}__modes_lo"] = (bits & 0xFF).astype(np.uint8)
            arrays[f"{name}__coef"] = g.coef.astype(np.float32)
            if not g.transform.identity:
                transforms[name] = g.transform.as_dict()
                m, v = self._sampled_stats.get(name) or self._sample_statistics(name)
                arrays[f"{name}__mean"] = m.astype(np.float32)
                arrays[f"{name}__sd"] = v.astype(np.float32)
                gen = self._vessel_time_indices(name)
                if gen is not None:
                    arrays[f"{name}__gen_time_first"] = gen[0].astype(np.float32)
                    arrays[f"{name}__gen_time_total"] = gen[1].astype(np.float32)
            if g.error is not None:
                arrays[f"{name}__err_sigma"] = np.asarray(g.error.sigma, dtype=np.float32)
                arrays[f"{name}__err_coef"] = g.error.coef.astype(np.float64)
                arrays[f"{name}__err_alpha"] = g.error.basis.multi_indices.astype(np.int8)
                errors[name] = {"z90": float(g.error.z90)}
        meta = dict(self.metadata)
        meta["format"] = SURROGATE_FORMAT
        meta["input_maps"] = dict(self.input_maps)
        if transforms:
            meta["output_transforms"] = transforms
        if errors:
            meta["error_model"] = errors
        meta["names"] = list(self.names)
        meta["bounds"] = {k: list(v) for k, v in self.bounds.items()}
        meta["degree"] = self.degree
        meta["ranks"] = self.ranks
        meta["layout"] = self.layout
        tmp = directory / f".{_ARRAYS}.tmp"
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)
        tmp.replace(directory / _ARRAYS)
        text = json.dumps(meta, indent=1, sort_keys=False, default=_json_default)
        (directory / _METADATA).write_text(text + "\n")
        self.metadata = meta
        return directory


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON-serialisable")


def _modes_from(arrays: Mapping[str, np.ndarray], name: str) -> NDArray[np.float32]:
    """A group's POD modes from a saved file: plain float16, or its two byte planes."""
    if f"{name}__modes" in arrays:
        return arrays[f"{name}__modes"].astype(np.float32)
    bits = (arrays[f"{name}__modes_hi"].astype(np.uint16) << 8) | arrays[f"{name}__modes_lo"]
    return bits.view(np.float16).astype(np.float32)


def load_surrogate(preset: str | Path = "corrected", *, fidelity: str = "auto"):
    """Load a surrogate: a shipped one by preset name, or any saved directory.

    Parameters
    ----------
    preset : str or Path
        ``'corrected'`` or ``'reference'`` (``assets/surrogates/<preset>``), or a directory
        written by :meth:`Surrogate.save`.
    fidelity : {'auto', 'direct', 'multi'}
        ``'auto'``: the :class:`~model.uq.multifidelity.MultiFidelitySurrogate` where the
        directory holds one (``multifidelity/``: the linear model plus a PCE of the solver's
        departure from it; tens of ms a point, and far more accurate), else the direct
        surrogate; ``'direct'``: the direct POD + PCE (microseconds a point: for sampling
        many points, e.g. in calibration); ``'multi'``: the multi-fidelity one or an error.

    Raises
    ------
    FileNotFoundError
        If there is no surrogate there (naming what exists).
    """
    if fidelity not in ("auto", "direct", "multi"):
        raise ValueError(f"fidelity = {fidelity!r} must be 'auto', 'direct' or 'multi'")
    path = Path(preset)
    if not (path / _METADATA).exists():
        path = surrogate_dir(str(preset))
    if not (path / _METADATA).exists():
        shipped = sorted(p.name for p in surrogate_dir("").glob("*") if (p / _METADATA).exists())
        raise FileNotFoundError(f"no surrogate {preset!r}: {path} has no {_METADATA}; shipped "
                                f"surrogates: {', '.join(shipped) or 'none'}")
    if fidelity != "direct":
        if (path / LOW_FIDELITY_DIR / _METADATA).exists():
            return MultiFidelitySurrogate.load(path)
        if fidelity == "multi":
            raise FileNotFoundError(f"{path} holds no multi-fidelity surrogate "
                                    f"({LOW_FIDELITY_DIR}/)")
    meta = json.loads((path / _METADATA).read_text())
    if meta.get("format") != SURROGATE_FORMAT:
        raise ValueError(f"{path} holds format {meta.get('format')!r}, not {SURROGATE_FORMAT}")
    with np.load(path / _ARRAYS, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    bounds = {k: tuple(v) for k, v in meta["bounds"].items()}
    maps = meta.get("input_maps", {})
    transforms = meta.get("output_transforms", {})
    groups, stats = {}, {}
    err_bases: dict[bytes, TensorBasis] = {}  # one object per distinct basis (shared values)
    for name in meta["layout"]:
        transform = OutputTransform(**transforms.get(name, {}))
        error = None
        if f"{name}__err_sigma" in arrays:
            err_alpha = arrays[f"{name}__err_alpha"].astype(np.int64)
            basis = err_bases.setdefault(err_alpha.tobytes(), TensorBasis.from_maps(
                maps, bounds, err_alpha))
            error = ErrorModel(arrays[f"{name}__err_sigma"].astype(np.float32), basis,
                               arrays[f"{name}__err_coef"].astype(np.float64),
                               float(meta["error_model"][name]["z90"]))
        if not transform.identity:
            stats[name] = (arrays[f"{name}__mean"], arrays[f"{name}__sd"])
        groups[name] = _Group(
            offset=arrays[f"{name}__offset"].astype(np.float64),
            # float16 on disk: float32 holds them exactly (and is what predict multiplies)
            modes=_modes_from(arrays, name),
            coef=arrays[f"{name}__coef"].astype(np.float64),
            transform=transform, error=error,
        )
    sur = Surrogate(arrays["multi_indices"].astype(np.int64), bounds, groups, meta["layout"],
                    meta, input_maps=maps, statistics=stats)
    from .error_modes import load_error_modes

    sur.error_modes, sur.error_modes_info = load_error_modes(path)
    from .sensitivity import GeneralizedIndices

    for name in transforms:
        if f"{name}__gen_time_first" in arrays:
            first = arrays[f"{name}__gen_time_first"].astype(np.float64)
            total = arrays[f"{name}__gen_time_total"].astype(np.float64)
            for i, v in enumerate(meta["layout"][name]["coords"]["vessel"]):
                sur._generalized_cache[(name, "time", str(v))] = GeneralizedIndices(first[i],
                                                                                  total[i])
    return sur


# --------------------------------------------------------------------------- building


def _pod(y: NDArray[np.float64], tol: float, max_rank: int | None
         ) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Training mean, kept modes (r, m) and the relative RMS error they leave."""
    mu = y.mean(axis=0)
    dev = y - mu
    total = float(np.einsum("ij,ij->", dev, dev))
    if total == 0.0:
        return mu, np.zeros((0, y.shape[1])), 0.0
    # the Gram matrix route: (n, n) eigenproblem, cheaper than SVD for m >> n
    if y.shape[1] > y.shape[0]:
        gram = dev @ dev.T
        w, u = np.linalg.eigh(gram)
        order = np.argsort(w)[::-1]
        w = np.maximum(w[order], 0.0)
        u = u[:, order]
    else:
        _, s, vt = np.linalg.svd(dev, full_matrices=False)
        w = s * s
    left = total - np.cumsum(w)
    r = int(np.searchsorted(-left, -(tol * tol) * total) + 1)
    r = min(r, w.size)
    if max_rank is not None:
        r = min(r, max_rank)
    if y.shape[1] > y.shape[0]:
        s = np.sqrt(w[:r])
        keep = s > 0
        modes = (u[:, :r][:, keep].T @ dev) / s[keep][:, None]
    else:
        modes = vt[:r]
    err = float(np.sqrt(max(total - np.sum(w[:r]), 0.0) / total))
    return mu, modes, err


def build_surrogate(
    X: ArrayLike,
    records: Mapping[str, ArrayLike],
    degree: int,
    *,
    bounds: Mapping[str, Sequence[float]] | None = None,
    layout: Mapping[str, Any] | None = None,
    pod_tol: float = POD_TOL,
    max_rank: int | None = None,
    metadata: Mapping[str, Any] | None = None,
) -> Surrogate:
    """Fit a POD-compressed PCE surrogate to training records.

    Parameters
    ----------
    X : array_like, (n, 8)
        Training inputs, columns in the order of ``bounds``. [parameter units]
    records : mapping group -> array (n, ...)
        Stacked records (:func:`model.uq.ensemble.load_ensemble`).
    degree : int
        Total degree of the Legendre basis.
    bounds : mapping, optional
        The priors (default: Table 2, :func:`model.params.bounds`).
    layout : mapping, optional
        Output layout of the groups (default :func:`record_output_layout`).
    pod_tol : float
        Relative RMS reconstruction error allowed per group (module docstring).
    max_rank : int, optional
        Cap on the modes of a group.
    metadata : mapping, optional
        Stored with the surrogate; ``compression`` (per-group rank and POD error) is added.
    """
    bounds = {k: tuple(v) for k, v in (prior_bounds() if bounds is None else bounds).items()}
    if layout is None:
        layout = record_output_layout()
    X = np.asarray(X, dtype=np.float64)
    groups: dict[str, _Group] = {}
    compression = {}
    alpha = None
    for name, arr in records.items():
        if name not in layout:
            raise ValueError(f"record group {name!r} is not in the output layout")
        y = np.asarray(arr, dtype=np.float64).reshape(len(X), -1)
        mu, modes, err = _pod(y, pod_tol, max_rank)
        z = (y - mu) @ modes.T if modes.shape[0] else np.zeros((len(X), 1))
        pce = fit_pce(X, z, bounds, degree, names=list(bounds))
        if modes.shape[0] == 0:
            modes = np.zeros((1, y.shape[1]))
        alpha = pce.multi_indices
        groups[name] = _Group(offset=mu, modes=modes, coef=np.array(pce.coefficients))
        compression[name] = {"rank": int(modes.shape[0]), "pod_relative_rms": err}
    assert alpha is not None
    meta = dict(metadata or {})
    meta["compression"] = compression
    meta.setdefault("created", _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"))
    meta["n_train"] = int(len(X))
    return Surrogate(alpha, bounds, groups, dict(layout), meta)


def pod_errors(surrogate: Surrogate, records: Mapping[str, ArrayLike]) -> dict[str, float]:
    """The compression's share of the error: relative RMS error of held-out records projected
    onto each group's kept POD modes (RMS of the residual over the RMS deviation of the records
    from the training mean)."""
    out = {}
    for name, arr in records.items():
        g = surrogate._groups[name]
        y = np.asarray(arr, dtype=np.float64).reshape(len(arr), -1) - g.offset
        q, _ = np.linalg.qr(g.modes.T.astype(np.float64))
        res = y - (y @ q) @ q.T
        den = float(np.sum(y * y))
        out[name] = math.sqrt(float(np.sum(res * res)) / den) if den > 0 else 0.0
    return out


def group_errors(surrogate: Surrogate, X: ArrayLike, records: Mapping[str, ArrayLike]
                 ) -> dict[str, dict[str, float]]:
    """Validation error of every group on held-out runs.

    Returns
    -------
    dict group -> {'mse', 'rmse', 'relative', 'relative_rms'}
        ``mse`` is the mean over runs and outputs of the squared error [unit^2];
        ``relative`` the summed squared error over the summed squared deviation of the
        held-out outputs from their mean (1 - R^2 of the group); ``relative_rms`` the RMS
        error over the RMS of the held-out values.
    """
    X = np.asarray(X, dtype=np.float64)
    pred = surrogate.predict(X, check=False, groups=list(records))
    out = {}
    for name, arr in records.items():
        y = np.asarray(arr, dtype=np.float64).reshape(len(X), -1)
        p = pred[name].reshape(len(X), -1)
        sq = float(np.mean((p - y) ** 2))
        dev = float(np.mean((y - y.mean(axis=0)) ** 2))
        ms = float(np.mean(y ** 2))
        out[name] = {"mse": sq, "rmse": math.sqrt(sq),
                     "relative": sq / dev if dev > 0 else float("nan"),
                     "relative_rms": math.sqrt(sq / ms) if ms > 0 else float("nan")}
    return out


# --------------------------------------------------------------------------- multi-fidelity

#: Subdirectory of a surrogate directory that holds a multi-fidelity surrogate's delta
#: (:mod:`model.uq.multifidelity`).
LOW_FIDELITY_DIR = "multifidelity"


def _linear_model(spec: Mapping[str, Any]):
    from ..linear_model import LinearModel

    if spec.get("model") != "linear":
        raise ValueError(f"unknown low-fidelity model {spec.get('model')!r}")
    return LinearModel(spec["preset"], n_harmonics=int(spec["n_harmonics"]),
                       inflow=spec.get("inflow", "reconstructed"))


class MultiFidelitySurrogate:
    """The linear model plus a POD + PCE of ``solver - linear`` (module docstring).

    Parameters
    ----------
    delta : Surrogate
        Fitted to ``solver - linear`` (identity output transforms), with
        ``metadata['low_fidelity']`` naming the linear model's set-up.
    direct : Surrogate
        The direct surrogate of the same inputs and groups: prior statistics and Sobol'
        indices, and the fast path for sampling many points.
    """

    def __init__(self, delta: Surrogate, direct: Surrogate) -> None:
        if tuple(delta.names) != tuple(direct.names):
            raise ValueError(f"delta inputs {delta.names} differ from direct {direct.names}")
        spec = delta.metadata.get("low_fidelity")
        if not spec:
            raise ValueError("the delta surrogate names no low-fidelity model")
        self.delta = delta
        self.direct = direct
        self.low_fidelity = dict(spec)
        self._model = None
        #: the directory it was loaded from (None if built in memory)
        self.path: Path | None = None
        self.names = delta.names
        self.bounds = delta.bounds
        self.layout = delta.layout
        self.input_maps = delta.input_maps
        #: metadata of the delta (its test-set accuracy under ``test``), with the direct
        #: surrogate's under ``direct``
        self.metadata = {**delta.metadata, "direct": direct.metadata}

    # --- what the direct surrogate answers ------------------------------------------

    @property
    def preset(self) -> str | None:
        return self.delta.preset

    @property
    def groups(self) -> tuple[str, ...]:
        return self.delta.groups

    @property
    def has_error_model(self) -> bool:
        return self.delta.has_error_model

    @property
    def degree(self) -> int:
        return self.delta.degree

    @property
    def ranks(self) -> dict[str, int]:
        return self.delta.ranks

    def nominal(self) -> dict[str, float]:
        return self.delta.nominal()

    def index(self, dim: str, label: Any, group: str = "pressure") -> int:
        return self.delta.index(dim, label, group)

    def transform(self, group: str):
        return self.direct.transform(group)

    @property
    def mean(self) -> Prediction:
        """Prior mean of every output (the direct surrogate's)."""
        return self.direct.mean

    @property
    def sd(self) -> Prediction:
        """Prior standard deviation of every output (the direct surrogate's)."""
        return self.direct.sd

    def sobol(self, group: str, **selection: Any):
        """First-order and total Sobol' indices (the direct surrogate's)."""
        return self.direct.sobol(group, **selection)

    def generalized(self, group: str, axis: str = "time", **selection: Any):
        """Generalized Sobol' indices (the direct surrogate's)."""
        return self.direct.generalized(group, axis=axis, **selection)

    def pce(self, group: str, **selection: Any):
        """The direct surrogate's PCE of a group (statistics; :meth:`predict` for values)."""
        return self.direct.pce(group, **selection)

    def __repr__(self) -> str:
        return (f"MultiFidelitySurrogate(preset={self.preset!r}, low_fidelity="
                f"{self.low_fidelity.get('model')!r}, delta={self.delta!r})")

    # --- predictions ----------------------------------------------------------------

    @property
    def model(self):
        """The low-fidelity (linear) model, built on first use."""
        if self._model is None:
            self._model = _linear_model(self.low_fidelity)
        return self._model

    def low_fidelity_record(self, x: Iterable[float], trees: Sequence[int] | None = None,
                            alongside: Callable[[], object] | None = None
                            ) -> dict[str, np.ndarray]:
        """The linear model's record at one point (in the order ``names``); ``trees``: only
        these trees' distal profiles (the others NaN); ``alongside``: work run in the linear
        model's helper thread while it solves (:meth:`model.linear_model.LinearModel.record`)."""
        point = dict(zip(self.names, (float(v) for v in x), strict=True))
        return self.model.record(point, trees=trees, alongside=alongside,
                                 allow_outside_prior=True)

    def predict(self, params: Any, *, check: bool = True,
                groups: Sequence[str] | None = None, error: bool = False,
                low_fidelity: Mapping[str, NDArray] | None = None) -> Prediction:
        """All outputs at one or several points (as :meth:`Surrogate.predict`).

        ``low_fidelity``: the linear model's records at the points, when already computed
        (group -> (k, ...), e.g. by :func:`low_fidelity_records` in parallel); otherwise
        they are computed here, one point after the other (tens of ms each).
        """
        x, single = self.delta._points(params, check)
        box: dict[str, Prediction] = {}

        def delta():
            box["pred"] = self.delta.predict(x, check=False, groups=groups, error=error)

        if low_fidelity is not None:
            delta()
            lf = {k: np.asarray(low_fidelity[k]).reshape((len(x),) + box["pred"][k].shape[1:])
                  for k in box["pred"]}
        else:
            if len(x) == 1:  # the delta's PCE in the linear model's helper, while it solves
                recs = [self.low_fidelity_record(x[0], alongside=delta)]
            else:
                delta()
                recs = [self.low_fidelity_record(row) for row in x]
            lf = {k: np.stack([r[k] for r in recs]) for k in box["pred"]}
        pred = box["pred"]
        names = list(pred)
        values = {k: pred[k] + lf[k].astype(np.float64) for k in names}
        errors = None if pred.error is None else dict(pred.error)
        if single:
            values = {k: v[0] for k, v in values.items()}
            if errors is not None:
                errors = {k: v[0] for k, v in errors.items()}
        return Prediction(values, {k: self.layout[k] for k in names}, errors)

    def predict_columns(self, x: NDArray[np.float64],
                        columns: Mapping[str, Sequence[tuple[int, int]]], *,
                        error: bool = False):
        """Some outputs at one point (as :meth:`Surrogate.predict_columns`)."""
        box: dict[str, tuple] = {}

        def delta():  # in the linear model's helper thread, while it solves
            box["delta"] = self.delta.predict_columns(x, columns, error=error)

        # march only the trees whose distal profiles are asked for (a dashboard shows one)
        trees: set[int] = set()
        for name, ranges in columns.items():
            shape = self.layout[name]["shape"]
            if self.layout[name]["dims"][0] == "tree":
                per_tree = int(np.prod(shape[1:]))
                for a, b in ranges:
                    trees.update(range(a // per_tree, (b - 1) // per_tree + 1))
        lf = self.low_fidelity_record(np.asarray(x, dtype=np.float64).ravel(),
                                      trees=sorted(trees), alongside=delta)
        values, errors = box["delta"]
        for name, ranges in columns.items():
            flat = lf[name].reshape(-1).astype(np.float64)
            values[name] = values[name] + np.concatenate([flat[a:b] for a, b in ranges])
        return values, errors

    # --- persistence ----------------------------------------------------------------

    def save(self, directory: str | Path) -> Path:
        """Save the direct surrogate to ``directory`` and the delta to its
        ``multifidelity/`` subdirectory."""
        directory = Path(directory)
        self.direct.save(directory)
        self.delta.save(directory / LOW_FIDELITY_DIR)
        return directory

    @staticmethod
    def load(directory: str | Path) -> MultiFidelitySurrogate:
        directory = Path(directory)
        mf = MultiFidelitySurrogate(load_surrogate(directory / LOW_FIDELITY_DIR,
                                                     fidelity="direct"),
                                      load_surrogate(directory, fidelity="direct"))
        mf.path = directory
        return mf
