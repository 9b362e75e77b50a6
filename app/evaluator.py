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

import threading
from collections import OrderedDict
from collections.abc import Mapping

import numpy as np

from model.uq.multifidelity import BAND_QUANTILES, BAND_SAMPLES, BAND_SEED

__all__ = ["FastPredictor"]

#: View predictions a :class:`FastPredictor` keeps (the least recently used goes first).
#: Every session of a server process shares one predictor per surrogate, and a room moves
#: the same sliders over the same steps from the same scenarios, so a point comes back
#: often; an entry holds only the view's values (about 56 kB with its error band, 14 MB for
#: the whole cache), not the groups' full arrays.
VIEW_CACHE = 256


class FastPredictor:
    """Evaluate every output group of a surrogate at one point.

    Parameters
    ----------
    surrogate : Surrogate
        A loaded surrogate (:func:`model.uq.surrogate.load_surrogate`).
    """

    def __init__(self, surrogate, view_cache: int = VIEW_CACHE):
        self.surrogate = surrogate
        self.names = tuple(surrogate.names)
        self._column_cache: dict[tuple, dict[str, tuple]] = {}
        self._view_cache: OrderedDict[tuple, tuple] = OrderedDict()
        self._view_cache_size = int(view_cache)
        self._lock = threading.Lock()
        #: view predictions served from the cache, and computed
        self.view_hits = 0
        self.view_misses = 0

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

    def predict_view(self, point: Mapping[str, float], view: Mapping[str, tuple[int, ...]]
                     ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray] | None]:
        """Like :meth:`predict_with_error`, but only the outputs a view shows.

        ``view`` maps a dimension to the indices shown along it (e.g. ``{"vessel": (0, 5),
        "tree": (2,)}``): a group with that dimension is computed at those indices only,
        at all of its other dimensions' values. The arrays have the groups' full shapes,
        NaN outside the view, so that a reader of an output not computed sees NaN, never
        a plausible number. About a fifth of the cost of the whole prediction for one
        vessel and one tree. [group units]
        """
        x = np.array([float(point[k]) for k in self.names])
        key = tuple(sorted((d, tuple(int(i) for i in v)) for d, v in view.items()))
        columns = self._columns(key)
        # the same point and view give the same numbers: the key is the exact inputs
        entry_key = (tuple(x.tolist()), key)
        with self._lock:
            entry = self._view_cache.get(entry_key)
            if entry is not None:
                self._view_cache.move_to_end(entry_key)
                self.view_hits += 1
        if entry is None:
            entry = self.surrogate.predict_columns(
                x, {g: r for g, (_, r, _) in columns.items()}, error=self.has_error)
            with self._lock:
                self.view_misses += 1
                if self._view_cache_size > 0:
                    self._view_cache[entry_key] = entry
                    while len(self._view_cache) > self._view_cache_size:
                        self._view_cache.popitem(last=False)
        values, errors = entry

        def full(group: str, flat: np.ndarray) -> np.ndarray:
            cols, _, shape = columns[group]
            out = np.full(int(np.prod(shape)), np.nan)
            out[cols] = flat
            return out.reshape(shape)

        pred = {g: full(g, v) for g, v in values.items()}
        err = None if errors is None else {g: full(g, e) for g, e in errors.items()}
        return pred, err

    def _columns(self, key: tuple[tuple[str, tuple[int, ...]], ...]
                 ) -> dict[str, tuple[np.ndarray, list[tuple[int, int]], tuple[int, ...]]]:
        """group -> (flat indices of the view, the same as contiguous (start, stop) ranges,
        full shape), worked out once per view."""
        if key in self._column_cache:
            return self._column_cache[key]
        view = dict(key)
        out = {}
        for group, spec in self.surrogate.layout.items():
            shape = tuple(int(n) for n in spec["shape"])
            index = np.arange(int(np.prod(shape))).reshape(shape)
            for axis, dim in enumerate(spec["dims"]):
                if dim in view:
                    index = np.take(index, list(view[dim]), axis=axis)
            cols = np.sort(index.ravel())
            breaks = np.flatnonzero(np.diff(cols) != 1) + 1
            starts = np.concatenate([[0], breaks])
            stops = np.concatenate([breaks, [len(cols)]])
            ranges = [(int(cols[a]), int(cols[b - 1]) + 1) for a, b in zip(starts, stops,
                                                                          strict=True)]
            out[group] = (cols, ranges, shape)
        if len(self._column_cache) >= 256:  # views: vessels x trees, a few hundred at most
            self._column_cache.clear()
        self._column_cache[key] = out
        return out


#: Groups whose every value is positive (pressures above zero, time-mean flows, WSS and
#: stretch of the tree profiles, cyclic stretch): their prior bands are clipped at zero,
#: because a polynomial surrogate sampled over the whole prior can dip below it at its edges.
POSITIVE_GROUPS = frozenset({"pressure", "cs", "distal_pressure", "distal_flow", "distal_wss",
                             "distal_cs"})

#: Groups drawn with prior bands in the dashboard.
BAND_GROUPS = ("pressure", "flow", "wss", "distal_pressure", "distal_flow", "distal_wss",
               "distal_cs")


def _clip(group: str, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if group in POSITIVE_GROUPS:
        lo, hi = np.maximum(lo, 0.0), np.maximum(hi, 0.0)
    return lo.astype(np.float64), hi.astype(np.float64)


def _shipped_bands(surrogate, groups, n, seed, quantiles):
    """The bands a multi-fidelity surrogate ships (sampled with the same n, seed and
    quantiles by :func:`model.uq.multifidelity.save_prior_bands`), or None."""
    from model.uq.multifidelity import LOW_FIDELITY_DIR, PRIOR_BANDS_FILE

    root = getattr(surrogate, "path", None)
    path = None if root is None else root / LOW_FIDELITY_DIR / PRIOR_BANDS_FILE
    if path is None or not path.exists():
        return None
    with np.load(path, allow_pickle=False) as f:
        if (int(f["n"]) != n or int(f["seed"]) != seed
                or not np.allclose(f["quantiles"], quantiles)
                or not set(groups) <= set(f["groups"].tolist())):
            return None
        return {g: _clip(g, f[f"{g}__lo"], f[f"{g}__hi"]) for g in groups}


def prior_bands(surrogate, groups=BAND_GROUPS, n: int = BAND_SAMPLES, seed: int = BAND_SEED,
                quantiles: tuple[float, float] = BAND_QUANTILES
                ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """5-95 % prior quantiles of outputs, by sampling the surrogate over its whole prior.

    A multi-fidelity surrogate ships them (sampled once with its linear model); otherwise
    they are sampled here (from a multi-fidelity surrogate's direct part).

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

    shipped = _shipped_bands(surrogate, groups, n, seed, quantiles)
    if shipped is not None:
        return shipped
    # a multi-fidelity surrogate's linear model costs tens of ms a point: without its shipped
    # bands, sample its direct surrogate (microseconds a point)
    surrogate = getattr(surrogate, "direct", surrogate)
    lower = np.array([surrogate.bounds[k][0] for k in surrogate.names])
    upper = np.array([surrogate.bounds[k][1] for k in surrogate.names])
    u = qmc.Sobol(len(lower), scramble=True, seed=seed).random(n)
    x = lower + u * (upper - lower)
    out = {}
    for group in groups:
        y = np.asarray(surrogate.predict(x, check=False, groups=[group])[group],
                       dtype=np.float32)
        lo, hi = np.quantile(y, quantiles, axis=0)
        out[group] = _clip(group, lo, hi)
    return out
