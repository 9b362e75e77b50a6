"""Calibration to measurements on the surrogate: posterior, identifiability, a solver check.

``python -m model calibrate --data FILE --output DIR`` (:func:`run_calibration`):

1. **Data** (:func:`read_measurements`), checked in full before any work:

   * the long CSV that ``simulate --output`` writes (``time_in_cycle_s, vessel_name,
     location, pressure_mmHg, flow_ml_s[, wss_dyn_cm2]``), any subset of its rows and value
     columns. ``area_cm2`` is read and ignored (no surrogate predicts it); any other column
     is refused by name;
   * a JSON of catheter summaries (:data:`SUMMARY_KEYS`, :data:`TOP_KEYS`), e.g.
     ``{"MPA": {"systolic_mmHg": 32, "diastolic_mmHg": 12, "mean_mmHg": 19},
     "cardiac_output_l_min": 4.9, "wedge_mmHg": 9}``.

2. **Forward map.** The surrogate's 128-point series are the solver's samples ``4k`` of 512
   per cycle, at true times ``(4k + 1) T/512`` (see :mod:`model.records`); they are carried to
   the data's times by a periodic cubic spline (a fixed linear map, so the data is never
   resampled), and summaries (systolic, diastolic, mean) are taken over the spline at the
   solver's own 512 samples. Only the POD-mode columns of the measured series are evaluated
   (:class:`_Block`), in double precision. Where the group has error modes (the shipped
   surrogates), the spline is taken in the transformed space (the logarithm of pressure
   above its shift), where the fit, its POD modes and its error modes live: the modes are
   carried to the data's times once, and the output transform is undone there.

3. **Likelihood.** Gaussian. Within each measured series the covariance is
   ``s^2 I + F^T F + diag(d)``: ``s`` the measurement noise (given, or estimated with the
   parameters under a log-uniform prior), ``F`` the surrogate's own error, correlated over
   the series, and ``d`` the part of its variance that is not. A surrogate's error is a
   smooth error of the whole waveform (its level, its first harmonics, the shapes of its
   truncated POD modes), which 512 samples cannot average away, so a surrogate that is
   unsure widens the posterior instead of biasing it. ``F = w(x) slope (E S)``: ``E`` the
   group's error modes on the series' grid columns (principal components of the normalised
   residuals on held-out runs, :mod:`model.uq.error_modes`), ``S`` the spline to the data's
   times, ``w(x)`` the error model's scale and ``slope`` the output transform's; ``d`` the
   modes' remainder carried to the data by the squared spline weights. A surrogate without
   error modes uses the per-mode model (:func:`modal_error_factors`, ``d = e^2 -
   diag(F^T F)`` with ``e`` its 90 % band / 1.645), which on 8 solver-made MPA waveforms of
   512 points put the truth at deviances 2.5-99 (7 of 8 above the median of chi-square with
   8 degrees of freedom, 7 above its 90 % point); the error modes at 1.2-15.8 (4 above the
   median, 1 above the 90 % point: as a calibrated likelihood should).
   Measured cardiac output and wedge pressure inform the two boundary inputs of a ten-input
   surrogate directly (Gaussian, default sd 10 % and 2 mmHg). Priors: uniform over the
   surrogate's training box (Table 2 and the boundary priors).

4. **Inference.** MAP by L-BFGS-B from the best points of a Sobol' screen; the posterior by
   ``emcee`` (ensembles of differential-evolution, snooker and kernel-density moves,
   :data:`MOVES` and :mod:`model.uq.moves`, in the prior box itself), run until the draws
   after burn-in are 50 integrated autocorrelation times long, with R-hat and bulk ESS from
   ``arviz`` (walkers as chains);
   profile likelihoods per input (the others re-optimised along a grid) give the
   identifiability verdict: "identifiable" when the 95 % profile interval
   (``2 (l_max - l_p) <= 3.84``) closes inside the prior on both sides, "practically
   non-identifiable" when it reaches a prior bound (Raue et al. 2009).

5. **A check by the solver** at the MAP and a few posterior draws, in parallel:
   solver-vs-data beside surrogate-vs-data RMS errors.

References
----------
D. Foreman-Mackey, D. W. Hogg, D. Lang, J. Goodman, "emcee: The MCMC Hammer", PASP 125 (2013)
306-312. doi:10.1086/670067
C. J. F. ter Braak, J. A. Vrugt, "Differential Evolution Markov Chain with snooker updater and
fewer chains", Statistics and Computing 18 (2008) 435-446. doi:10.1007/s11222-008-9104-9
A. Raue et al., "Structural and practical identifiability analysis of partially observed
dynamical models by exploiting the profile likelihood", Bioinformatics 25 (2009) 1923-1929.
doi:10.1093/bioinformatics/btp358
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..units import PERIOD_S
from .kernels import (
    gaussian_low_rank,
    gaussian_low_rank_separable,
    gaussian_low_rank_transformed,
    modal_pairs,
    orthonormal_tables,
    prefix_products,
    prefix_products_t,
)

__all__ = [
    "CalibrationError",
    "Calibration",
    "Measurements",
    "Series",
    "calibrate",
    "read_measurements",
    "run_calibration",
]

#: CSV value columns and the surrogate group each one is compared with.
CSV_COLUMNS: dict[str, str] = {"pressure_mmHg": "pressure", "flow_ml_s": "flow",
                               "wss_dyn_cm2": "wss"}
#: Columns ``simulate --output`` writes that no surrogate predicts (read, then ignored).
CSV_IGNORED: tuple[str, ...] = ("area_cm2",)
CSV_KEYS: tuple[str, ...] = ("time_in_cycle_s", "vessel_name", "location")

#: Per-vessel keys of the JSON summaries: key -> (group, statistic).
SUMMARY_KEYS: dict[str, tuple[str, str]] = {
    "systolic_mmHg": ("pressure", "max"), "diastolic_mmHg": ("pressure", "min"),
    "mean_mmHg": ("pressure", "mean"), "mean_flow_ml_s": ("flow", "mean"),
}
#: Top-level keys of the JSON summaries besides vessel names.
TOP_KEYS: tuple[str, ...] = ("cardiac_output_l_min", "wedge_mmHg", "cardiac_output_sd_l_min",
                             "wedge_sd_mmHg")
#: Default 1-sigma errors of the measured boundary values: thermodilution cardiac output
#: (relative) and wedge pressure as a proxy of mean left-atrial pressure. [-], [mmHg]
CO_REL_SD, WEDGE_SD_MMHG = 0.10, 2.0

#: Unit of each group's noise, and the log-uniform prior of an estimated noise sd.
NOISE_UNITS: dict[str, str] = {"pressure": "mmHg", "flow": "mL/s", "wss": "dyn/cm^2"}
NOISE_PRIOR: dict[str, tuple[float, float]] = {"pressure": (0.05, 20.0), "flow": (0.1, 100.0),
                                               "wss": (0.01, 20.0)}

#: Solver samples per cycle and every how many of them a surrogate series keeps.
SOLVER_SAMPLES, RECORD_STRIDE = 512, 4
Z90 = 1.6448536269514722
#: Most POD modes of a group whose correlated errors enter the likelihood (per series).
MODAL_ERROR_MODES = 12
#: Points per surrogate evaluation (larger batches are split: the basis tables grow as
#: points x terms x inputs).
CHUNK = 256
CHI2_1_95 = 3.841458820694124
#: L-BFGS-B iterations of each start at a profile's grid point.
PROFILE_MAXITER = 60
#: Share of a series' error-mode variance kept as correlated factors (ForwardMap).
ERROR_MODES_ENERGY = 0.999
#: Bisection steps locating each end of a 95 % profile interval between two grid points
#: (the end to 1/16 of a grid step).
PROFILE_BISECTIONS = 4
#: The kept half of each chain must be this many integrated autocorrelation times long.
STEPS_PER_TAU = 50.0
#: From this many points on, the likelihood's capacitance matrices are made by matrix
#: products over all points (48 points, 512 data, 11 modes: 460 -> 240 us), below per point.
GEMM_POINTS = 8
#: From this many points on, the basis' prefix products run over blocks of points
#: (:func:`~model.uq.kernels.prefix_products_t`; 48 points: 255 -> 135 us), below point by
#: point (one point: 7 against 17 us).
PREFIX_POINTS = 8
#: Default wall-time bound of each MCMC ensemble (the command's budget is 60 s in all). [s]
MCMC_SECONDS = 45.0
#: Spread of a uniform prior in z = logit(u) (the logistic distribution's sd, pi/sqrt(3)).
PRIOR_Z_SD = math.pi / math.sqrt(3.0)


class CalibrationError(ValueError):
    """Bad measurements or options, raised before any work is done."""


# --------------------------------------------------------------------------- measurements


@dataclass(frozen=True)
class Series:
    """One measured series: a waveform at times, or summary statistics, of one output.

    ``stats`` holds, for a summary, the statistic of each value ('max', 'min', 'mean');
    ``times`` the time of each value in the cycle for a waveform [s].
    """

    group: str
    vessel: str
    location: str
    values: NDArray[np.float64]
    times: NDArray[np.float64] | None = None
    stats: tuple[str, ...] = ()

    @property
    def label(self) -> str:
        what = "waveform" if self.times is not None else "/".join(self.stats)
        return f"{self.group} {self.vessel} {self.location} ({what})"


@dataclass(frozen=True)
class Measurements:
    """What :func:`read_measurements` found: series, boundary values, a description."""

    series: tuple[Series, ...]
    boundary: dict[str, tuple[float, float]] = field(default_factory=dict)  # name -> (value, sd)
    source: str = ""
    notes: tuple[str, ...] = ()

    @property
    def n_values(self) -> int:
        return int(sum(s.values.size for s in self.series)) + len(self.boundary)

    def describe(self) -> dict[str, Any]:
        return {"source": self.source, "n_values": self.n_values,
                "series": [{"group": s.group, "vessel": s.vessel, "location": s.location,
                            "kind": "waveform" if s.times is not None else "summary",
                            "n": int(s.values.size),
                            **({"stats": list(s.stats), "values": s.values.tolist()}
                               if s.times is None else {})} for s in self.series],
                "boundary": {k: {"value": v, "sd": sd} for k, (v, sd) in self.boundary.items()},
                "notes": list(self.notes)}


def _finite(value: Any, where: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise CalibrationError(f"{where}: {value!r} is not a number") from None
    if not math.isfinite(v):
        raise CalibrationError(f"{where}: {value!r} is not finite")
    return v


def _read_csv(path: Path, vessels: Sequence[str], locations: Sequence[str],
              period: float) -> Measurements:
    with path.open(newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise CalibrationError(f"{path}: the file is empty") from None
        rows = list(reader)
    missing = [k for k in CSV_KEYS if k not in header]
    if missing:
        raise CalibrationError(f"{path}: missing column(s) {', '.join(missing)}; a measurement "
                               f"CSV has {', '.join(CSV_KEYS)} and value columns "
                               f"{', '.join(CSV_COLUMNS)}")
    unknown = [h for h in header if h not in (*CSV_KEYS, *CSV_COLUMNS, *CSV_IGNORED)]
    if unknown:
        raise CalibrationError(f"{path}: unknown column(s) {', '.join(unknown)}; value columns "
                               f"are {', '.join(CSV_COLUMNS)} ({', '.join(CSV_IGNORED)} is "
                               "ignored)")
    value_cols = [h for h in header if h in CSV_COLUMNS]
    if not value_cols:
        raise CalibrationError(f"{path}: no value column; give one of {', '.join(CSV_COLUMNS)}")
    if not rows:
        raise CalibrationError(f"{path}: no data rows")
    col = {h: i for i, h in enumerate(header)}
    by_key: dict[tuple[str, str], list[tuple[float, list[float]]]] = {}
    for n, row in enumerate(rows, start=2):
        if len(row) != len(header):
            raise CalibrationError(f"{path}, line {n}: {len(row)} fields, the header has "
                                   f"{len(header)}")
        vessel = row[col["vessel_name"]].strip()
        location = row[col["location"]].strip()
        if vessel not in vessels:
            raise CalibrationError(f"{path}, line {n}: unknown vessel {vessel!r}; the network's "
                                   f"vessels are {', '.join(vessels)}")
        if location not in locations:
            raise CalibrationError(f"{path}, line {n}: unknown location {location!r}; choose "
                                   f"{', '.join(locations)}")
        t = _finite(row[col["time_in_cycle_s"]], f"{path}, line {n}, time_in_cycle_s")
        vals = [_finite(row[col[h]], f"{path}, line {n}, {h}") for h in value_cols]
        by_key.setdefault((vessel, location), []).append((t, vals))
    series = []
    for (vessel, location), pts in by_key.items():
        t = np.array([p[0] for p in pts])
        if np.any(np.diff(t) <= 0):
            raise CalibrationError(f"{path}: the times of {vessel} {location} are not strictly "
                                   "increasing")
        if t[0] < -1e-9 or t[-1] > period * (1 + 1e-6):
            raise CalibrationError(
                f"{path}: the times of {vessel} {location} run from {t[0]:.4g} to {t[-1]:.4g} s: "
                f"a waveform of the wrong period (the model's cycle is {period:g} s; give "
                "time_in_cycle_s in [0, period])")
        for j, h in enumerate(value_cols):
            series.append(Series(CSV_COLUMNS[h], vessel, location,
                                 np.array([p[1][j] for p in pts]), times=t))
    notes = tuple(f"column {h} ignored (no surrogate predicts it)" for h in header
                  if h in CSV_IGNORED)
    return Measurements(tuple(series), {}, str(path), notes)


def _read_json(path: Path, vessels: Sequence[str], locations: Sequence[str]) -> Measurements:
    try:
        raw = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise CalibrationError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(raw, dict):
        raise CalibrationError(f"{path}: the JSON must be an object of vessel names and "
                               f"{', '.join(TOP_KEYS)}")
    unknown = [k for k in raw if k not in TOP_KEYS and k not in vessels]
    if unknown:
        raise CalibrationError(f"{path}: unknown key(s) {', '.join(map(repr, unknown))}; keys "
                               f"are vessel names ({', '.join(vessels[:5])}, ...) and "
                               f"{', '.join(TOP_KEYS)}")
    series = []
    for vessel, entry in raw.items():
        if vessel in TOP_KEYS:
            continue
        if not isinstance(entry, dict):
            raise CalibrationError(f"{path}: {vessel} must map to an object of "
                                   f"{', '.join(SUMMARY_KEYS)}")
        bad = [k for k in entry if k not in SUMMARY_KEYS and k != "location"]
        if bad:
            raise CalibrationError(f"{path}: unknown key(s) {', '.join(map(repr, bad))} for "
                                   f"{vessel}; valid: {', '.join(SUMMARY_KEYS)}, location")
        location = entry.get("location", "proximal")
        if location not in locations:
            raise CalibrationError(f"{path}: {vessel} location {location!r}; choose "
                                   f"{', '.join(locations)}")
        for group in ("pressure", "flow"):
            keys = [k for k in entry if k in SUMMARY_KEYS and SUMMARY_KEYS[k][0] == group]
            if keys:
                vals = np.array([_finite(entry[k], f"{path}, {vessel}.{k}") for k in keys])
                series.append(Series(group, vessel, location, vals,
                                     stats=tuple(SUMMARY_KEYS[k][1] for k in keys)))
        if not any(k in SUMMARY_KEYS for k in entry):
            raise CalibrationError(f"{path}: {vessel} has no measurement; give any of "
                                   f"{', '.join(SUMMARY_KEYS)}")
        stats = dict(zip(
            [k for k in entry if k in SUMMARY_KEYS],
            [float(entry[k]) for k in entry if k in SUMMARY_KEYS], strict=True))
        if ("systolic_mmHg" in stats and "diastolic_mmHg" in stats
                and not stats["systolic_mmHg"] > stats["diastolic_mmHg"]):
            raise CalibrationError(f"{path}: {vessel} systolic {stats['systolic_mmHg']:g} mmHg "
                                   f"is not above diastolic {stats['diastolic_mmHg']:g} mmHg")
    boundary = {}
    if "cardiac_output_l_min" in raw:
        co = _finite(raw["cardiac_output_l_min"], f"{path}, cardiac_output_l_min")
        sd = _finite(raw.get("cardiac_output_sd_l_min", CO_REL_SD * co),
                     f"{path}, cardiac_output_sd_l_min")
        boundary["cardiac_output"] = (co, sd)
    if "wedge_mmHg" in raw:
        wp = _finite(raw["wedge_mmHg"], f"{path}, wedge_mmHg")
        sd = _finite(raw.get("wedge_sd_mmHg", WEDGE_SD_MMHG), f"{path}, wedge_sd_mmHg")
        boundary["la_mean_pressure"] = (wp, sd)
    for k in ("cardiac_output_sd_l_min", "wedge_sd_mmHg"):
        if k in raw and k.replace("_sd", "") not in raw:
            raise CalibrationError(f"{path}: {k} is given without {k.replace('_sd', '')}")
    for name, (_v, sd) in boundary.items():
        if not sd > 0:
            raise CalibrationError(f"{path}: the sd of {name} must be positive, not {sd:g}")
    if not series and not boundary:
        raise CalibrationError(f"{path}: no measurement found")
    return Measurements(tuple(series), boundary, str(path))


def read_measurements(path: str | Path, *, vessels: Sequence[str] | None = None,
                      locations: Sequence[str] = ("proximal", "mid", "distal"),
                      period: float = PERIOD_S) -> Measurements:
    """Read and check a measurement file (CSV or JSON, module docstring).

    Raises
    ------
    CalibrationError
        For anything wrong in the file (unknown vessel, location, column or key; a value that
        is not a finite number; non-increasing times; times outside one cycle), naming it.
    """
    path = Path(path)
    if not path.is_file():
        raise CalibrationError(f"no measurement file {path}")
    if vessels is None:
        from .. import io

        vessels = io.load_network().names
    vessels = list(vessels)
    if path.suffix.lower() == ".json":
        return _read_json(path, vessels, locations)
    if path.suffix.lower() == ".csv":
        return _read_csv(path, vessels, locations, period)
    raise CalibrationError(f"{path}: give a .csv (simulate --output format) or a .json "
                           "(catheter summaries) file")


# --------------------------------------------------------------------------- forward map


def series_times(n: int = 128, period: float = PERIOD_S) -> NDArray[np.float64]:
    """True times of a surrogate series' points: solver samples ``4k`` at ``(4k + 1) T/512``."""
    return (RECORD_STRIDE * np.arange(n) + 1) * period / SOLVER_SAMPLES


def spline_matrix(targets: ArrayLike, n: int = 128, period: float = PERIOD_S
                  ) -> NDArray[np.float64]:
    """(len(targets), n) periodic cubic-spline map from a series' n points to ``targets`` [s]."""
    from scipy.interpolate import CubicSpline

    knots = series_times(n, period)
    t = np.append(knots, knots[0] + period)
    eye = np.eye(n)
    spline = CubicSpline(t, np.vstack([eye, eye[:1]]), bc_type="periodic", axis=0)
    tt = knots[0] + np.mod(np.asarray(targets, dtype=np.float64) - knots[0], period)
    return np.asarray(spline(tt))



class _PrefixBasis:
    """The design matrix of a :class:`~model.uq.marginals.TensorBasis`, evaluated along the
    tree of its multi-indices' prefixes: each distinct prefix ``(a_1..a_i)`` is one product
    of the previous prefix's column and one table column, so the shipped 8-input basis
    (1451 terms) takes about 3500 products per point instead of 8 x 1451, and the
    polynomial tables of all inputs come from one recurrence. Same values as
    ``basis.evaluate`` (to rounding), columns in the basis' own order."""

    def __init__(self, basis):
        self.marginals = basis.marginals
        alpha = np.asarray(basis.multi_indices, dtype=np.int64)
        p, d = alpha.shape
        self.degree = int(alpha.max(initial=0))
        deg = self.degree
        # recurrence coefficients of every input, padded to the largest degree
        self._a = np.zeros((deg + 1, d))
        self._sb = np.ones((deg + 2, d))
        for i, m in enumerate(self.marginals):
            n = min(m.degree, deg)
            self._a[:n + 1, i] = m.a[:n + 1]
            self._sb[1:n + 1, i] = np.sqrt(m.b[1:n + 1])
        self._centre = np.array([m.centre for m in self.marginals])
        self._half = np.array([m.half for m in self.marginals])
        kinds = [m.kind for m in self.marginals]
        self._log = np.flatnonzero([k == "log" for k in kinds])
        self._rec = np.flatnonzero([k == "reciprocal" for k in kinds])
        # the prefix tree: level i holds the distinct prefixes of length i + 1, each with its
        # parent (a column of level i - 1) and its last index
        order = np.lexsort(alpha.T[::-1])
        self._levels: list[tuple[NDArray[np.int64], NDArray[np.int64]]] = []
        parent = np.zeros(p, dtype=np.int64)
        for i in range(d):
            keys = alpha[order, :i + 1]
            _uniq, first, inverse = np.unique(keys, axis=0, return_index=True,
                                              return_inverse=True)
            inverse = inverse.reshape(-1)
            self._levels.append((parent[first], alpha[order[first], i] * d + i))
            parent = inverse
        self._cols = np.empty(p, dtype=np.int64)
        self._cols[order] = parent  # basis column -> leaf of the last level
        # the levels flattened for the kernel
        self._parents = np.concatenate([lv[0] for lv in self._levels]).astype(np.int64)
        self._tcols = np.concatenate([lv[1] for lv in self._levels]).astype(np.int64)
        self._starts = np.cumsum([0] + [len(lv[0]) for lv in self._levels]).astype(np.int64)

    def tables(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """(k, (degree + 1) * d): p_n(x_i) at column ``n * d + i``."""
        s = x.copy()
        if self._log.size:
            s[:, self._log] = np.log(x[:, self._log])
        if self._rec.size:
            s[:, self._rec] = 1.0 / x[:, self._rec]
        s = (s - self._centre) / self._half
        k, d = s.shape
        out = np.empty((k, self.degree + 1, d))
        orthonormal_tables(s, self._a, self._sb, out)
        return out.reshape(k, -1)

    def shares_tables(self, other: _PrefixBasis) -> bool:
        """Whether this basis' tables are the leading columns of ``other``'s (the same
        inputs, maps and recurrences, up to this basis' degree): then :meth:`leaves` can
        take ``other.tables(x)``."""
        n = self.degree
        return bool(
            other.degree >= n and self._a.shape[1] == other._a.shape[1]
            and np.array_equal(self._log, other._log) and np.array_equal(self._rec, other._rec)
            and np.array_equal(self._centre, other._centre)
            and np.array_equal(self._half, other._half)
            and np.array_equal(self._a[:n], other._a[:n])
            and np.array_equal(self._sb[1:n + 1], other._sb[1:n + 1]))

    def leaves(self, x: ArrayLike, table: NDArray | None = None) -> NDArray[np.float64]:
        """The design matrix with its columns in the tree's leaf order (see :meth:`rows`);
        ``table``: this basis' tables at x, or those of a basis it shares them with."""
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        if table is None:
            table = self.tables(x)
        if len(x) >= PREFIX_POINTS:  # points last (the result is its transposed view)
            q_t = np.empty((len(self._cols), len(x)))
            prefix_products_t(np.ascontiguousarray(table.T), self._parents, self._tcols,
                              self._starts, q_t)
            return q_t.T
        q = np.empty((len(x), len(self._cols)))
        prefix_products(np.ascontiguousarray(table), self._parents, self._tcols, self._starts, q)
        return q

    def rows(self, coef: NDArray) -> NDArray:
        """Coefficients (rows in the basis' order) reordered to the leaf order, so that
        ``leaves(x) @ rows(coef) == evaluate(x) @ coef``."""
        out = np.empty_like(coef)
        out[self._cols] = coef
        return out

    def evaluate(self, x: ArrayLike) -> NDArray[np.float64]:
        return self.leaves(x)[:, self._cols]


def modal_error_factors(modes: NDArray, sigma: NDArray, columns: NDArray[np.int64],
                        energy: float = 0.99, max_modes: int = MODAL_ERROR_MODES
                        ) -> NDArray[np.float64]:
    """Factors ``L`` (r, len(columns)) of the surrogate's error covariance over some columns
    of a group, ``L^T L ~ diag(sigma^2)`` on them, in the group's transformed units.

    The leave-one-out residuals of a POD surrogate are errors of its modal coordinates, so
    they are correlated across a group's outputs along its modes: a level or harmonic error
    of a whole waveform, not noise at each time point (at the benchmark's solver point, 90 %
    of the surrogate's MPA-pressure error lies in the span of the pressure modes, and 3 %
    along the error band's own shape). The variance of each mode's coordinate error,
    ``v_k >= 0``, is fitted to the stored per-output residual variances, ``sigma_j^2 ~
    sum_k v_k modes_kj^2 + c`` (non-negative least squares over all the group's outputs;
    ``c`` a floor for truncation). The modes carrying ``energy`` of the variance over the
    columns are kept, at most ``max_modes``.
    """
    from scipy.optimize import nnls

    m2 = np.asarray(modes, dtype=np.float64) ** 2
    sig2 = np.asarray(sigma, dtype=np.float64) ** 2
    scale = float(np.mean(sig2)) or 1.0
    v, _ = nnls(np.hstack([m2.T, np.ones((m2.shape[1], 1))]) / scale, sig2 / scale,
                maxiter=50 * m2.shape[0])
    v = v[:-1]
    block = np.asarray(modes, dtype=np.float64)[:, columns]
    share = v * np.sum(block ** 2, axis=1)
    order = np.argsort(share)[::-1]
    total = float(share.sum())
    if total <= 0.0:
        return np.zeros((0, len(columns)))
    n_keep = int(np.searchsorted(np.cumsum(share[order]) / total, energy)) + 1
    keep = order[:min(n_keep, max_modes)]
    return np.sqrt(v[keep])[:, None] * block[keep]


class _Block:
    """The outputs of one surrogate group that the data needs, in double precision."""

    def __init__(self, surrogate, group: str, columns: NDArray[np.int64],
                 basis: _PrefixBasis, err_basis: _PrefixBasis | None):
        g = surrogate._groups[group]
        # coefficients in the prefix tree's leaf order (ForwardMap evaluates its leaves)
        self.coef = basis.rows(np.asarray(g.coef, dtype=np.float64))
        self.modes = np.asarray(g.modes, dtype=np.float64)[:, columns]
        self.offset = np.asarray(g.offset, dtype=np.float64)[columns]
        self.transform = g.transform
        self.error = g.error
        self.err_coef = (err_basis.rows(np.asarray(g.error.coef, dtype=np.float64))
                         if g.error is not None and err_basis is not None else None)
        self.sigma = (np.asarray(g.error.sigma, dtype=np.float64)[columns]
                      if g.error is not None else None)
        # the input the output transform subtracts (e.g. the mean left-atrial pressure)
        self.base = surrogate.names.index(g.transform.base) if g.transform.base else None
        # the error's correlation over the columns: the error modes fitted to held-out
        # residuals where the surrogate has them (model.uq.error_modes), else the per-mode
        # model fitted to the leave-one-out variances
        modes = getattr(surrogate, "error_modes", {}).get(group) if g.error else None
        self.error_modes = modes is not None
        if modes is not None:
            self.modal = modes.factors(columns)
            self.sd = np.sqrt(modes.variance(columns))
            self.rest = np.asarray(modes.rest[columns], dtype=np.float64)
        else:
            self.modal = (modal_error_factors(g.modes, g.error.sigma, columns)
                          if g.error is not None else np.zeros((0, len(columns))))

    def scale(self, psi_err: NDArray) -> NDArray[np.float64]:
        """(k,) the error's scale ``w(x)`` at k points (``psi_err``: its basis there)."""
        return np.exp(np.clip(psi_err @ self.err_coef, -20.0, 20.0))

    def __call__(self, psi: NDArray, psi_err: NDArray | None, x: NDArray[np.float64]
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Outputs (k, m), their 1-sigma errors (k, m) and the errors' scale (k,): the
        correlated error at the k points is ``scale * slope * modal``."""
        t = (psi @ self.coef) @ self.modes + self.offset
        base = None if self.base is None else x[:, self.base]
        y = self.transform.inverse(t, base)
        if self.error is None or psi_err is None:
            return y, np.zeros_like(y), np.zeros(len(y))
        w = self.scale(psi_err)
        slope = self.transform.slope(y, base)
        if self.error_modes:  # covariance w^2 (E^T E + diag(rest)), 1-sigma directly
            return y, w[:, None] * self.sd[None, :] * slope, w
        hw = self.error.z90 * w[:, None] * self.sigma[None, :] * slope
        return y, hw / Z90, self.error.z90 * w / Z90


class _Transformed:
    """A waveform's likelihood terms at k points, its prediction still in the transformed
    space (``t`` (k, n) at the data's times): :meth:`log_density` undoes the transform and
    forms the error's variance inside the kernel
    (:func:`~model.uq.kernels.gaussian_low_rank_transformed`)."""

    __slots__ = ("t", "sb", "is_log", "scale", "modal", "rest", "pairs")

    def __init__(self, t, transform, base, scale, modal, rest, pairs):
        self.t, self.scale, self.modal, self.rest, self.pairs = t, scale, modal, rest, pairs
        self.is_log = not transform.identity
        # y = exp(t) - (shift - base); base None: the transform subtracts no input
        self.sb = transform.shift - (np.zeros(len(t)) if base is None else base)

    def log_density(self, obs: NDArray, s2: NDArray, out: NDArray) -> None:
        gaussian_low_rank_transformed(obs, self.t, self.sb, self.is_log, self.scale,
                                      self.rest, s2, self.modal, self.pairs, out)


class ForwardMap:
    """The measured quantities as functions of the inputs (the surrogate, evaluated only
    where the data needs it) and the surrogate's own 1-sigma error of each."""

    def __init__(self, surrogate, data: Measurements, period: float = PERIOD_S):
        # a multi-fidelity surrogate's linear model is too slow for MCMC: its direct part
        surrogate = getattr(surrogate, "direct", surrogate)
        # only what the likelihood needs (small, so a Posterior pickles cheaply)
        self.basis = _PrefixBasis(surrogate.basis)
        self.bounds = dict(surrogate.bounds)
        self.data = data
        layout = surrogate.layout
        cols: dict[str, list[int]] = {}
        self._where: list[tuple[str, int]] = []  # series -> (group, first column in block)
        self._ops: list[NDArray[np.float64]] = []
        for s in data.series:
            if s.group not in layout:
                raise CalibrationError(f"this surrogate has no {s.group} outputs")
            spec = layout[s.group]
            if list(spec["dims"][:2]) != ["vessel", "location"] or spec["dims"][2] != "time":
                raise CalibrationError(f"{s.group} is not a (vessel, location, time) series")
            nv, nl, nt = spec["shape"]
            v = spec["coords"]["vessel"].index(s.vessel)
            loc = spec["coords"]["location"].index(s.location)
            first = (v * nl + loc) * nt
            lst = cols.setdefault(s.group, [])
            self._where.append((s.group, len(lst)))
            lst.extend(range(first, first + nt))
            if s.times is not None:
                self._ops.append(spline_matrix(s.times, nt, period))
            else:  # summaries over the solver's own 512 samples
                self._ops.append(spline_matrix(
                    (np.arange(SOLVER_SAMPLES) + 1) * period / SOLVER_SAMPLES, nt, period))
        # (grid -> data) maps, transposed once, and their magnitudes for the error
        self._ops_t = [np.ascontiguousarray(op.T) for op in self._ops]
        self._abs_ops_t = [np.abs(op) for op in self._ops_t]
        self._nt = {g: layout[g]["shape"][2] for g in cols}
        # each group's error model has its own basis (usually one, shared): evaluated once
        self._err_bases: dict[int, _PrefixBasis] = {}
        self._err_key: dict[str, int | None] = {}
        for g in cols:
            err = surrogate._groups[g].error
            key = id(err.basis) if err is not None else None
            if key is not None and key not in self._err_bases:
                self._err_bases[key] = _PrefixBasis(err.basis)
            self._err_key[g] = key
        self.blocks = {g: _Block(surrogate, g, np.asarray(c, dtype=np.int64), self.basis,
                                 self._err_bases.get(self._err_key[g]))
                       for g, c in cols.items()}
        self.has_error = all(k is not None for k in self._err_key.values())
        # per series: the correlated error's modal factors carried to the data's times
        # (r, n_fine); the transform's slope is applied at the data, point by point
        self._modal_t = [self.blocks[g].modal[:, first:first + self._nt[g]] @ op_t
                         for (g, first), op_t in zip(self._where, self._ops_t, strict=True)]
        # With error modes, the marginal variance at the data is that of the modes carried
        # there plus the remainder's, independent at the grid points and interpolated
        # (variances through the squared weights): consistent with the factors, where an
        # interpolated sd would count a spurious independent part between the grid points.
        # Restricted to one series, the group's modes span fewer directions than there are
        # modes: rotated to the series' own principal components, those carrying
        # ERROR_MODES_ENERGY of the variance are kept and the rest joins the remainder (16
        # modes -> 10-11 on the MPA pressure; the likelihood's cost goes with their square).
        self._ff0_t, self._rest_t = [], []
        # the factors' pairwise products at the data (n_s, r (r + 1) / 2): the likelihood's
        # capacitance matrices of all points in one matrix product
        self._pairs_t: list[NDArray[np.float64] | None] = [None] * len(self._where)
        for k, ((g, first), op_t) in enumerate(zip(self._where, self._ops_t, strict=True)):
            b = self.blocks[g]
            if not b.error_modes:
                self._ff0_t.append(None)
                self._rest_t.append(None)
                continue
            fc = b.modal[:, first:first + self._nt[g]]
            _u, sv, vt = np.linalg.svd(fc, full_matrices=False)
            share = np.cumsum(sv ** 2) / max(float(np.sum(sv ** 2)), 1e-300)
            r = min(len(sv), int(np.searchsorted(share, ERROR_MODES_ENERGY)) + 1)
            fr = sv[:r, None] * vt[:r]
            rest = (b.rest[first:first + self._nt[g]]
                    + np.maximum(np.sum(fc * fc, axis=0) - np.sum(fr * fr, axis=0), 0.0))
            self._modal_t[k] = fr @ op_t
            self._pairs_t[k] = modal_pairs(self._modal_t[k])
            self._ff0_t.append(np.sum(self._modal_t[k] ** 2, axis=0))
            self._rest_t.append(rest @ op_t ** 2)
        self._shared = {k: b.shares_tables(self.basis) for k, b in self._err_bases.items()}
        # A waveform of a group with error modes is carried to the data's times in the
        # transformed space, where the fit and its error modes live: the POD modes and the
        # offset interpolated once, (modes, n_s) and (n_s,), so that each point costs a
        # (modes x n_s) product instead of a (128 x n_s) one (8 modes on the pressure). The
        # error's factors are carried there the same way (above).
        self._fine: list[tuple[NDArray[np.float64], NDArray[np.float64]] | None] = []
        for (g, first), op_t in zip(self._where, self._ops_t, strict=True):
            b = self.blocks[g]
            cut = slice(first, first + self._nt[g])
            self._fine.append((np.ascontiguousarray(b.modes[:, cut] @ op_t),
                               b.offset[cut] @ op_t) if b.error_modes else None)
        self.names = surrogate.names

    def series_values(self, x: NDArray[np.float64]
                      ) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
        """Per series, the surrogate's (k, 128) series and its 1-sigma error at k points."""
        return [(y, e) for y, e, _ in self._series(x)]

    def _series(self, x: NDArray[np.float64]) -> list[tuple[NDArray[np.float64],
                                                           NDArray[np.float64],
                                                           NDArray[np.float64]]]:
        """:meth:`series_values` with the scale (k,) of each series' correlated error."""
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        table = self.basis.tables(x)
        psi = self.basis.leaves(x, table)
        psi_err = {k: b.leaves(x, table if self._shared[k] else None)
                   for k, b in self._err_bases.items()}
        out = {g: b(psi, psi_err.get(self._err_key[g]), x) for g, b in self.blocks.items()}
        res = []
        for group, first in self._where:
            nt = self._nt[group]
            y, e, scale = out[group]
            res.append((y[:, first:first + nt], e[:, first:first + nt], scale))
        return res

    def observe(self, x: NDArray[np.float64]
                ) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
        """Per series, the predicted data (k, n_s) and the surrogate's 1-sigma error of it."""
        return [(y, e) for y, e, _ in self._observe(x, correlated=False)]

    def observe_correlated(self, x: NDArray[np.float64]) -> list[tuple[NDArray[np.float64],
                                                                       NDArray[np.float64],
                                                                       NDArray[np.float64]]]:
        """Per series, the predicted data (k, n_s), the surrogate's 1-sigma error of it, and
        its correlated part: factors (k, r, n_s) with ``F^T F`` the error covariance along
        the group's POD modes (:func:`modal_error_factors`)."""
        return self._observe(x, correlated=True)

    def _observe(self, x: NDArray[np.float64], correlated: bool | str) -> list[tuple]:
        # correlated: False, True (factors (k, r, n_s)), "separable" (a waveform's
        # factors as (scale, slope, modal, independent), formed in the likelihood's kernel;
        # independent None without error modes, and the error None where it is given), or
        # "likelihood": "separable", but a waveform with error modes at GEMM_POINTS points
        # or more as its _Transformed terms alone
        # the factors (k, r, n_s) are made only for the likelihood: a predictive band over
        # thousands of draws needs values and errors alone
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        res = []
        table = self.basis.tables(x)
        psi = self.basis.leaves(x, table)
        psi_err = {k: b.leaves(x, table if self._shared[k] else None)
                   for k, b in self._err_bases.items()}
        coefs: dict[str, tuple] = {}  # per group: fits and the error's scale at the points
        grids: dict[str, tuple] = {}  # per group: outputs on the grid, errors and scale
        for s, op_t, abs_t, modal, ff0, rest, fine_map, pairs, (group, first) in zip(
                self.data.series, self._ops_t, self._abs_ops_t, self._modal_t, self._ff0_t,
                self._rest_t, self._fine, self._pairs_t, self._where, strict=True):
            block = self.blocks[group]
            base = None if block.base is None else x[:, block.base]
            if fine_map is not None:  # error modes: the fast path in transformed space
                if group not in coefs:
                    coefs[group] = (psi @ block.coef,
                                    block.scale(psi_err[self._err_key[group]]))
                fits, scale = coefs[group]
                modes_fine, offset_fine = fine_map
                t_fine = fits @ modes_fine + offset_fine
                if (correlated == "likelihood" and s.times is not None
                        and len(x) >= GEMM_POINTS):
                    res.append((None, None, _Transformed(t_fine, block.transform, base, scale,
                                                         modal, rest, pairs)))
                    continue
                fine = block.transform.inverse(t_fine, base)
            else:
                if group not in grids:
                    grids[group] = block(psi, psi_err.get(self._err_key[group]), x)
                y, e, scale = grids[group]
                fine = y[:, first:first + self._nt[group]] @ op_t
            # the modal error in output units: the transform's slope at the data
            slope = block.transform.slope(fine, base)
            independent = None
            separable = correlated in ("separable", "likelihood") and s.times is not None
            if block.error_modes:
                amp2 = (scale[:, None] * slope) ** 2
                independent = amp2 * rest[None, :]
                # the likelihood takes the independent part and the factors, not the sum
                efine = None if separable else np.sqrt(amp2 * ff0[None, :] + independent)
            else:
                efine = e[:, first:first + self._nt[group]] @ abs_t
            factor = None
            if correlated:
                if separable:
                    res.append((fine, efine, (scale, slope, modal, independent)))
                    continue
                factor = scale[:, None, None] * slope[:, None, :] * modal[None, :, :]
            if s.times is not None:
                res.append((fine, efine, factor))
                continue
            vals, errs, facs = [], [], []
            rows = np.arange(len(fine))
            for stat in s.stats:
                if stat in ("max", "min"):
                    j = np.argmax(fine, axis=1) if stat == "max" else np.argmin(fine, axis=1)
                    vals.append(fine[rows, j])
                    errs.append(efine[rows, j])
                    if factor is not None:
                        facs.append(factor[rows, :, j])
                else:
                    vals.append(fine.mean(axis=1))
                    errs.append(efine.mean(axis=1))
                    if factor is not None:
                        facs.append(factor.mean(axis=2))
            res.append((np.stack(vals, axis=1), np.stack(errs, axis=1),
                        np.stack(facs, axis=2) if facs else None))
        return res


# --------------------------------------------------------------------------- posterior


class Posterior:
    """Log-likelihood and log-posterior on the unit cube of the inputs (+ log noise sds).

    ``theta = (u_1..u_d, log s_g for each group whose noise is estimated)``, with
    ``x = lower + u (upper - lower)``.
    """

    def __init__(self, fmap: ForwardMap, noise_sd: Mapping[str, float] | None = None):
        self.fmap = fmap
        self.names = list(fmap.names)
        self.lower = np.array([fmap.bounds[k][0] for k in self.names])
        self.upper = np.array([fmap.bounds[k][1] for k in self.names])
        groups = sorted({s.group for s in fmap.data.series})
        given = dict(noise_sd or {})
        self.fixed_noise = {g: float(given[g]) for g in groups if g in given}
        self.free_noise = [g for g in groups if g not in given]
        self.noise_names = [f"noise_sd_{g}" for g in self.free_noise]
        self.noise_bounds = np.log(np.array([NOISE_PRIOR[g] for g in self.free_noise])
                                   ).reshape(-1, 2)
        self.dim = len(self.names) + len(self.free_noise)
        self.boundary = []
        for name, (value, sd) in fmap.data.boundary.items():
            if name not in self.names:
                raise CalibrationError(
                    f"the data gives {name} (measured {value:g}), but this surrogate has fixed "
                    "boundary conditions (8 inputs); use a ten-input surrogate (--surrogate "
                    "boundary-corrected, or one built with `python -m model surrogate build "
                    "--boundary`)")
            self.boundary.append((self.names.index(name), value, sd))
        self._obs = [s.values for s in fmap.data.series]

    @property
    def labels(self) -> list[str]:
        return self.names + self.noise_names

    def to_x(self, theta: NDArray) -> NDArray[np.float64]:
        u = np.atleast_2d(theta)[:, :len(self.names)]
        return self.lower + u * (self.upper - self.lower)

    def noise(self, theta: NDArray) -> dict[str, NDArray[np.float64]]:
        theta = np.atleast_2d(theta)
        k = len(theta)
        out = {g: np.full(k, s) for g, s in self.fixed_noise.items()}
        for j, g in enumerate(self.free_noise):
            out[g] = np.exp(theta[:, len(self.names) + j])
        return out

    def in_support(self, theta: NDArray) -> NDArray[np.bool_]:
        theta = np.atleast_2d(theta)
        d = len(self.names)
        ok = np.all((theta[:, :d] >= 0) & (theta[:, :d] <= 1), axis=1)
        if self.free_noise:
            ls = theta[:, d:]
            ok &= np.all((ls >= self.noise_bounds[:, 0]) & (ls <= self.noise_bounds[:, 1]), axis=1)
        return ok

    def log_likelihood(self, theta: NDArray, *, surrogate_error: bool = True
                       ) -> NDArray[np.float64]:
        """(k,) log-likelihood (Gaussian, module docstring) at k parameter vectors."""
        theta = np.atleast_2d(np.asarray(theta, dtype=np.float64))
        ll = np.zeros(len(theta))
        ok = self.in_support(theta)
        if not ok.any():
            return np.where(ok, ll, -np.inf)
        th = theta[ok]
        x = self.to_x(th)
        noise = self.noise(th)
        # a waveform's factors as (scale, slope, modal), formed inside the kernel
        pred = self.fmap._observe(x, correlated="likelihood" if surrogate_error
                                  else "separable")
        out = np.zeros(len(th))
        for s, obs, (y, e, f) in zip(self.fmap.data.series, self._obs, pred, strict=True):
            # covariance s^2 I + diag(d) + F^T F: the modal part, and the rest of the
            # error's variance e^2 as independent (module docstring); Woodbury in the modes
            s2 = noise[s.group] ** 2
            if isinstance(f, _Transformed):
                f.log_density(obs, s2, out)
                continue
            r = obs[None, :] - y
            if isinstance(f, tuple):
                scale, slope, modal, independent = f
                if not surrogate_error:
                    e, modal, independent = np.zeros_like(r), modal[:0], None
                if independent is None:  # the error's total variance: the rest independent
                    gaussian_low_rank_separable(r, e * e, s2, scale, slope, modal, False, out)
                else:
                    gaussian_low_rank_separable(r, independent, s2, scale, slope, modal, True,
                                                out)
                continue
            if not surrogate_error:
                e, f = np.zeros_like(e), f[:, :0]
            gaussian_low_rank(r, e * e, s2, np.ascontiguousarray(f), out)
        for j, value, sd in self.boundary:
            z = (x[:, j] - value) / sd
            out += -0.5 * (z * z + math.log(2 * math.pi * sd * sd))
        ll[ok] = out
        ll[~ok] = -np.inf
        return ll

    def log_posterior(self, theta: NDArray) -> NDArray[np.float64]:
        """Uniform priors (on u and on log noise sd): the log-likelihood inside the support."""
        theta = np.atleast_2d(theta)
        if len(theta) <= CHUNK:
            return self.log_likelihood(theta)
        return np.concatenate([self.log_likelihood(theta[i:i + CHUNK])
                               for i in range(0, len(theta), CHUNK)])

    def draw_prior(self, n: int, seed: int) -> NDArray[np.float64]:
        from scipy.stats import qmc

        u = qmc.Sobol(self.dim, scramble=True, seed=seed).random(n)
        d = len(self.names)
        if self.free_noise:
            lo, hi = self.noise_bounds[:, 0], self.noise_bounds[:, 1]
            u[:, d:] = lo + u[:, d:] * (hi - lo)
        return u

    # The sampler works on z = logit of each coordinate scaled to [0, 1]: the prior walls
    # become smooth tails (uniform prior -> logistic density), which ensemble moves handle.
    def to_z(self, theta: NDArray) -> NDArray[np.float64]:
        box = np.array(self.box())
        u = (np.atleast_2d(theta) - box[:, 0]) / (box[:, 1] - box[:, 0])
        u = np.clip(u, 1e-9, 1 - 1e-9)
        return np.log(u) - np.log1p(-u)

    def from_z(self, z: NDArray) -> NDArray[np.float64]:
        box = np.array(self.box())
        u = 0.5 * (1.0 + np.tanh(0.5 * np.atleast_2d(z)))  # the logistic function, no overflow
        return box[:, 0] + u * (box[:, 1] - box[:, 0])

    def log_posterior_z(self, z: NDArray) -> NDArray[np.float64]:
        """The log-posterior density in z (the uniform prior's Jacobian included)."""
        z = np.atleast_2d(z)
        log_jac = -np.sum(np.logaddexp(0.0, z) + np.logaddexp(0.0, -z), axis=1)
        theta = self.from_z(z)
        lp = self.log_posterior(theta)
        return np.where(np.isfinite(log_jac), lp + log_jac, -np.inf)

    def box(self) -> list[tuple[float, float]]:
        return [(0.0, 1.0)] * len(self.names) + [tuple(b) for b in self.noise_bounds]


def _maximise(fun: Callable[[NDArray], NDArray], start: NDArray, bounds, fixed: dict[int, float]
              | None = None, maxiter: int = 200) -> tuple[NDArray, float]:
    """Maximise a batched function over a box by L-BFGS-B with batched forward differences;
    ``fixed`` coordinates are held at their values (a profile)."""
    from scipy.optimize import minimize

    fixed = fixed or {}
    free = [i for i in range(len(start)) if i not in fixed]
    full = np.array(start, dtype=np.float64)
    for i, v in fixed.items():
        full[i] = v
    h = 1e-6

    def embed(z):
        out = np.repeat(full[None, :], len(z), axis=0)
        out[:, free] = z
        return out

    lo = np.array([bounds[i][0] for i in free])
    hi = np.array([bounds[i][1] for i in free])

    def f_and_g(z):
        z = np.clip(z, lo, hi)
        step = np.where(z + h <= hi, h, -h)
        pts = np.vstack([z, z + np.diag(step)])
        vals = fun(embed(pts))
        f0 = vals[0]
        if not np.isfinite(f0):
            return 1e300, np.zeros_like(z)
        g = (vals[1:] - f0) / step
        g = np.where(np.isfinite(g), g, 0.0)
        return -f0, -g

    res = minimize(f_and_g, full[free], jac=True, method="L-BFGS-B",
                   bounds=list(zip(lo, hi, strict=True)), options={"maxiter": maxiter})
    best = embed(np.clip(res.x, lo, hi)[None, :])[0]
    return best, float(fun(best[None, :])[0])


@dataclass
class Calibration:
    """The result of :func:`calibrate` (see :func:`write_outputs` for the files)."""

    names: list[str]
    labels: list[str]
    samples: NDArray[np.float64]  # (n, len(labels)) physical units (noise sd in its unit)
    chains: NDArray[np.float64]  # (walkers, draws, len(labels)) after burn-in
    map_theta: NDArray[np.float64]
    map_values: dict[str, float]
    map_log_likelihood: float
    parameters: dict[str, dict[str, Any]]
    diagnostics: dict[str, Any]
    profiles: dict[str, dict[str, Any]]
    data: Measurements
    verify: dict[str, Any] = field(default_factory=dict)
    predictive: list[dict[str, NDArray]] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    surrogate: str = ""

    def summary(self) -> dict[str, Any]:
        return {"parameters": self.parameters, "diagnostics": self.diagnostics,
                "verify": self.verify, "data": self.data.describe(),
                "map": self.map_values, "map_log_likelihood": self.map_log_likelihood,
                "profiles": {k: {"grid": list(map(float, v["grid"])),
                                 "log_likelihood": list(map(float, v["log_likelihood"])),
                                 "ci95": v["ci95"], "verdict": v["verdict"]}
                             for k, v in self.profiles.items()},
                "surrogate": self.surrogate, "timings_s": self.timings}


def _physical(post: Posterior, theta: NDArray) -> NDArray[np.float64]:
    theta = np.atleast_2d(theta)
    d = len(post.names)
    out = np.empty_like(theta)
    out[:, :d] = post.to_x(theta)
    out[:, d:] = np.exp(theta[:, d:])
    return out


def _profile(post: Posterior, map_theta: NDArray, ll_max: float, n_grid: int,
             draws: NDArray | None = None, maxiter: int = PROFILE_MAXITER, workers: int = 1
             ) -> dict[str, dict[str, Any]]:
    """Profile log-likelihood of each input over its prior (others re-optimised), the
    inputs in ``workers`` processes.

    The profile is a maximum, and a local optimiser can stop short of it: each grid point
    is optimised from two starts, and the better kept: the previous grid point's optimum (a
    warm start along the profile) and the posterior draw (``draws``, theta) with the highest
    likelihood in that grid cell, or the MAP with the input moved there where the cell has
    no draw. A profile from the warm start alone moved by a whole grid step for data that
    differed in the 13th digit."""
    args = _profile_args(post, map_theta, ll_max, n_grid, draws, maxiter)
    if workers > 1 and len(args) > 1:
        with _pool_or(None, min(workers, len(args))) as pool:
            entries = list(pool.map(_profile_worker, args))
    else:
        entries = [_profile_input(*a) for a in args]
    return dict(zip(post.names, entries, strict=True))


def _profile_args(post: Posterior, map_theta: NDArray, ll_max: float, n_grid: int,
                  draws: NDArray | None = None, maxiter: int = PROFILE_MAXITER) -> list[tuple]:
    """The arguments of :func:`_profile_input` for each input (:func:`_profile`)."""
    ll_draws = post.log_likelihood(draws) if draws is not None and len(draws) else None
    return [(post, i, map_theta, ll_max, n_grid, draws, ll_draws, maxiter)
            for i in range(len(post.names))]


def _profile_worker(args: tuple) -> dict[str, Any]:
    """:func:`_profile_input` in a worker process, on one BLAS thread (small products, many
    times: a threaded BLAS only stalls beside another process)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1, user_api="blas"):
        return _profile_input(*args)


def _profile_input(post: Posterior, i: int, map_theta: NDArray, ll_max: float, n_grid: int,
                   draws: NDArray | None, ll_draws: NDArray | None, maxiter: int
                   ) -> dict[str, Any]:
    """The profile of input ``i`` (:func:`_profile`)."""
    box = post.box()
    # the grid and the MAP's own value, where the profile is the maximum: a profile
    # narrower than the grid's spacing then still holds the MAP, never a grid point
    # beside it
    grid = np.union1d(np.linspace(0.0, 1.0, n_grid), [float(map_theta[i])])
    half = 0.5 / max(1, n_grid - 1)
    prof = np.full(len(grid), -np.inf)
    thetas = np.tile(map_theta, (len(grid), 1))
    start_idx = int(np.searchsorted(grid, map_theta[i]))
    prof[start_idx] = ll_max

    # the posterior's conditional mean of the others given this input (linear in the
    # draws): a start on a ridge where the others move with it, which neither the MAP nor a
    # neighbour's optimum is when the ridge is narrow (alpha with beta)
    lo_box, hi_box = np.array(box).T
    if ll_draws is not None and len(draws) > post.dim + 1:
        mu = draws.mean(axis=0)
        cov = np.cov(draws, rowvar=False)
        slope = cov[:, i] / cov[i, i] if cov[i, i] > 0 else np.zeros(post.dim)
    else:
        mu = slope = None

    def optimum(value, warm, lo, hi):
        # from the warm start, the conditional mean, and the best draw with the input in
        # [lo, hi] (or where there is none, the posterior's tail, the MAP moved there)
        near = (np.flatnonzero((draws[:, i] >= lo) & (draws[:, i] <= hi))
                if ll_draws is not None else np.empty(0, dtype=np.int64))
        starts = [warm, draws[near[np.argmax(ll_draws[near])]] if near.size else map_theta]
        if mu is not None:
            starts.append(np.clip(mu + slope * (value - mu[i]), lo_box, hi_box))
        best_theta, best = warm, -np.inf
        for s in starts:
            theta, val = _maximise(post.log_likelihood, s, box, {i: value}, maxiter=maxiter)
            if val > best:
                best_theta, best = theta, val
        return best_theta, best

    for direction in (range(start_idx + 1, len(grid)), range(start_idx - 1, -1, -1)):
        warm = map_theta.copy()
        for j in direction:
            warm, prof[j] = optimum(grid[j], warm, grid[j] - half, grid[j] + half)
            thetas[j] = warm
    # each end of the interval located by bisection between the grid points around it:
    # a profile can fall off a cliff between two grid points, where interpolating the
    # deviance linearly would move the end by most of a grid step
    ll_top = max(ll_max, float(np.max(prof)))
    inside = 2.0 * (ll_top - prof) <= CHI2_1_95
    extra_u, extra_l = [], []
    idx = np.flatnonzero(inside)
    for j_in, j_out in ((idx[0], idx[0] - 1), (idx[-1], idx[-1] + 1)) if idx.size else ():
        # only where the deviance jumps past twice the threshold in one grid step; below
        # that the profile is smooth enough there for the linear interpolation
        if not 0 <= j_out < len(grid) or 2.0 * (ll_top - prof[j_out]) <= 2 * CHI2_1_95:
            continue
        u_in, u_out, warm = grid[j_in], grid[j_out], thetas[j_in]
        for _ in range(PROFILE_BISECTIONS):
            mid = 0.5 * (u_in + u_out)
            theta, val = optimum(mid, warm, min(u_in, u_out), max(u_in, u_out))
            extra_u.append(mid)
            extra_l.append(val)
            if 2.0 * (ll_top - val) <= CHI2_1_95:
                u_in, warm = mid, theta
            else:
                u_out = mid
    if extra_u:
        order = np.argsort(np.concatenate([grid, extra_u]), kind="stable")
        grid = np.concatenate([grid, extra_u])[order]
        prof = np.concatenate([prof, extra_l])[order]
    ll_top = max(ll_max, float(np.max(prof)))
    inside = 2.0 * (ll_top - prof) <= CHI2_1_95
    lo_u, hi_u = _interval(grid, 2.0 * (ll_top - prof), inside)
    closed = bool(not inside[0] and not inside[-1])
    lo_b, hi_b = post.lower[i], post.upper[i]
    return {"grid": lo_b + grid * (hi_b - lo_b), "log_likelihood": prof,
            "ci95": [float(lo_b + lo_u * (hi_b - lo_b)), float(lo_b + hi_u * (hi_b - lo_b))],
            "verdict": "identifiable" if closed else "practically non-identifiable",
            "reaches": [bool(inside[0]), bool(inside[-1])]}


def _interval(grid: NDArray, dev: NDArray, inside: NDArray) -> tuple[float, float]:
    """Where the deviance crosses the chi-square threshold, by linear interpolation."""
    idx = np.flatnonzero(inside)
    if idx.size == 0:
        j = int(np.argmin(dev))
        return float(grid[j]), float(grid[j])
    a, b = int(idx[0]), int(idx[-1])

    def cross(i_in, i_out):
        d_in, d_out = dev[i_in] - CHI2_1_95, dev[i_out] - CHI2_1_95
        w = d_in / (d_in - d_out) if np.isfinite(d_out) and d_out != d_in else 0.0
        return float(grid[i_in] + w * (grid[i_out] - grid[i_in]))

    lo = float(grid[0]) if a == 0 else cross(a, a - 1)
    hi = float(grid[-1]) if b == len(grid) - 1 else cross(b, b + 1)
    return lo, hi


def _laplace_scale(post: Posterior, z0: NDArray) -> NDArray[np.float64]:
    """A square root of the Laplace covariance at z0 (finite-difference Hessian of the
    log-posterior in z); flat directions (non-identifiable ones) get the prior's scale."""
    d = post.dim
    h = 1e-3
    eye = np.eye(d) * h
    pts = [z0]
    for i in range(d):
        pts += [z0 + eye[i], z0 - eye[i]]
        for j in range(i):
            pts += [z0 + eye[i] + eye[j]]
    f = post.log_posterior_z(np.array(pts))
    f0 = f[0]
    fp = np.array([f[1 + 2 * i + i * (i - 1) // 2] for i in range(d)])
    fm = np.array([f[2 + 2 * i + i * (i - 1) // 2] for i in range(d)])
    H = np.diag((fp - 2 * f0 + fm) / h**2)
    for i in range(d):
        base = 3 + 2 * i + i * (i - 1) // 2
        for j in range(i):
            fij = f[base + j]
            H[i, j] = H[j, i] = (fij - fp[i] - fp[j] + f0) / h**2
    if not np.all(np.isfinite(H)):
        return np.eye(d) * 0.05
    evals, evecs = np.linalg.eigh(-0.5 * (H + H.T))
    var = 1.0 / np.clip(evals, 1.0 / PRIOR_Z_SD**2, None)  # at most the prior's spread
    return evecs * np.sqrt(var)[None, :]


#: Mixture of moves of the sampler: emcee's differential evolution, with snooker updates
#: for curved ridges (ter Braak & Vrugt 2008; :class:`model.uq.moves.SnookerMove`, not
#: emcee 3.1.6's DESnookerMove, whose stationary law is not the target), and the KDEMove
#: (emcee's, computed directly in model.uq.moves), proposals drawn from a Gaussian kernel
#: density estimate of the other half of the ensemble (an independence proposal: it jumps
#: across a broad posterior at once, where the others random-walk). On the MPA-waveform
#: posterior DE and snooker gave half the autocorrelation time of the stretch move, per
#: step, in the parameters' own box; with MIN_WALKERS walkers the KDE moves cut the time per
#: autocorrelation time of a broad posterior by 30 % (1.15 -> 0.82 s, 24 -> 96 walkers;
#: more walkers without them did not).
MOVES: tuple[tuple[str, float], ...] = (("DEMove", 0.3), ("SnookerMove", 0.2),
                                        ("KDEMove", 0.5))


def make_moves(moves: Sequence[tuple[str, float]] = MOVES) -> list[tuple[Any, float]]:
    """emcee move objects of a :data:`MOVES`-like table (names of emcee moves, or of
    :mod:`model.uq.moves`)."""
    import emcee

    from . import moves as own

    return [((getattr(own, name) if hasattr(own, name) else getattr(emcee.moves, name))(), w)
            for name, w in moves]


#: Burn-in: at least this many autocorrelation times, and at least this fraction, of the
#: chain are discarded before the kept draws (at most half of it: a chain too short for
#: that is also too short for the STEPS_PER_TAU criterion).
BURN_TAUS, BURN_FRACTION = 5.0, 0.1


#: Walkers of each ensemble: at least MIN_WALKERS, and WALKERS_PER_DIM per dimension (each
#: half of the ensemble, from which the moves draw their pairs, must span all d directions,
#: so at least d + 1 walkers). The likelihood's cost per call is mostly fixed (12 points
#: 0.30 ms, 48 points 0.67-0.77 ms on the 512-point MPA waveform), and the KDE moves'
#: density estimate needs many walkers: 96 cost 2.1-2.5 ms a step (3.3 ms before the
#: matrix-product kernels and vectorised moves), for an autocorrelation time (in steps)
#: 3.5 times shorter on a broad posterior than 24 walkers'.
MIN_WALKERS, WALKERS_PER_DIM = 96, 3


#: Each ensemble stores one draw per THIN steps. The posteriors' autocorrelation times are
#: tens to hundreds of steps, so the stored draws lose next to nothing, and the chain the
#: convergence test transforms is THIN times shorter. Autocorrelation times, burn-in and
#: steps are reported in steps; ``draws_kept`` counts stored draws.
THIN = 5


#: An ensemble not converged after PILOT_STEPS steps fits a
#: :class:`~model.uq.moves.QuadraticShear` to PILOT_DRAWS of its draws after burn-in (at most
#: SHEARED_DIRECTIONS thin directions, each where a quadratic of the straight ones explains
#: more than CURVATURE_SHARE of its variance) and, where it finds such a curved ridge, goes
#: on in those coordinates from walkers restarted at pilot draws (:func:`_ensemble`). On the
#: hardest of 16 solver-made MPA waveforms (its thinnest direction, sd 0.014 of the box, 82 %
#: a quadratic of the others; 5 % acceptance) the autocorrelation time fell from 290-370 to
#: 165-235 steps. A second sheared direction helped there a little and, on a posterior in a
#: corner of the prior, doubled it (walkers stuck at the curved walls): one is straightened.
PILOT_STEPS, PILOT_DRAWS, CURVATURE_SHARE, SHEARED_DIRECTIONS = 3000, 8000, 0.25, 1


#: The convergence criteria besides STEPS_PER_TAU: rank-normalised split R-hat below
#: RHAT_MAX (walkers as chains), bulk ESS at least ESS_MIN. An ensemble stops only where
#: its own R-hat is below RHAT_STOP (a margin: the ensembles are judged together).
RHAT_MAX, RHAT_STOP, ESS_MIN = 1.05, 1.04, 400


#: An ensemble tests convergence after growing by this share of its steps (its
#: autocorrelation time over the whole chain costs O(steps log steps) each time).
CHECK_GROWTH = 0.1


#: An ensemble stops when its kept draws are this many times STEPS_PER_TAU autocorrelation
#: times long (by its own estimate), so that the ensembles' draws together pass it.
STOP_MARGIN = 1.1


class _pool_or:
    """``with _pool_or(pool, n) as ex``: ``pool`` itself (left running), or a new pool of
    ``n`` spawned processes, shut down on exit."""

    def __init__(self, pool, n: int):
        self._given, self._n, self._own = pool, n, None

    def __enter__(self):
        if self._given is not None:
            return self._given
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        self._own = ProcessPoolExecutor(self._n, mp_context=mp.get_context("spawn"))
        return self._own

    def __exit__(self, *exc):
        if self._own is not None:
            self._own.shutdown(wait=True, cancel_futures=True)
        return False


def _warm_worker() -> None:
    """A worker's imports, done while the parent finds the MAP (a spawned process starts
    bare: the first task would otherwise pay them)."""
    import emcee  # noqa: F401
    import threadpoolctl  # noqa: F401


def _integrated_time(chain: NDArray, c: float = 5.0) -> NDArray[np.float64]:
    """Integrated autocorrelation time of a (steps, walkers, dim) chain: emcee's estimator
    (``emcee.autocorr.integrated_time(chain, c=5, tol=0)``: per parameter, the walkers'
    normalised autocorrelation functions averaged, summed up to Sokal's automatic window
    ``M >= c tau``), computed with real transforms of all walkers at once, zero-padded to
    a fast length >= 2 steps instead of emcee's power of two (the same correlations, 2-3x
    less time). Infinite for a parameter where some walker did not move at all (its
    autocorrelation is 0 / 0: not a chain that has mixed, and never a converged one)."""
    from scipy import fft

    n_t, _, n_d = chain.shape
    n_fft = fft.next_fast_len(2 * n_t, real=True)
    lags = np.arange(n_t)
    tau = np.empty(n_d)
    for d in range(n_d):
        x = chain[:, :, d]
        if np.any(np.all(x == x[:1], axis=0)):  # a walker that never moved
            tau[d] = np.inf
            continue
        x = x - x.mean(axis=0)
        f = fft.rfft(x, n=n_fft, axis=0)
        acf = fft.irfft(f.real ** 2 + f.imag ** 2, n=n_fft, axis=0)[:n_t]
        with np.errstate(invalid="ignore", divide="ignore"):
            taus = 2.0 * np.cumsum((acf / acf[0]).mean(axis=1)) - 1.0
        inside = lags < c * taus
        tau[d] = taus[int(np.argmin(inside)) if inside.any() else n_t - 1]
    return np.where(np.isfinite(tau), tau, np.inf)


def _rhat(chains: NDArray) -> NDArray[np.float64]:
    """Rank-normalised split R-hat of (walkers, draws, dim) chains, walkers as chains: per
    parameter the larger of the bulk and the tail (folded) values (Vehtari et al. 2021;
    ``arviz.rhat``'s default, equal to it), in numpy for the ensembles' stopping test."""
    from scipy.special import ndtri

    half = chains.shape[1] // 2
    split = np.concatenate([chains[:, :half], chains[:, chains.shape[1] - half:]], axis=0)

    def z_scale(a):
        # ranks 1..n, ties (rejected moves repeat a value) given their average rank
        flat = a.ravel()
        order = np.argsort(flat)  # any order: a tie group gets its average rank
        v = flat[order]
        first = np.flatnonzero(np.r_[True, v[1:] != v[:-1]])
        size = np.diff(np.r_[first, v.size])
        ranks = np.empty(v.size)
        ranks[order] = np.repeat(first + 0.5 * (size + 1), size)
        return ndtri((ranks.reshape(a.shape) - 0.375) / (a.size + 0.25))

    def classic(a):
        n = a.shape[1]
        between = n * np.var(a.mean(axis=1), ddof=1)
        within = np.mean(np.var(a, axis=1, ddof=1))
        return math.sqrt((between / within + n - 1) / n)

    out = np.empty(chains.shape[2])
    for d in range(chains.shape[2]):
        a = split[:, :, d]
        with np.errstate(invalid="ignore", divide="ignore"):
            out[d] = max(classic(z_scale(a)), classic(z_scale(np.abs(a - np.median(a)))))
    return np.where(np.isfinite(out), out, np.inf)


def _sampler(post: Posterior, nwalkers: int, seed: int, shear=None):
    """An emcee ensemble of ``nwalkers`` on the posterior, with :data:`MOVES` and its random
    state from ``seed``; in the coordinates of ``shear`` (a
    :class:`~model.uq.moves.QuadraticShear`) when given."""
    from .moves import ShearedTarget, VectorisedSampler

    log_prob = post.log_posterior if shear is None else ShearedTarget(post.log_posterior,
                                                                      shear)
    sampler = VectorisedSampler(nwalkers, post.dim, log_prob, vectorize=True,
                                moves=make_moves(MOVES))
    sampler.random_state = np.random.RandomState(seed % 2**31).get_state()
    return sampler


def _burn_in(steps: int, tau: float) -> int:
    tau = float(tau) if np.isfinite(tau) else steps
    return int(min(steps // 2, max(BURN_FRACTION * steps, BURN_TAUS * tau)))


def _ensemble(post: Posterior, z0: NDArray, start_scale: NDArray, nwalkers: int, seed: int,
              max_steps: int, chunk: int, steps_per_tau: float, seconds: float,
              log: Callable[[str], None] | None = None, verbose: bool = False
              ) -> tuple[NDArray, dict[str, Any], Any]:
    """One emcee ensemble, started from the Laplace approximation at the MAP (drawn in z and
    mapped into the box), sampling ``theta`` itself (uniform priors: a box with hard walls,
    where a posterior that piles against a prior bound stays a simple shape, while the
    logit map curls it into a long curved tail) with differential-evolution moves
    (:data:`MOVES`). Run in chunks until the draws after burn-in (:func:`_burn_in`) are
    ``steps_per_tau`` integrated autocorrelation times long (or ``max_steps``, or
    ``seconds`` of wall time: then it is reported as not converged).

    A chain that has not converged after :data:`PILOT_STEPS` becomes a pilot: where its
    draws after burn-in lie along a curved ridge (:meth:`QuadraticShear.fit
    <model.uq.moves.QuadraticShear.fit>` with :data:`CURVATURE_SHARE`), the ensemble goes
    on in the straightened coordinates as a new chain, its walkers restarted at pilot draws
    (the pilot's draws are discarded, burn-in and convergence judged on the new chain
    alone, in theta). It stops when its kept draws pass the autocorrelation criterion and
    its own R-hat is below :data:`RHAT_STOP`. Returns the kept draws (walkers, draws, dim)
    in theta, the diagnostics, and the shear (None where none was made)."""
    from threadpoolctl import threadpool_limits

    from .moves import QuadraticShear

    rng = np.random.default_rng(seed)
    p0 = post.from_z(z0[None, :] + rng.standard_normal((nwalkers, post.dim)) @ start_scale.T)
    sampler = _sampler(post, nwalkers, int(rng.integers(2**31)))
    state, tau, converged, burn = p0, np.full(post.dim, np.inf), False, 0
    shear, pilot, piloted = None, 0, False  # pilot: the steps before the shear
    mapped = np.empty((0, nwalkers, post.dim))  # the sheared chain's draws in theta
    t0 = time.perf_counter()
    if log is None and verbose:
        def log(m):
            print(f"[ensemble {seed % 1000}] {m}", flush=True)
    thin = THIN
    with threadpool_limits(1, user_api="blas"):
        # sampler.iteration counts stored draws, one per ``thin`` steps; tau and the burn-in
        # are in stored draws until reported
        while sampler.iteration == 0 or (pilot + sampler.iteration * thin < max_steps
                                         and time.perf_counter() - t0 < seconds):
            # the test transforms the whole chain (every 250 steps it took half the time
            # budget by 24,000 steps): made after every CHECK_GROWTH share of growth (at
            # least ``chunk`` steps), and never planned past the time left at the rate
            # so far
            done = sampler.iteration * thin
            steps = max(chunk, int(CHECK_GROWTH * done))
            if pilot + done:
                rate = (pilot + done) / (time.perf_counter() - t0)
                left = seconds - (time.perf_counter() - t0)
                steps = min(steps, max(chunk, int(rate * left)))
            steps = min(steps, max_steps - pilot - done)
            state = sampler.run_mcmc(state, max(1, steps // thin), progress=False,
                                     thin_by=thin)
            chain = sampler.get_chain()
            if shear is not None:  # mapped to theta once per stored draw
                mapped = np.concatenate([mapped, shear.to_theta(chain[len(mapped):])])
                chain = mapped
            # burn-in from the previous estimate of tau, then tau of what is kept: the
            # convergence test and the kept draws use the same two numbers
            burn = _burn_in(len(chain), float(np.max(tau)))
            tau = _integrated_time(chain[burn:])
            if log is not None:
                log(f"MCMC {pilot + sampler.iteration * thin} steps x {nwalkers} walkers, "
                    f"max autocorrelation time {thin * float(np.max(tau)):.0f} steps")
            # a margin over the criterion: the draws of all ensembles are judged together
            # (see _mcmc), and another ensemble's tau may come out a little longer
            if (len(chain) - burn >= STOP_MARGIN * steps_per_tau * np.max(tau)
                    and np.max(_rhat(np.swapaxes(chain[burn:], 0, 1))) < RHAT_STOP):
                converged = True
                break
            if not piloted and sampler.iteration * thin >= PILOT_STEPS:
                piloted = True
                draws = chain[burn:].reshape(-1, post.dim)
                draws = draws[rng.permutation(len(draws))[:PILOT_DRAWS]]
                fitted = QuadraticShear.fit(draws, CURVATURE_SHARE, SHEARED_DIRECTIONS)
                if fitted is not None and fitted.k:
                    shear, pilot = fitted, sampler.iteration * thin
                    if log is not None:
                        log(f"MCMC: a curved ridge ({shear.k} direction(s)); on in "
                            "straightened coordinates")
                    sampler = _sampler(post, nwalkers, int(rng.integers(2**31)), shear)
                    # the walkers start afresh at pilot draws (one may be far out in a tail
                    # where, in the new coordinates, it would stick)
                    state = shear.from_theta(draws[rng.choice(
                        len(draws), nwalkers, replace=len(draws) < nwalkers)])
                    tau, burn = np.full(post.dim, np.inf), 0
    kept = (sampler.get_chain() if shear is None else mapped)[burn:]
    return np.swapaxes(kept, 0, 1), {
        "steps": pilot + int(sampler.iteration) * thin, "burn_in": pilot + int(burn) * thin,
        "thin": thin, "pilot_steps": pilot,
        "sheared_directions": 0 if shear is None else shear.k,
        "sheared_shares": [] if shear is None else [round(v, 3) for v in shear.shares],
        "autocorrelation_time": [thin * float(t) for t in tau],
        "acceptance_fraction": float(np.mean(sampler.acceptance_fraction)),
        "autocorrelation_converged": bool(converged),
        "seconds": round(time.perf_counter() - t0, 2)}, shear


def _joined(parts: Sequence[NDArray]) -> NDArray:
    """The ensembles' kept draws side by side, (walkers, draws, dim), each cut to the
    shortest's last draws."""
    draws = min(p.shape[1] for p in parts)
    return np.concatenate([p[:, p.shape[1] - draws:] for p in parts], axis=0)


def _missing_draws(chains: NDArray, taus: NDArray | None = None) -> int:
    """Stored draws the joined chains lack for STOP_MARGIN times the convergence criterion
    (kept draws >= STEPS_PER_TAU autocorrelation times of all walkers together); ``taus``:
    those times (in stored draws), when already estimated."""
    if taus is None:
        taus = _integrated_time(np.swapaxes(chains, 0, 1))
    tau = float(np.max(taus))
    if not np.isfinite(tau):
        return 0  # a walker that never moved: more of the same does not help
    return max(0, math.ceil(STOP_MARGIN * STEPS_PER_TAU * tau) - chains.shape[1])


def _extend(post: Posterior, positions: NDArray, seed: int, draws: int, seconds: float,
            shear=None) -> NDArray:
    """``draws`` more stored draws (one per THIN steps) of an ensemble that stopped at
    ``positions`` (walkers, dim, in theta): the same chains, continued (in the coordinates
    of its ``shear``, where it had one; fewer draws if ``seconds`` run out). Returns
    (walkers, n, dim) in theta."""
    from threadpoolctl import threadpool_limits

    sampler = _sampler(post, positions.shape[0], seed, shear)
    state = positions if shear is None else shear.from_theta(positions)
    t0 = time.perf_counter()
    with threadpool_limits(1, user_api="blas"):
        while sampler.iteration < draws and time.perf_counter() - t0 < seconds:
            state = sampler.run_mcmc(state, min(draws - sampler.iteration,
                                                max(50, draws // 10)),
                                     progress=False, thin_by=THIN)
    chain = sampler.get_chain()
    return np.swapaxes(chain if shear is None else shear.to_theta(chain), 0, 1)


def _mcmc(post: Posterior, start: NDArray, *, seed: int, max_steps: int, chunk: int,
          workers: int, seconds: float, progress: Callable[[str], None], pool=None
          ) -> tuple[NDArray, dict[str, Any]]:
    """Independent ensembles (one per worker process, in ``pool`` when given) from the MAP;
    chains in theta."""
    n_ens = max(1, int(workers))
    nwalkers = max(MIN_WALKERS, WALKERS_PER_DIM * post.dim)
    z0 = post.to_z(start)[0]
    args = dict(start_scale=_laplace_scale(post, z0), nwalkers=nwalkers,
                max_steps=max_steps, chunk=chunk, steps_per_tau=STEPS_PER_TAU, seconds=seconds)
    seeds = [int(s) for s in np.random.SeedSequence(seed).generate_state(2 * n_ens)]
    t0 = time.perf_counter()
    extended, taus = 0, None
    if n_ens == 1:
        runs = [_ensemble(post, z0, seed=seeds[0], log=progress, **args)]
        chains = runs[0][0]
    else:
        progress(f"MCMC: {n_ens} independent ensembles of {nwalkers} walkers in parallel ...")
        with _pool_or(pool, n_ens) as ex:
            futures = [ex.submit(_ensemble, post, z0, seed=sd, verbose=progress is not None
                                 and progress is not _quiet, **args) for sd in seeds[:n_ens]]
            runs = [f.result() for f in futures]
            parts = [r[0] for r in runs]
            chains = _joined(parts)
            taus = _integrated_time(np.swapaxes(chains, 0, 1))
            # Each ensemble stopped on its own estimate of tau; that of all walkers together
            # can come out longer. Where every ensemble stopped converged and time is left,
            # all of them go on from where they stopped until the joined draws pass.
            need = _missing_draws(chains, taus)
            if need == 0 and np.max(_rhat(chains)) >= RHAT_MAX:
                need = max(1, chains.shape[1] // 4)  # the ensembles disagree: a quarter more
            left = seconds - (time.perf_counter() - t0)
            if need > 0 and all(r[1]["autocorrelation_converged"] for r in runs) and left > 1.0:
                progress(f"MCMC: the ensembles together need {THIN * need} more steps ...")
                futures = [ex.submit(_extend, post, part[:, -1], seed=sd, draws=need,
                                     seconds=left, shear=r[2])
                           for part, sd, r in zip(parts, seeds[n_ens:], runs, strict=True)]
                more = [f.result() for f in futures]
                parts = [np.concatenate([part, m], axis=1)
                         for part, m in zip(parts, more, strict=True)]
                extended = THIN * min(m.shape[1] for m in more)
                chains = _joined(parts)
                taus = None

    n = chains.shape[1]
    # tau of the kept draws of all walkers together (emcee's estimator averages the
    # autocorrelation over walkers: more walkers, a steadier estimate), judged as one sample
    if taus is None:
        taus = _integrated_time(np.swapaxes(chains, 0, 1))
    info = {"ensembles": n_ens, "walkers": nwalkers * n_ens,
            "moves": {name: w for name, w in MOVES},
            "space": "theta (the prior box); after a pilot of pilot_steps, where it found a "
                     "curved ridge, an ensemble in sheared coordinates (sheared_directions)",
            "pilot_steps": [r[1]["pilot_steps"] for r in runs],
            "sheared_directions": [r[1]["sheared_directions"] for r in runs],
            "sheared_shares": [r[1]["sheared_shares"] for r in runs],
            "steps": max(r[1]["steps"] for r in runs) + extended,
            "steps_joined_after_stop": extended,
            "burn_in": max(r[1]["burn_in"] for r in runs), "thin": THIN, "draws_kept": int(n),
            "autocorrelation_time": [THIN * float(t) for t in taus],
            "autocorrelation_time_per_ensemble": [r[1]["autocorrelation_time"] for r in runs],
            "steps_per_autocorrelation_time": float(n / np.max(taus)),
            "acceptance_fraction": float(np.mean([r[1]["acceptance_fraction"] for r in runs])),
            "ensembles_stopped_converged": [r[1]["autocorrelation_converged"] for r in runs],
            # the criterion on the kept draws themselves (each ensemble ran until its own
            # estimate passed it with STOP_MARGIN, or until its time was up)
            "autocorrelation_converged": bool(n >= STEPS_PER_TAU * np.max(taus))}
    progress(f"MCMC: {info['steps']} steps, max autocorrelation time "
             f"{THIN * float(np.max(taus)):.0f} steps")
    return chains, info


def calibrate(data: Measurements, surrogate, *, noise_sd: Mapping[str, float] | None = None,
              samples: int = 4000, seed: int = 0, n_starts: int = 8, max_steps: int = 200000,
              mcmc_seconds: float = MCMC_SECONDS, profile_points: int = 9, verify: bool = True,
              verify_draws: int = 3, workers: int = 2,
              progress: Callable[[str], None] | None = None,
              first_answer: Callable[[dict[str, Any]], None] | None = None) -> Calibration:
    """Posterior, MAP, profile likelihoods and a solver check for measurements.

    Parameters
    ----------
    data : Measurements
        From :func:`read_measurements`.
    surrogate : Surrogate
        With an error model (the accurate surrogates).
    noise_sd : mapping group -> sd, optional
        Measurement noise sd per group ('pressure' [mmHg], 'flow' [mL/s], 'wss'); groups not
        given have theirs estimated with the parameters.
    samples : int
        Posterior samples kept (thinned from the converged chains).
    max_steps, mcmc_seconds : int, float
        Bounds of each MCMC ensemble (steps, wall seconds); a chain stopped by them before
        the convergence criteria hold is reported as not converged.
    verify : bool
        Run the full solver at the MAP and ``verify_draws`` posterior draws.
    first_answer : callable, optional
        Called once the MAP is found, before the MCMC, with :func:`first_answer`'s dict (the
        MAP and the Laplace approximation's marginals): a quick answer for an interactive
        caller (the dashboard), replaced by the posterior when the chains are done.
    """
    from threadpoolctl import threadpool_limits

    # small matrix products, many times: a threaded BLAS only stalls on a busy machine
    with threadpool_limits(1, user_api="blas"):
        return _calibrate(data, surrogate, noise_sd=noise_sd, samples=samples, seed=seed,
                          n_starts=n_starts, max_steps=max_steps, mcmc_seconds=mcmc_seconds,
                          profile_points=profile_points,
                          verify=verify, verify_draws=verify_draws, workers=workers,
                          progress=progress, first_answer=first_answer)


def _quiet(_message: str) -> None:
    pass


def _calibrate(data, surrogate, *, workers, **kwargs) -> Calibration:
    """:func:`_calibrate_in` with one pool of ``workers`` spawned processes for all its
    parallel stages (the MCMC ensembles, the profiles and the solver check), started
    before the MAP so that its processes' imports overlap with it."""
    if workers <= 1:
        return _calibrate_in(data, surrogate, workers=workers, pool=None, **kwargs)
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    pool = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"))
    try:
        for _ in range(workers):  # processes start on demand: one per task
            pool.submit(_warm_worker)
        return _calibrate_in(data, surrogate, workers=workers, pool=pool, **kwargs)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _calibrate_in(data, surrogate, *, noise_sd, samples, seed, n_starts, max_steps,
                  mcmc_seconds, profile_points, verify, verify_draws, workers, progress,
                  pool, first_answer=None) -> Calibration:
    say = progress or _quiet
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    if not surrogate.has_error_model:
        raise CalibrationError("the surrogate has no error model; use an accurate surrogate "
                               "(the shipped corrected/reference ones)")
    fmap = ForwardMap(surrogate, data)
    post = Posterior(fmap, noise_sd)
    # MAP: the best points of a prior screen, polished by L-BFGS-B
    screen = post.draw_prior(1024, seed)
    lp = post.log_posterior(screen)
    starts = screen[np.argsort(lp)[::-1][:n_starts]]
    best_theta, best = None, -np.inf
    box = post.box()
    for s in starts:
        theta, val = _maximise(post.log_posterior, s, box)
        if val > best:
            best_theta, best = theta, val
    assert best_theta is not None
    timings["map_s"] = round(time.perf_counter() - t0, 2)
    say(f"MAP log-likelihood {best:.2f} ({timings['map_s']} s)")
    if first_answer is not None:
        first_answer(laplace_answer(post, best_theta, best, seed))
    t1 = time.perf_counter()
    chains, mc = _mcmc(post, best_theta, seed=seed, max_steps=max_steps, chunk=250,
                       workers=workers, seconds=mcmc_seconds, progress=say, pool=pool)
    # the chains may find a better point than the optimiser
    flat = chains.reshape(-1, post.dim)
    lp_flat = post.log_posterior(flat[:: max(1, len(flat) // 4000)])
    if lp_flat.max() > best:
        j = int(np.argmax(lp_flat))
        best_theta, best = _maximise(post.log_posterior,
                                     flat[:: max(1, len(flat) // 4000)][j], box)
    timings["mcmc_s"] = round(time.perf_counter() - t1, 2)
    rng = np.random.default_rng(seed + 1)
    pick = rng.choice(len(flat), size=min(samples, len(flat)), replace=len(flat) < samples)
    kept = _physical(post, flat[pick])
    t2 = time.perf_counter()
    preset = str(surrogate.metadata.get("preset", "corrected"))
    draws = flat[pick[:verify_draws]] if verify_draws else np.empty((0, post.dim))
    verify_points = _verify_points(post, best_theta, draws) if verify else None
    prof_args = _profile_args(post, best_theta, best, profile_points,
                              draws=flat[:: max(1, len(flat) // 2000)])
    if pool is not None:
        # the solver check first (its runs are the longest tasks), then the profiles; the
        # diagnostics and the predictive band meanwhile here
        if verify_points is not None:
            say(f"verifying with the full solver at {len(verify_points[1])} point(s) ...")
            solves = [pool.submit(_solve_point, p, preset) for p in verify_points[1]]
        prof_futures = [pool.submit(_profile_worker, a) for a in prof_args]
    diag = _diagnostics(post, chains, mc)
    predictive = _predictive(post, best_theta, flat[pick[:400]])
    if pool is not None:
        profiles = dict(zip(post.names, [f.result() for f in prof_futures], strict=True))
    else:
        profiles = dict(zip(post.names, [_profile_input(*a) for a in prof_args], strict=True))
    timings["profiles_s"] = round(time.perf_counter() - t2, 2)
    map_x = _physical(post, best_theta)[0]
    params = {}
    for j, name in enumerate(post.labels):
        col = kept[:, j]
        q05, q50, q95 = np.quantile(col, [0.05, 0.5, 0.95])
        entry = {"mean": float(col.mean()), "sd": float(col.std(ddof=1)), "q05": float(q05),
                 "q50": float(q50), "q95": float(q95), "map": float(map_x[j])}
        if name in profiles:
            entry["identifiable"] = profiles[name]["verdict"] == "identifiable"
            entry["verdict"] = profiles[name]["verdict"]
            entry["ci95_profile"] = profiles[name]["ci95"]
            entry["prior"] = [float(post.lower[j]), float(post.upper[j])]
        params[name] = entry
    result = Calibration(
        names=post.names, labels=post.labels, samples=kept, chains=_physical_chains(post, chains),
        map_theta=best_theta, map_values={k: float(v) for k, v in zip(post.labels, map_x,
                                                                      strict=True)},
        map_log_likelihood=float(best), parameters=params, diagnostics=diag, profiles=profiles,
        data=data, timings=timings, surrogate=str(surrogate.metadata.get("preset", "")))
    result.predictive = predictive
    if verify_points is not None:
        t3 = time.perf_counter()
        if pool is not None:
            sols = [f.result() for f in solves]
            result.verify = _verify_report(post, *verify_points, sols, preset)
        else:
            result.verify = _verify(post, best_theta, draws, surrogate, workers, say)
        timings["verify_s"] = round(time.perf_counter() - t3, 2)
    timings["total_s"] = round(time.perf_counter() - t0, 2)
    return result


def laplace_answer(post: Posterior, map_theta: NDArray, map_ll: float, seed: int = 0,
                   n: int = 2000) -> dict[str, Any]:
    """The quick answer at the MAP: its values, the marginals of the Laplace approximation
    (a Gaussian in the logit coordinates, mapped into the prior box: an approximation, not
    the posterior) and each series' surrogate prediction at the MAP."""
    z0 = post.to_z(map_theta)[0]
    scale = _laplace_scale(post, z0)
    rng = np.random.default_rng(seed)
    draws = _physical(post, post.from_z(z0[None, :] + rng.standard_normal((n, post.dim))
                                        @ scale.T))
    map_x = _physical(post, map_theta)[0]
    params = {}
    for j, name in enumerate(post.labels):
        q05, q25, q50, q75, q95 = np.quantile(draws[:, j], [0.05, 0.25, 0.5, 0.75, 0.95])
        params[name] = {"map": float(map_x[j]), "q05": float(q05), "q25": float(q25),
                        "q50": float(q50), "q75": float(q75), "q95": float(q95)}
    obs = post.fmap.observe(post.to_x(map_theta))
    return {"stage": "laplace", "map": {k: float(v) for k, v in zip(post.labels, map_x,
                                                                     strict=True)},
            "map_log_likelihood": float(map_ll), "parameters": params,
            "predictive": [{"map": y[0].tolist(), "map_error": e[0].tolist()} for y, e in obs]}


def _physical_chains(post: Posterior, chains: NDArray) -> NDArray:
    w, n, d = chains.shape
    return _physical(post, chains.reshape(-1, d)).reshape(w, n, d)


def _diagnostics(post: Posterior, chains: NDArray, mc: dict[str, Any]) -> dict[str, Any]:
    import arviz as az

    with _walkers_as_chains():
        idata = az.from_dict({"posterior": {name: chains[:, :, j]
                                            for j, name in enumerate(post.labels)}})
        rhat = az.rhat(idata)
        ess = az.ess(idata)
    rh = _per_var(rhat, post.labels)
    es = _per_var(ess, post.labels)
    ok_rhat = max(rh.values()) < RHAT_MAX
    ok_ess = min(es.values()) >= ESS_MIN
    out = dict(mc)
    out.update({"rhat": rh, "ess_bulk": es, "rhat_max": max(rh.values()),
                "ess_min": min(es.values()),
                "converged": bool(mc["autocorrelation_converged"] and ok_rhat and ok_ess),
                "criteria": f"kept draws (after burn-in) >= {STEPS_PER_TAU:g} autocorrelation "
                            f"times, R-hat < {RHAT_MAX:g} (walkers as chains), bulk ESS >= "
                            f"{ESS_MIN}"})
    return out


def _per_var(tree, labels: Sequence[str]) -> dict[str, float]:
    """One number per variable from arviz's rhat/ess result (a DataTree)."""
    node = tree["posterior"] if "posterior" in getattr(tree, "children", {}) else tree
    ds = node.to_dataset() if hasattr(node, "to_dataset") else node
    return {k: float(np.asarray(ds[k]).item()) for k in labels}


def _predictive(post: Posterior, map_theta: NDArray, draws: NDArray) -> list[dict[str, NDArray]]:
    """Per series: the data's predicted values at the MAP and the 5-95 % band over draws
    (surrogate error and noise included), and the full series at the MAP."""
    x_draws = post.to_x(draws)
    obs = post.fmap.observe(x_draws)
    obs_map = post.fmap.observe(post.to_x(map_theta))
    noise = post.noise(draws)
    rng = np.random.default_rng(0)
    out = []
    for s, (y, e), (ym, em) in zip(post.fmap.data.series, obs, obs_map, strict=True):
        sd = np.sqrt(noise[s.group][:, None] ** 2 + e ** 2)
        sim = y + sd * rng.standard_normal(y.shape)
        out.append({"map": ym[0], "map_error": em[0], "q05": np.quantile(sim, 0.05, axis=0),
                    "q95": np.quantile(sim, 0.95, axis=0),
                    "mean_q05": np.quantile(y, 0.05, axis=0),
                    "mean_q95": np.quantile(y, 0.95, axis=0)})
    return out


def _solve_point(values: dict[str, float], preset: str) -> dict[str, Any]:
    from ..solver import simulate

    try:
        sol = simulate(values, preset=preset)
    except Exception as exc:  # a failed check is reported, never hidden
        return {"error": f"{type(exc).__name__}: {exc}"}
    return {"pressure": sol.pressure_mmhg, "flow": sol.blood_flow_ml_s,
            "wss": sol.wall_shear_stress(), "time": sol.time_in_cycle_s,
            "names": list(sol.network.names)}


def _solver_observe(series: Sequence[Series], sol: dict[str, Any], period: float = PERIOD_S
                    ) -> list[NDArray[np.float64]]:
    from ..labels import LOCATIONS

    out = []
    t = np.asarray(sol["time"])
    for s in series:
        arr = sol[s.group]
        if arr is None:
            raise CalibrationError(f"the solver gives no {s.group} series to check against")
        y = np.asarray(arr)[:, LOCATIONS.index(s.location), sol["names"].index(s.vessel)]
        if s.times is not None:
            tt = np.append(t, t[0] + period)
            yy = np.append(y, y[0])
            from scipy.interpolate import CubicSpline

            sp = CubicSpline(tt, yy, bc_type="periodic")
            out.append(np.asarray(sp(t[0] + np.mod(s.times - t[0], period))))
        else:
            stat = {"max": y.max(), "min": y.min(), "mean": y.mean()}
            out.append(np.array([stat[k] for k in s.stats]))
    return out


def _verify(post: Posterior, map_theta: NDArray, draws: NDArray, surrogate, workers: int,
            say: Callable[[str], None], pool=None) -> dict[str, Any]:
    """The full solver at the MAP and at posterior draws, against the data and the surrogate
    (in ``workers`` processes, or in ``pool``)."""
    xs, points = _verify_points(post, map_theta, draws)
    preset = str(surrogate.metadata.get("preset", "corrected"))
    say(f"verifying with the full solver at {len(points)} point(s) ...")
    with _pool_or(pool, max(1, min(workers, len(points)))) as ex:
        sols = list(ex.map(_solve_point, points, [preset] * len(points)))
    return _verify_report(post, xs, points, sols, preset)


def _verify_points(post: Posterior, map_theta: NDArray, draws: NDArray
                   ) -> tuple[NDArray[np.float64], list[dict[str, float]]]:
    """The inputs of the solver check: the MAP, then the draws (theta)."""
    thetas = np.vstack([map_theta[None, :], draws])
    # inside the prior box exactly: lower + u (upper - lower) at u = 1 can pass the upper
    # bound by a rounding error, which the solver's input check refuses
    xs = np.clip(post.to_x(thetas), post.lower, post.upper)
    return xs, [{k: float(v) for k, v in zip(post.names, x, strict=True)} for x in xs]


def _verify_report(post: Posterior, xs: NDArray, points: list[dict[str, float]],
                   sols: list[dict[str, Any]], preset: str) -> dict[str, Any]:
    """Solver-vs-data, surrogate-vs-data and solver-vs-surrogate RMS errors per run."""
    series = post.fmap.data.series
    sur_obs = post.fmap.observe(xs)
    runs = []
    for i, sol in enumerate(sols):
        entry: dict[str, Any] = {"point": points[i], "role": "map" if i == 0 else "draw"}
        if "error" in sol:
            entry["error"] = sol["error"]
            runs.append(entry)
            continue
        solver = _solver_observe(series, sol)
        per = {}
        for s, obs, ys, (ysur, _e) in zip(series, [s.values for s in series], solver, sur_obs,
                                           strict=True):
            key = s.group
            d = per.setdefault(key, {"solver": [], "surrogate": [], "solver_vs_surrogate": []})
            d["solver"].append(ys - obs)
            d["surrogate"].append(ysur[i] - obs)
            d["solver_vs_surrogate"].append(ys - ysur[i])
        for key, d in per.items():
            unit = {"pressure": "mmHg", "flow": "ml_s", "wss": "dyn_cm2"}[key]
            for what, vals in d.items():
                v = np.concatenate(vals)
                entry[f"{key}_rms_{unit}" if what == "solver" else
                      f"{key}_{what}_rms_{unit}"] = float(np.sqrt(np.mean(v * v)))
        if i == 0:
            entry["curves"] = {s.label: ys.tolist() for s, ys in zip(series, solver,
                                                                    strict=True)}
        runs.append(entry)
    out: dict[str, Any] = {"runs": runs, "preset": preset}
    m = runs[0]
    for k, v in m.items():
        if k.endswith(("_mmHg", "_ml_s", "_dyn_cm2")):
            out[k] = v
    if "error" in m:
        out["error"] = m["error"]
    return out


# --------------------------------------------------------------------------- outputs


def write_outputs(result: Calibration, directory: str | Path) -> list[Path]:
    """``posterior.csv``, ``summary.json``, ``posterior.nc`` and the figures into a directory."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    files = []
    path = d / "posterior.csv"
    np.savetxt(path, result.samples, delimiter=",", header=",".join(result.labels),
               comments="", fmt="%.10g")
    files.append(path)
    path = d / "summary.json"
    path.write_text(json.dumps(_jsonable(result.summary()), indent=2))
    files.append(path)
    files.append(_write_netcdf(result, d / "posterior.nc"))
    try:
        import matplotlib  # noqa: F401  (the figures extra)
    except ImportError:
        note = d / "figures-missing.txt"
        note.write_text("The figures need matplotlib: pip install 'pulmo-uq[figures]'.\n")
        return [*files, note]
    files.extend(_figures(result, d))
    return files


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


@contextlib.contextmanager
def _walkers_as_chains():
    """Silence arviz's guess that more chains than draws means misnamed dimensions: the
    walkers are the chains (192 of them), and a short run keeps fewer draws than that."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore",
                                message="Found chain dimension to be longer than draw")
        yield


def _write_netcdf(result: Calibration, path: Path) -> Path:
    import arviz as az

    with _walkers_as_chains():
        idata = az.from_dict({"posterior": {name: result.chains[:, :, j]
                                            for j, name in enumerate(result.labels)}})
    idata.attrs["map"] = json.dumps(result.map_values)
    idata.attrs["surrogate"] = result.surrogate
    idata.to_netcdf(path)
    return path


def _save(plt, fig, path: Path, tight: bool = True) -> Path:
    if tight:
        fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _figures(result: Calibration, d: Path) -> list[Path]:
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    names = result.labels
    k = len(names)
    # the lower triangle only, tick labels on the outer axes only, no tight layout: a
    # corner of 8-10 inputs otherwise takes seconds of text layout
    fig = plt.figure(figsize=(1.6 * k + 1, 1.6 * k + 1))
    grid = fig.add_gridspec(k, k, left=0.09, right=0.98, bottom=0.08, top=0.95,
                            wspace=0.08, hspace=0.08)
    fmt = matplotlib.ticker.FormatStrFormatter("%.3g")
    lims = [(float(np.min(c)), float(np.max(c))) for c in result.samples.T]
    lims = [(lo, hi) if hi > lo else (lo - 0.5, hi + 0.5) for lo, hi in lims]
    for i in range(k):
        for j in range(i + 1):
            ax = fig.add_subplot(grid[i, j])
            if i == j:
                ax.hist(result.samples[:, i], bins=30, range=lims[i], color="0.4")
                ax.axvline(result.map_values[names[i]], color="C3", lw=1)
                ax.set_yticks([])
            else:
                h, _, _ = np.histogram2d(result.samples[:, j], result.samples[:, i], bins=25,
                                         range=[lims[j], lims[i]])
                ax.imshow(h.T, origin="lower", aspect="auto", cmap="Greys",
                          extent=(*lims[j], *lims[i]), interpolation="nearest")
            ax.set_xlim(lims[j])
            ax.tick_params(labelsize=5)
            ax.xaxis.set_major_locator(plt.MaxNLocator(3))
            ax.xaxis.set_major_formatter(fmt)
            if i != j:
                ax.yaxis.set_major_locator(plt.MaxNLocator(3))
                ax.yaxis.set_major_formatter(fmt)
            if i == k - 1:
                ax.set_xlabel(names[j], fontsize=7)
            else:
                ax.set_xticklabels([])
            if j == 0 and i > 0:
                ax.set_ylabel(names[i], fontsize=7)
            elif i != j:
                ax.set_yticklabels([])
    fig.suptitle("Posterior (red: MAP)", fontsize=9)
    files.append(_save(plt, fig, d / "corner.png", tight=False))

    series = result.data.series
    fig, axes = plt.subplots(len(series), 1, figsize=(6.5, 2.6 * max(1, len(series))),
                             squeeze=False)
    curves = result.verify.get("runs", [{}])[0].get("curves", {}) if result.verify else {}
    for ax, s, pr in zip(axes[:, 0], series, result.predictive, strict=True):
        xs = s.times if s.times is not None else np.arange(len(s.values))
        ax.fill_between(xs, pr["q05"], pr["q95"], color="C0", alpha=0.25,
                        label="posterior predictive 5-95 %")
        ax.plot(xs, pr["map"], color="C0", lw=1.2, label="surrogate at MAP")
        if s.label in curves:
            ax.plot(xs, curves[s.label], color="C3", lw=1, ls="--", label="solver at MAP")
        ax.plot(xs, s.values, "k.", ms=3, label="data")
        ax.set_title(s.label, fontsize=9)
        if s.times is None:
            ax.set_xticks(xs, list(s.stats))
        else:
            ax.set_xlabel("time in cycle [s]")
        ax.set_ylabel(f"{s.group} [{NOISE_UNITS[s.group]}]")
        ax.legend(fontsize=7)
    files.append(_save(plt, fig, d / "predictive.png"))

    prof = result.profiles
    cols = 4
    rows = math.ceil(len(prof) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(10, 2.4 * rows), squeeze=False)
    top = max(result.map_log_likelihood, *(float(np.max(v["log_likelihood"]))
                                           for v in prof.values()))
    for ax, (name, p) in zip(axes.ravel(), prof.items(), strict=False):
        ax.plot(p["grid"], 2 * (top - p["log_likelihood"]), "k.-", ms=3)
        ax.axhline(CHI2_1_95, color="C3", lw=0.8)
        ax.set_ylim(0, max(3 * CHI2_1_95, 1))
        ax.set_title(f"{name}: {p['verdict']}", fontsize=8)
        ax.tick_params(labelsize=6)
    for ax in axes.ravel()[len(prof):]:
        ax.axis("off")
    fig.suptitle("Profile likelihoods: 2 (l_max - l_p); red: 95 % threshold", fontsize=9)
    files.append(_save(plt, fig, d / "profiles.png"))
    return files


def parse_noise(items: Sequence[str] | None) -> dict[str, float] | None:
    """``--noise-sd S`` (every measured group, in its unit) or ``GROUP=S`` pairs."""
    if not items:
        return None
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            v = _finite(name, "--noise-sd")
            out.update({g: v for g in NOISE_UNITS})
            continue
        if name not in NOISE_UNITS:
            raise CalibrationError(f"--noise-sd {item!r}: unknown group {name!r}; choose "
                                   f"{', '.join(NOISE_UNITS)}")
        out[name] = _finite(value, f"--noise-sd {name}")
    for g, v in out.items():
        if not v > 0:
            raise CalibrationError(f"--noise-sd {g} = {v:g} must be positive")
    return out


def choose_surrogate(measured: Measurements, preset: str) -> str:
    """The shipped surrogate a calibration uses when none is named: the preset's ten-input
    one (``boundary-PRESET``) when the data measure the cardiac output or the wedge pressure
    and it is shipped, else the preset's eight-input one."""
    from .accurate import shipped_name
    from .surrogate import surrogate_dir

    if measured.boundary:
        name = shipped_name(preset, boundary=True)
        try:
            if (surrogate_dir(name) / "metadata.json").exists():
                return name
        except FileNotFoundError:
            pass
    return preset


def run_calibration(data: str | Path, output: str | Path, *, preset: str = "corrected",
                    surrogate: str | Path | None = None, noise_sd: Sequence[str] | None = None,
                    samples: int = 4000, seed: int = 0, verify: bool = True,
                    verify_draws: int = 3, workers: int = 2, mcmc_seconds: float = MCMC_SECONDS,
                    progress: Callable[[str], None] | None = print) -> Calibration:
    """The ``calibrate`` command: check everything, then calibrate and write ``output``."""
    from .surrogate import load_surrogate

    if samples < 100:
        raise CalibrationError(f"--samples {samples} must be at least 100")
    noise = parse_noise(noise_sd)
    measured = read_measurements(data)
    surrogate = choose_surrogate(measured, preset) if surrogate is None else surrogate
    if progress is not None and surrogate != preset:
        progress(f"surrogate: {surrogate}")
    sur = load_surrogate(surrogate, fidelity="direct")  # thousands of evaluations
    fmap_check = ForwardMap(sur, measured)  # unknown groups etc. before any work
    Posterior(fmap_check, noise)  # boundary data against the surrogate's inputs
    result = calibrate(measured, sur, noise_sd=noise, samples=samples, seed=seed,
                       verify=verify, verify_draws=verify_draws, workers=workers,
                       mcmc_seconds=mcmc_seconds, progress=progress)
    write_outputs(result, output)
    return result
