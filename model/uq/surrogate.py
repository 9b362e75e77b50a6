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
import json
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import io
from ..params import ModelParameters
from ..params import bounds as prior_bounds
from ..params import nominal as nominal_params
from .basis import evaluate_basis, to_reference
from .pce import PCE, fit_pce

__all__ = [
    "SURROGATE_FORMAT",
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

    def __init__(self, arrays: dict[str, NDArray[np.float64]], layout: dict[str, Any]):
        self._arrays = arrays
        self.layout = layout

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
class _Group:
    offset: NDArray[np.float64]  # (m_g,) training mean
    modes: NDArray[np.floating]  # (r_g, m_g) POD modes (rows); float32 when loaded
    coef: NDArray[np.float64]  # (P, r_g) PCE coefficients of the modal coordinates


class Surrogate:
    """POD-compressed PCEs of all record groups on one basis (see the module docstring).

    Built by :func:`build_surrogate` or :func:`load_surrogate`. Attributes: ``names`` (the
    eight inputs), ``bounds`` (their uniform priors), ``degree``, ``layout`` (groups),
    ``metadata`` (preset, sizes, validation, settings, ...).
    """

    def __init__(self, multi_indices: NDArray[np.int64], bounds: Mapping[str, Sequence[float]],
                 groups: dict[str, _Group], layout: dict[str, Any],
                 metadata: dict[str, Any] | None = None):
        self._alpha = np.asarray(multi_indices, dtype=np.int64)
        self.names: tuple[str, ...] = tuple(bounds)
        self.bounds = {k: (float(v[0]), float(v[1])) for k, v in bounds.items()}
        self._lower = np.array([b[0] for b in self.bounds.values()])
        self._upper = np.array([b[1] for b in self.bounds.values()])
        self._groups = groups
        self.layout = {k: layout[k] for k in groups}
        self.metadata = dict(metadata or {})
        self.degree = int(self._alpha.sum(axis=1).max())
        self._coef_all = np.concatenate([g.coef for g in groups.values()], axis=1)
        splits = np.cumsum([g.coef.shape[1] for g in groups.values()])[:-1]
        self._splits = splits
        self._modes32 = {k: np.ascontiguousarray(g.modes, dtype=np.float32)
                         for k, g in groups.items()}
        self._mean: Prediction | None = None
        self._sd: Prediction | None = None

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

    def __repr__(self) -> str:
        m = sum(math.prod(s["shape"]) for s in self.layout.values())
        return (f"Surrogate(preset={self.preset!r}, degree={self.degree}, terms={self.n_terms}, "
                f"outputs={m}, modes={sum(self.ranks.values())})")

    def nominal(self) -> dict[str, float]:
        """The nominal parameter point (Table 2), a mapping accepted by :meth:`predict`."""
        nom = nominal_params()
        return {k: float(nom[k]) for k in self.names}

    def index(self, dim: str, label: Any, group: str = "pressure") -> int:
        """Position of a coordinate label (e.g. ``index('vessel', 'MPA')``)."""
        labels = self.layout[group]["coords"][dim]
        try:
            return labels.index(label)
        except ValueError:
            raise ValueError(f"{label!r} is not a {dim!r}; choose from {labels}") from None

    # --- evaluation -------------------------------------------------------------------

    def _points(self, params: Any, check: bool) -> tuple[NDArray[np.float64], bool]:
        if isinstance(params, ModelParameters):
            params = params.as_dict()
        if isinstance(params, Mapping):
            unknown = sorted(set(params) - set(self.names))
            missing = [k for k in self.names if k not in params]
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
                groups: Sequence[str] | None = None) -> Prediction:
        """All outputs at one or several points.

        Parameters
        ----------
        params : mapping name -> value, ModelParameters, or array (k, 8) / (8,)
            Parameter values [units of ``model.params.PARAMETERS``]; arrays in the order
            ``names``.
        check : bool
            Refuse points outside the training prior (naming the parameter, its value and
            the range); with False they are extrapolated.
        groups : sequence of str, optional
            Evaluate only these groups (default all).

        Returns
        -------
        Prediction
            group -> array of the group's shape (with a leading point axis for arrays of
            points), in the group's unit.
        """
        x, single = self._points(params, check)
        psi = evaluate_basis(to_reference(x, self._lower, self._upper), self._alpha)
        # One point is a chain of matrix-vector products of a few million multiply-adds:
        # numpy's own einsum loop runs them on one core in ~2 ms, where a threaded BLAS
        # gemv stalls (tens of ms) whenever the other cores are busy (a server, an ensemble).
        # Several points are real matrix products: BLAS.
        if len(x) == 1:
            z = np.einsum("kp,pr->kr", psi, self._coef_all)
        else:
            z = psi @ self._coef_all
        parts = np.split(z.astype(np.float32), self._splits, axis=1)
        out = {}
        for (name, g), zg in zip(self._groups.items(), parts, strict=True):
            if groups is not None and name not in groups:
                continue
            # the mode product in single precision (the modes are stored so; 1e-7 relative)
            modes = self._modes32[name]
            y = (np.einsum("kr,rm->km", zg, modes) if len(x) == 1 else zg @ modes
                 ).astype(np.float64)
            y += g.offset
            shape = tuple(self.layout[name]["shape"])
            out[name] = y[0].reshape(shape) if single else y.reshape(len(x), *shape)
        return Prediction(out, self.layout)

    # --- statistics and sensitivity ---------------------------------------------------

    def pce(self, group: str, **selection: Any) -> PCE:
        """The exact per-output PCE of a group (or of a selection of it, e.g. vessel='MPA').

        Returns
        -------
        PCE
            Outputs of the group's shape without the selected dims (``output_layout`` has
            one group of that name), so all of :class:`~model.uq.pce.PCE` applies.
        """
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
            mean[name] = (g.offset + g.coef[const] @ g.modes).reshape(shape)
            rest = np.delete(g.coef, const, axis=0)
            # Var = sum_alpha (rest @ modes)^2 = diag(modes^T (rest^T rest) modes)
            gram = rest.T @ rest
            var = np.einsum("ij,ik,kj->j", g.modes, gram, g.modes, optimize=True)
            sd[name] = np.sqrt(np.maximum(var, 0.0)).reshape(shape)
        self._mean = Prediction(mean, self.layout)
        self._sd = Prediction(sd, self.layout)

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
        """First-order and total Sobol' indices of a group's outputs, each (8,) + shape."""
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
        p = self.pce(group, **selection)
        coord = p.output_layout[group]["coords"].get(axis)
        coordinate = None
        if coord is not None and all(isinstance(c, int | float) for c in coord):
            coordinate = np.asarray(coord, dtype=np.float64)
        return p.generalized(group, axis=axis, coordinate=coordinate)

    # --- persistence ------------------------------------------------------------------

    def save(self, directory: str | Path) -> Path:
        """Write ``surrogate.npz`` and metadata.json.

        The POD modes (orthonormal rows, entries of magnitude <= 1) are stored in float16
        (relative rounding 5e-4 of each entry, far below the 1 % POD tolerance and the PCE
        error; it halves the files), offsets and coefficients in float32. Validation errors
        should be measured on the loaded copy (as :func:`model.uq.study.run_study` does).
        """
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, np.ndarray] = {
            "multi_indices": self._alpha.astype(np.int8),
            "lower": self._lower, "upper": self._upper,
        }
        for name, g in self._groups.items():
            arrays[f"{name}__offset"] = g.offset.astype(np.float32)
            arrays[f"{name}__modes"] = g.modes.astype(np.float16)
            arrays[f"{name}__coef"] = g.coef.astype(np.float32)
        meta = dict(self.metadata)
        meta["format"] = SURROGATE_FORMAT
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


def load_surrogate(preset: str | Path = "corrected") -> Surrogate:
    """Load a surrogate: a shipped one by preset name, or any saved directory.

    Parameters
    ----------
    preset : str or Path
        ``'corrected'`` or ``'reference'`` (``assets/surrogates/<preset>``), or a directory
        written by :meth:`Surrogate.save`.

    Raises
    ------
    FileNotFoundError
        If there is no surrogate there (naming what exists).
    """
    path = Path(preset)
    if not (path / _METADATA).exists():
        path = surrogate_dir(str(preset))
    if not (path / _METADATA).exists():
        shipped = sorted(p.name for p in surrogate_dir("").glob("*") if (p / _METADATA).exists())
        raise FileNotFoundError(f"no surrogate {preset!r}: {path} has no {_METADATA}; shipped "
                                f"surrogates: {', '.join(shipped) or 'none'}")
    meta = json.loads((path / _METADATA).read_text())
    if meta.get("format") != SURROGATE_FORMAT:
        raise ValueError(f"{path} holds format {meta.get('format')!r}, not {SURROGATE_FORMAT}")
    with np.load(path / _ARRAYS, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    groups = {}
    for name in meta["layout"]:
        groups[name] = _Group(
            offset=arrays[f"{name}__offset"].astype(np.float64),
            # float16 on disk: float32 holds them exactly (and is what predict multiplies)
            modes=arrays[f"{name}__modes"].astype(np.float32),
            coef=arrays[f"{name}__coef"].astype(np.float64),
        )
    bounds = {k: tuple(v) for k, v in meta["bounds"].items()}
    return Surrogate(arrays["multi_indices"].astype(np.int64), bounds, groups, meta["layout"],
                     meta)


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
