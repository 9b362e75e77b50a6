"""The numbers behind the study figures: validation errors, Sobol' summaries, flow peaks.

Pure numpy/scipy analysis of surrogates and ensemble records; :mod:`model.uq.figures`
renders what these functions return, :mod:`model.uq.paper` sets them next to the paper's
values. Nothing here imports a plotting library.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..labels import LOCATIONS

__all__ = [
    "DISTAL_GROUPS",
    "IndexSummary",
    "PROXIMAL_GROUPS",
    "WAVE_GROUPS",
    "distal_index_summary",
    "pathway_distance",
    "pointwise_index_summary",
    "prior_quantiles",
    "prior_samples",
    "proximal_index_summary",
    "select_realisation",
    "validation_errors",
    "venous_flow_peaks",
]

#: Groups of Figs. 6 and 7, and of Fig. 9 (with display names).
PROXIMAL_GROUPS = ("pressure", "flow", "wss", "cs")
WAVE_GROUPS = ("fcw", "fdw", "bcw", "bdw")
DISTAL_GROUPS = ("distal_pressure", "distal_flow", "distal_wss", "distal_cs")


def _coords(surrogate, group: str, dim: str) -> list:
    return list(surrogate.layout[group]["coords"][dim])


def _network(network):
    if network is None:
        from .. import io

        network = io.load_network()
    return network


def _vessel_sets(network) -> dict[str, list[str]]:
    """Arteries, veins and the four large veins (left-atrial outlets), by name."""
    names = list(network.names)
    veins = np.asarray(network.is_vein, dtype=bool)
    return {
        "arteries": [n for n, v in zip(names, veins) if not v],
        "veins": [n for n, v in zip(names, veins) if v],
        "large_veins": [names[i] for i in np.asarray(network.la_outlets)],
    }


# --------------------------------------------------------------------------- Fig. 2


def validation_errors(X_train: ArrayLike, train: Mapping[str, ArrayLike], X_val: ArrayLike,
                      val: Mapping[str, ArrayLike], degrees: Sequence[int] = (2, 3, 4),
                      sizes: Sequence[int] | None = None, vessels: Sequence[str] | None = None,
                      location: str = "mid", network=None,
                      bounds: Mapping[str, Sequence[float]] | None = None) -> dict:
    """The numbers of Fig. 2: per-vessel validation MSE of PCEs of growing training size.

    For every degree and training size ``n`` (the first ``n`` training runs) one
    per-output least-squares PCE (:func:`model.uq.pce.fit_pce`, as the paper's UQLab fits)
    is fitted to the pressure, flow, WSS and CS of the chosen vessels at one location and
    evaluated on the held-out runs. (A shipped surrogate is the POD projection of the same
    per-output fit, so its error differs only by the discarded POD energy.)

    Parameters
    ----------
    X_train, X_val : array_like, (n, 8)
        Training and held-out inputs, columns in the order of ``bounds``.
    train, val : mapping group -> array (n, ...)
        Their records (:func:`model.uq.ensemble.load_ensemble`): ``pressure``, ``flow``,
        ``wss`` (n, 27, 3, 128) and ``cs`` (n, 27, 3).
    degrees : sequence of int
        Total degrees K; a size below the number of basis terms is skipped.
    sizes : sequence of int, optional
        Training sizes (default ``[len(X_train)]``).
    vessels : sequence of str, optional
        Default: the MPA and the four large veins.
    location : str
        Location along each vessel ('proximal', 'mid', 'distal').
    network : Network, optional
    bounds : mapping, optional
        Uniform priors (default the paper's Table 2, :func:`model.params.bounds`).

    Returns
    -------
    dict
        ``errors[degree][n_train][quantity][vessel]``: mean over held-out runs (and, for
        the time series, over the 128 time points) of the squared error, paper eq. 35
        averaged over the output vector [unit^2].
    """
    from ..params import bounds as prior_bounds

    network = _network(network)
    if vessels is None:
        vessels = [network.names[network.inflow]] + _vessel_sets(network)["large_veins"]
    vidx = [list(network.names).index(v) for v in vessels]
    return _validation_errors(X_train, train, X_val, val, degrees, sizes, vidx, list(vessels),
                              LOCATIONS.index(location),
                              dict(prior_bounds() if bounds is None else bounds))


def _validation_errors(X_train: ArrayLike, train: Mapping[str, ArrayLike], X_val: ArrayLike,
                       val: Mapping[str, ArrayLike], degrees: Sequence[int],
                       sizes: Sequence[int] | None, vidx: Sequence[int],
                       vessels: Sequence[str], loc: int,
                       bounds: Mapping[str, Sequence[float]]) -> dict:
    """:func:`validation_errors` on vessel indices ``vidx`` (named ``vessels``) at location
    index ``loc``."""
    from .basis import n_terms
    from .pce import fit_pce

    X_train = np.asarray(X_train, dtype=float)
    X_val = np.asarray(X_val, dtype=float)
    sizes = [len(X_train)] if sizes is None else [int(n) for n in sizes]

    def outputs(rec: Mapping[str, ArrayLike]) -> tuple[NDArray, list[slice]]:
        # (n, vessels, [time]) per quantity, flattened side by side
        parts = [np.asarray(rec[q])[:, vidx, loc] for q in PROXIMAL_GROUPS]
        cols, offset, slices = [], 0, []
        for part in parts:
            flat = part.reshape(len(part), -1)
            cols.append(flat)
            slices.append(slice(offset, offset + flat.shape[1]))
            offset += flat.shape[1]
        return np.concatenate(cols, axis=1).astype(np.float64), slices

    Y, slices = outputs(train)
    Yv, _ = outputs(val)
    out: dict = {}
    for d in degrees:
        for n in sizes:
            if n > len(X_train) or n < n_terms(X_train.shape[1], d):
                continue
            pce = fit_pce(X_train[:n], Y[:n], bounds, d, names=list(bounds))
            sq = (pce.predict(X_val, check=False) - Yv) ** 2
            row: dict = {}
            for q, sl in zip(PROXIMAL_GROUPS, slices):
                per = sq[:, sl].reshape(len(X_val), len(vessels), -1)
                row[q] = {v: float(per[:, i].mean()) for i, v in enumerate(vessels)}
            out.setdefault(d, {})[n] = row
    return out


# --------------------------------------------------------------------------- Figs. 6, 7, 9


@dataclass(frozen=True)
class IndexSummary:
    """Median and range of first-order and total Sobol' indices over a set of outputs.

    Attributes
    ----------
    names : tuple of str
        The parameters (rows of every array).
    first, total : ndarray, (n_params, n_items)
        The indices per parameter and item (vessel or tree) [-].
    items : tuple of str
        The vessels or trees, columns of ``first``/``total``; items whose output has no
        variance (NaN indices) are left out.
    """

    names: tuple[str, ...]
    first: NDArray[np.float64]
    total: NDArray[np.float64]
    items: tuple[str, ...]

    @staticmethod
    def of(names: Sequence[str], first: ArrayLike, total: ArrayLike,
           items: Sequence[str]) -> IndexSummary:
        """Summary of (n_params, n_items) index arrays, dropping items with NaN indices."""
        first = np.asarray(first, dtype=float)
        total = np.asarray(total, dtype=float)
        keep = np.isfinite(first).all(axis=0) & np.isfinite(total).all(axis=0)
        return IndexSummary(tuple(names), first[:, keep], total[:, keep],
                            tuple(i for i, k in zip(items, keep) if k))

    def _stat(self, a: NDArray, fn) -> NDArray:
        if a.shape[1] == 0:
            return np.full(a.shape[0], np.nan)
        return fn(a, axis=1)

    @property
    def first_median(self) -> NDArray:
        return self._stat(self.first, np.median)

    @property
    def first_min(self) -> NDArray:
        return self._stat(self.first, np.min)

    @property
    def first_max(self) -> NDArray:
        return self._stat(self.first, np.max)

    @property
    def total_median(self) -> NDArray:
        return self._stat(self.total, np.median)

    @property
    def total_min(self) -> NDArray:
        return self._stat(self.total, np.min)

    @property
    def total_max(self) -> NDArray:
        return self._stat(self.total, np.max)

    def ranking(self, by: str = "total") -> list[str]:
        """Parameters by decreasing median index (``by`` 'total' or 'first')."""
        med = self.total_median if by == "total" else self.first_median
        return [self.names[i] for i in np.argsort(-np.nan_to_num(med, nan=-1.0),
                                                  kind="stable")]


def _indices(surrogate, group: str, location: str) -> tuple[NDArray, NDArray]:
    """(8, vessels) first and total indices of a proximal group at one location."""
    dims = surrogate.layout[group]["dims"]
    series_axis = next((d for d in ("time", "interval") if d in dims), None)
    if series_axis is None:  # scalar per vessel (CS): ordinary indices
        return surrogate.sobol(group, location=location)
    g = surrogate.generalized(group, axis=series_axis, location=location)
    return np.asarray(g.first), np.asarray(g.total)


def proximal_index_summary(surrogate, group: str, vessels: Sequence[str],
                           location: str = "mid") -> IndexSummary:
    """Sobol' indices of a proximal group over a set of vessels (the bars of Figs. 6, 7).

    Time series (pressure, flow, WSS, the wave intensities) use the generalized indices at
    the end of the cycle (paper eq. 30); CS (one number per vessel) ordinary indices.

    Parameters
    ----------
    surrogate : Surrogate
    group : str
        'pressure', 'flow', 'wss', 'cs', 'fcw', 'fdw', 'bcw' or 'bdw'.
    vessels : sequence of str
    location : str
    """
    first, total = _indices(surrogate, group, location)
    labels = _coords(surrogate, group, "vessel")
    idx = [labels.index(v) for v in vessels]
    return IndexSummary.of(surrogate.names, first[:, idx], total[:, idx], vessels)


def distal_index_summary(surrogate, group: str, side: str, pathway: str) -> IndexSummary:
    """Generalized Sobol' indices along a distal pathway over the eight trees (Fig. 9).

    The indices of each tree's 50-point profile are the generalized ones of eq. 30 with the
    normalised position ``xi`` in place of time (variance-weighted over the pathway).

    Parameters
    ----------
    surrogate : Surrogate
    group : str
        'distal_pressure', 'distal_flow', 'distal_wss' or 'distal_cs'.
    side : str
        'arterial' or 'venous'.
    pathway : str
        'alpha' or 'beta'.
    """
    g = surrogate.generalized(group, axis="point", side=side, pathway=pathway)
    return IndexSummary.of(surrogate.names, g.first, g.total, _coords(surrogate, group, "tree"))


# --------------------------------------------------------------------------- Fig. 10


def venous_flow_peaks(time: ArrayLike, flow: ArrayLike, ejection_end: float | None = None,
                      prominence: float = 0.04) -> dict[str, tuple[float, float]]:
    """Label the S1, S2, D and A waves of a pulmonary venous flow curve by peak picking.

    Prominent maxima (``scipy.signal.find_peaks``, prominence a fraction of the peak-to-peak
    range) in the first 8 % of the cycle are the previous beat's A-wave recovery and are
    ignored. D is the last maximum after ventricular ejection; the maxima before it are
    systolic: the first two are S1 and S2 (one alone is "S"). A is the minimum after D (the
    atrial-contraction reversal).

    Parameters
    ----------
    time : array_like, (n,)
        One cycle [s].
    flow : array_like, (n,)
        Venous flow towards the heart [mL/s].
    ejection_end : float, optional
        End of ventricular ejection [s] (e.g. where MPA flow falls below 10 % of its peak);
        default 45 % of the cycle.
    prominence : float
        Minimal prominence as a fraction of the flow's range [-].

    Returns
    -------
    dict
        label -> (time [s], flow [mL/s]) for the waves found, in the order S1/S, S2, D, A.
    """
    from scipy.signal import find_peaks

    t = np.asarray(time, dtype=float)
    q = np.asarray(flow, dtype=float)
    span = float(np.ptp(q))
    if span == 0.0:
        return {}
    t0, period = float(t[0]), float(t[-1] - t[0])
    if ejection_end is None:
        ejection_end = t0 + 0.45 * period
    peaks, _ = find_peaks(q, prominence=prominence * span)
    peaks = [int(p) for p in peaks if t[p] > t0 + 0.08 * period]
    out: dict[str, tuple[float, float]] = {}
    late = [p for p in peaks if t[p] > ejection_end]
    d = late[-1] if late else None
    systolic = [p for p in peaks if d is None or p < d]
    if len(systolic) >= 2:
        out["S1"] = (float(t[systolic[0]]), float(q[systolic[0]]))
        out["S2"] = (float(t[systolic[1]]), float(q[systolic[1]]))
    elif systolic:
        out["S"] = (float(t[systolic[0]]), float(q[systolic[0]]))
    if d is not None:
        out["D"] = (float(t[d]), float(q[d]))
        a = d + int(np.argmin(q[d:]))
        if a > d and q[a] < q[d]:
            out["A"] = (float(t[a]), float(q[a]))
    return out


def _ejection_end(t: NDArray, q_mpa: NDArray) -> float:
    k = int(np.argmax(q_mpa))
    below = np.flatnonzero(q_mpa[k:] < 0.1 * q_mpa[k])
    return float(t[k + below[0]]) if below.size else float(t[0] + 0.45 * (t[-1] - t[0]))


def select_realisation(X: ArrayLike, records: Mapping[str, ArrayLike], names: Sequence[str],
                       time: ArrayLike, network=None, location: str = "mid") -> dict:
    """The run whose large-vein flows show S1 and S2 in the most veins (for Fig. 10).

    Parameters
    ----------
    X : array_like, (n, 8)
        Inputs of the runs.
    records : mapping
        At least ``flow`` (n, 27, 3, 128) [mL/s]; ``pressure`` is passed on when present.
    names : sequence of str
        Parameter names (columns of X).
    time : array_like, (128,)
        Record times [s].
    network : Network, optional
    location : str

    Returns
    -------
    dict
        A realisation for :func:`fig10`: 'time', 'flow' (27, 3, 128), 'pressure' if given,
        'params', 'index' (row of X), 'n_searched' (runs searched) and 'n_veins_s1_s2' (how
        many of the four large veins show both S1 and S2 in it: 0 when no run does).
    """
    network = _network(network)
    t = np.asarray(time, dtype=float)
    flow = np.asarray(records["flow"])
    loc = LOCATIONS.index(location)
    veins = [list(network.names).index(v) for v in _vessel_sets(network)["large_veins"]]
    mpa = network.inflow
    scores, n_s2 = [], []
    for k in range(len(flow)):
        te = _ejection_end(t, flow[k, mpa, loc])
        found = [venous_flow_peaks(t, flow[k, v, loc], te) for v in veins]
        n_s2.append(sum("S2" in f for f in found))
        scores.append(n_s2[-1] * 10 + sum(len(f) for f in found))
    best = int(np.argmax(scores))
    out = {"time": t, "flow": flow[best], "index": best, "n_searched": len(flow),
           "n_veins_s1_s2": int(n_s2[best]),
           "params": {n: float(x) for n, x in zip(names, np.asarray(X)[best])}}
    if "pressure" in records:
        out["pressure"] = np.asarray(records["pressure"])[best]
    return out


# --------------------------------------------------------------------------- prior samples


def prior_samples(surrogate, group: str, n: int = 2048, seed: int = 20261215) -> NDArray:
    """The surrogate's prediction of one group at ``n`` scrambled-Sobol' points of its prior.

    Parameters
    ----------
    surrogate : Surrogate
    group : str
    n : int
        Points (a power of two keeps the design balanced).
    seed : int
        Scrambling seed (fixed: the same sample every time).

    Returns
    -------
    ndarray, (n, *group shape)
    """
    from scipy.stats import qmc

    lower = np.array([surrogate.bounds[k][0] for k in surrogate.names])
    upper = np.array([surrogate.bounds[k][1] for k in surrogate.names])
    u = qmc.Sobol(len(lower), scramble=True, seed=seed).random(n)
    x = lower + u * (upper - lower)
    return np.asarray(surrogate.predict(x, check=False, groups=[group])[group], dtype=float)


#: The sign of the groups that have one by definition: pressure, CS and the distal profiles
#: are positive, FCW/FDW >= 0 and BCW/BDW <= 0 (model.records). Flow and WSS reverse.
SIGNS = {"pressure": 1, "cs": 1, "fcw": 1, "fdw": 1, "bcw": -1, "bdw": -1,
         "distal_pressure": 1, "distal_flow": 1, "distal_wss": 1, "distal_cs": 1}


def prior_quantiles(surrogate, group: str, quantiles: tuple[float, float] = (0.05, 0.95),
                    n: int = 2048, seed: int = 20261215) -> tuple[NDArray, NDArray]:
    """Lower and upper prior quantiles of one group, by sampling the surrogate
    (:func:`prior_samples`).

    Unlike mean +/- 1 sd they follow a skewed distribution. A polynomial surrogate can dip
    below zero where a quantity is zero or sign-definite (a wave intensity between waves);
    the samples of the groups in :data:`SIGNS` are therefore clipped to their sign before
    the quantiles are taken (the true outputs have it, so clipping only removes surrogate
    error), and the bands never leave the outputs' range.

    Returns
    -------
    (lower, upper) : ndarrays of the group's shape [group unit]
    """
    y = prior_samples(surrogate, group, n=n, seed=seed)
    sign = SIGNS.get(group)
    if sign == 1:
        y = np.maximum(y, 0.0)
    elif sign == -1:
        y = np.minimum(y, 0.0)
    lo, hi = np.quantile(y, quantiles, axis=0)
    return lo, hi


def pointwise_index_summary(surrogate, group: str, side: str, pathway: str,
                            point: int = -1) -> IndexSummary:
    """Ordinary Sobol' indices of a distal profile at one point, over the eight trees.

    The paper's convention for the distal CS bars (numerics §10, Q22b: its micro bar-plot script
    takes the pointwise index at the last profile point, which is the capillary end of an
    arterial pathway and the vein root of a venous one).

    Parameters
    ----------
    surrogate : Surrogate
    group : str
        A distal group, e.g. 'distal_cs'.
    side, pathway : str
    point : int
        Profile point (default the last).
    """
    first, total = surrogate.sobol(group, side=side, pathway=pathway)
    first, total = np.asarray(first)[:, :, point], np.asarray(total)[:, :, point]
    return IndexSummary.of(surrogate.names, first, total, _coords(surrogate, group, "tree"))


def pathway_distance(tree: str, pathway: str, network=None, params=None,
                     n_points: int = 50) -> tuple[NDArray, NDArray]:
    """Distance along a structured-tree pathway at the records' profile points.

    The records' profile points are fractions ``xi = j/J`` of the pathway's generations
    (numerics §6.5), whose number ``J`` varies with the sample (alpha, beta, r_min). This maps
    them to the distance along the pathway of one tree (default: the nominal parameters):
    node ``j`` of the alpha (beta) pathway has radius ``r0 alpha^j`` (``r0 beta^j``), the
    last node being the first below r_min; its arterial segment is ``lrr_A r`` long, its
    venous segment ``lrr_V r``, and the distance is interpolated linearly in ``xi``.

    Parameters
    ----------
    tree : str
        Terminal artery of the tree (its radius is the root radius ``r0``).
    pathway : {'alpha', 'beta'}
    network : Network, optional
    params : mapping, optional
        Default :func:`model.params.nominal`.
    n_points : int

    Returns
    -------
    arterial, venous : ndarray, (n_points,)
        Distance from the tree root to the arterial profile points, and from the capillary
        end to the venous profile points (venous point 0 is the smallest vein, at the
        capillary end). [cm]
    """
    from ..params import nominal

    network = _network(network)
    p = dict(nominal()) if params is None else dict(params)
    ratio = float(p["alpha"] if pathway == "alpha" else p["beta"])
    r = float(network.radius[list(network.names).index(tree)])
    radii = [r]
    while radii[-1] >= float(p["r_min"]):
        radii.append(radii[-1] * ratio)
    radii_a = np.asarray(radii)
    J = len(radii_a) - 1
    xi = np.linspace(0.0, 1.0, n_points)
    nodes = np.arange(J + 1) / J

    def along(lrr: float) -> NDArray:
        start = np.concatenate([[0.0], np.cumsum(lrr * radii_a[:-1])])  # inlet of node j
        return np.interp(xi, nodes, start)

    art = along(float(p["lrr_A"]))
    ven_from_root = along(float(p["lrr_V"]))
    ven = ven_from_root[-1] - ven_from_root[::-1]  # point 0 = smallest vein (capillary end)
    return art, ven
