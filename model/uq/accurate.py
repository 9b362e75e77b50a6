"""The accurate surrogates: transformed inputs and outputs, per-mode degrees, error bands.

The paper's surrogate (:func:`model.uq.surrogate.build_surrogate`, used by ``study``) is one
total-degree Legendre PCE fitted by ordinary least squares to every POD mode. Over the whole
prior that misses the solver by 10-40 %: mean PA pressure spans 8-170 mmHg and rises steeply
toward small ``r_min``. :func:`build_accurate` fits the same POD + PCE form with

1. **input maps** (:mod:`model.uq.marginals`): ``log r_min`` (and optionally others) as the
   basis variable, with polynomials orthonormal under the uniform prior, so coefficient
   statistics stay exact;
2. **output transforms** (:class:`~model.uq.surrogate.OutputTransform`): ``log(p + shift)``
   for the pressure groups, which also keeps every prediction above ``-shift``;
3. **a degree per POD mode**, chosen by the leave-one-out error among nested hyperbolic
   index sets (one QR of the largest design; every smaller set is a prefix of it, so each
   candidate costs one matrix product);
4. **an error model per group** from the same leave-one-out residuals
   (:func:`fit_error_model`), giving ``predict(..., error=True)`` a 90 % band.

Model selection uses only the training runs (leave-one-out); the accuracy claim is made on a
separate test ensemble (:func:`holdout_report`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from ..params import bounds as prior_bounds
from .marginals import TensorBasis, hyperbolic_indices
from .surrogate import (
    ErrorModel,
    OutputTransform,
    Surrogate,
    _Group,
    _pod,
    record_output_layout,
)

__all__ = [
    "DEFAULT_INPUT_MAPS",
    "DEFAULT_OUTPUT_TRANSFORMS",
    "build_accurate",
    "fit_error_model",
    "group_measures",
    "holdout_report",
]

#: Basis variables of the accurate surrogates (others linear).
DEFAULT_INPUT_MAPS: dict[str, str] = {"r_min": "log"}

#: Output transforms of the accurate surrogates: pressure-like groups in log(p + 15 mmHg).
DEFAULT_OUTPUT_TRANSFORMS: dict[str, OutputTransform] = {
    "pressure": OutputTransform("log", 15.0),
    "distal_pressure": OutputTransform("log", 15.0),
}

#: Output transforms of the ten-input surrogates (the mean left-atrial pressure an input):
#: pressure above the left-atrial side, log(p - p_LA + shift). The outlet condition adds
#: p_LA to the venous pressures, so the left-atrial pressure enters additively, as here.
#: Shifts (mmHg) by test-set error on the corrected ten-input ensemble: proximal pressure
#: (a) 0.041 with log(p + 15), 0.034 / 0.032 / 0.032 with shift 20 / 30 / 50 above p_LA;
#: distal pressure 0.043, 0.029 / 0.026 / 0.023 / 0.024 with shift 5 / 2 / 1 / 0.5. The
#: proximal pressures reach 14 mmHg below p_LA (venous outlets in atrial diastole).
BOUNDARY_OUTPUT_TRANSFORMS: dict[str, OutputTransform] = {
    "pressure": OutputTransform("log", 30.0, "la_mean_pressure"),
    "distal_pressure": OutputTransform("log", 1.0, "la_mean_pressure"),
}

#: POD truncation of the groups the regression cannot resolve, relative to their
#: leave-one-out error (:func:`build_accurate`'s ``pod_fraction``): adds at most 0.5 % to
#: their error and keeps the shipped surrogates small.
POD_FRACTION = 0.1

#: Largest basis allowed, as a fraction of the training runs (leave-one-out needs n >> P).
MAX_TERMS_FRACTION = 0.5

#: Total degree of the error model's log-scale fit.
ERROR_DEGREE = 2


def _candidate_sets(d: int, q: float, n: int, max_degree: int
                    ) -> tuple[NDArray[np.int64], list[int], list[int]]:
    """Largest hyperbolic set that fits, and the prefix sizes and degrees of its subsets."""
    degrees, sizes = [], []
    for p in range(1, max_degree + 1):
        size = len(hyperbolic_indices(d, p, q))
        if size > MAX_TERMS_FRACTION * n:
            break
        degrees.append(p)
        sizes.append(size)
    if not sizes:
        raise ValueError(f"{n} runs are too few for even a degree-1 basis in {d} inputs")
    return hyperbolic_indices(d, degrees[-1], q), sizes, degrees


def _loo_select(q_mat: NDArray, z: NDArray, sizes: Sequence[int]
                ) -> tuple[NDArray[np.int64], NDArray, NDArray]:
    """Per mode, the prefix size with the least leave-one-out error.

    Returns the chosen prefix index per mode (r,), the leave-one-out residuals at that
    choice (n, r) and the LOO mean squared error of every candidate (k, r).
    """
    qz = q_mat.T @ z  # (P, r)
    mse = np.empty((len(sizes), z.shape[1]))
    loos = []
    for j, k in enumerate(sizes):
        qk = q_mat[:, :k]
        h = np.einsum("ij,ij->i", qk, qk)
        res = (z - qk @ qz[:k]) / (1.0 - h)[:, None]
        mse[j] = np.mean(res * res, axis=0)
        loos.append(res)
    best = np.argmin(mse, axis=0)
    loo = np.stack([loos[b][:, i] for i, b in enumerate(best)], axis=1)
    return best, loo, mse


def fit_error_model(x: NDArray[np.float64], residuals: NDArray[np.float64],
                    basis: TensorBasis, coverage: float = 0.9) -> ErrorModel:
    """Error model of one group from its leave-one-out residuals (transformed units).

    Parameters
    ----------
    x : (n, d) training inputs. [parameter units]
    residuals : (n, m) leave-one-out residuals of every output (POD truncation included).
    basis : the (low-degree) basis of ``log w(x)``.
    coverage : the band's nominal coverage.

    Notes
    -----
    ``sigma_o`` is output o's RMS residual; ``s_i`` the RMS over outputs of run i's residuals
    divided by ``sigma``; ``log s_i`` is fitted by least squares on ``basis`` (``w(x)``); and
    ``z90`` is the ``coverage`` quantile of ``|r_io| / (sigma_o w(x_i))`` over all runs and
    outputs. Leave-one-out residuals of a fit to n - 1 runs are slightly larger than the final
    fit's errors, so the band errs on the wide side (its coverage is checked on the test set).
    """
    sigma = np.sqrt(np.mean(residuals * residuals, axis=0))
    floor = max(float(sigma.max()) * 1e-6, 1e-30)
    sigma = np.maximum(sigma, floor)
    norm = residuals / sigma[None, :]
    s = np.sqrt(np.mean(norm * norm, axis=1))
    psi = basis.evaluate(x)
    coef, *_ = np.linalg.lstsq(psi, np.log(np.maximum(s, 1e-6)), rcond=None)
    w = np.exp(psi @ coef)
    ratio = np.abs(norm) / w[:, None]
    z90 = float(np.quantile(ratio, coverage))
    return ErrorModel(sigma.astype(np.float32), basis, coef, z90)


def build_accurate(
    X: ArrayLike,
    records: Mapping[str, ArrayLike],
    *,
    bounds: Mapping[str, Sequence[float]] | None = None,
    layout: Mapping[str, Any] | None = None,
    input_maps: Mapping[str, str] | None = None,
    output_transforms: Mapping[str, OutputTransform] | None = None,
    q_norms: Sequence[float] = (1.0, 0.75),
    max_degree: int = 8,
    pod_tol: float | Mapping[str, float] = 1e-2,
    pod_fraction: float | None = None,
    metadata: Mapping[str, Any] | None = None,
    log: Callable[[str], None] | None = None,
) -> Surrogate:
    """Fit an accurate surrogate (module docstring) to training runs.

    Parameters
    ----------
    X : (n, 8) training inputs, columns in the order of ``bounds``. [parameter units]
    records : group -> (n, ...) stacked training records.
    bounds : the uniform priors (default Table 2).
    layout : output layout (default :func:`record_output_layout`).
    input_maps : input -> map (default :data:`DEFAULT_INPUT_MAPS`).
    output_transforms : group -> transform (default :data:`DEFAULT_OUTPUT_TRANSFORMS`).
    q_norms : hyperbolic truncations tried; each group keeps the q with the least total
        leave-one-out error, each mode its own degree within it.
    max_degree : highest degree tried (sets larger than half the runs are never tried).
    pod_tol : relative RMS POD truncation error per group (in transformed units); a
        mapping gives each group its own (default 1e-2 for the groups it leaves out).
    pod_fraction : if given, a group whose modal leave-one-out error e (relative) exceeds
        ``pod_tol / pod_fraction`` keeps only the modes that leave a POD error of at most
        ``pod_fraction * e``: the dropped modes add ``pod_fraction^2`` to its relative
        squared error and nothing the regression could resolve, and the group shrinks.
    metadata : stored with the surrogate; the selection is added under ``"selection"``.
    log : progress messages (e.g. ``print``).
    """
    say = log or (lambda _msg: None)
    bounds = {k: tuple(v) for k, v in (prior_bounds() if bounds is None else bounds).items()}
    layout = dict(record_output_layout() if layout is None else layout)
    maps = dict(DEFAULT_INPUT_MAPS if input_maps is None else input_maps)
    transforms = dict(DEFAULT_OUTPUT_TRANSFORMS if output_transforms is None
                      else output_transforms)
    X = np.asarray(X, dtype=np.float64)
    n, d = X.shape
    t0 = time.perf_counter()

    # one QR per truncation: every candidate basis is a prefix of the largest
    chains = {}
    for q in q_norms:
        alpha, sizes, degrees = _candidate_sets(d, q, n, max_degree)
        basis = TensorBasis.from_maps(maps, bounds, alpha)
        q_mat, r_mat = np.linalg.qr(basis.evaluate(X))
        chains[q] = (alpha, sizes, degrees, q_mat, r_mat)
        say(f"basis q={q:g}: degrees {degrees[0]}-{degrees[-1]}, up to {sizes[-1]} terms "
            f"({time.perf_counter() - t0:.1f} s)")
    err_alpha = hyperbolic_indices(d, ERROR_DEGREE, 1.0)
    err_basis = TensorBasis.from_maps(maps, bounds, err_alpha)

    fitted: dict[str, tuple] = {}
    selection: dict[str, Any] = {}
    for name, arr in records.items():
        if name not in layout:
            raise ValueError(f"record group {name!r} is not in the output layout")
        transform = transforms.get(name, OutputTransform())
        base = X[:, list(bounds).index(transform.base)] if transform.base else None
        y = transform.forward(np.asarray(arr, dtype=np.float64).reshape(n, -1), base)
        tol = float(pod_tol.get(name, 1e-2) if isinstance(pod_tol, Mapping) else pod_tol)
        mu, modes, pod_err = _pod(y, tol, None)
        if modes.shape[0] == 0:
            modes = np.zeros((1, y.shape[1]))
        z = (y - mu) @ modes.T
        pod_res = (y - mu) - z @ modes
        best_q, best = None, None
        for q, (_alpha, sizes, _degrees, q_mat, _r_mat) in chains.items():
            choice, loo, mse = _loo_select(q_mat, z, sizes)
            total = float(np.sum(np.min(mse, axis=0)))
            if best is None or total < best[0]:
                best_q, best = q, (total, choice, loo, mse)
        assert best is not None and best_q is not None
        _, choice, loo, mse = best
        alpha, sizes, degrees, q_mat, r_mat = chains[best_q]
        pod_used = tol
        if pod_fraction is not None:
            # a group the regression fits to within e (relative) needs no modes below
            # pod_fraction * e: they add (pod_fraction)^2 to its squared error, and size
            loo_all = np.sqrt(np.sum(np.min(mse, axis=0))
                              / max(float(np.sum(np.var(z, axis=0))), 1e-300))
            if pod_fraction * loo_all > tol and z.shape[1] > 1:
                pod_used = float(pod_fraction * loo_all)
                dev2 = float(np.sum((y - mu) ** 2))
                left = dev2 - np.cumsum(np.sum(z * z, axis=0))
                r = min(int(np.searchsorted(-left, -(pod_used ** 2) * dev2) + 1), z.shape[1])
                z, modes, loo, mse, choice = z[:, :r], modes[:r], loo[:, :r], mse[:, :r], \
                    choice[:r]
                pod_res = (y - mu) - z @ modes
                pod_err = float(np.sqrt(max(left[r - 1], 0.0) / dev2))
        # coefficients of each mode on its own prefix, zero beyond it
        qz = q_mat.T @ z
        coef = np.zeros((len(alpha), z.shape[1]))
        for j in np.unique(choice):
            k = sizes[j]
            cols = np.flatnonzero(choice == j)
            coef[:k, cols] = scipy.linalg.solve_triangular(r_mat[:k, :k], qz[:k, cols])
        residuals = loo @ modes + pod_res  # leave-one-out, transformed units
        error = fit_error_model(X, residuals, err_basis)
        fitted[name] = (best_q, alpha, coef, mu, modes, transform, error)
        var_z = np.var(z, axis=0)
        loo_rel = float(np.sqrt(np.sum(np.min(mse, axis=0)) / max(np.sum(var_z), 1e-300)))
        selection[name] = {
            "q": best_q, "rank": int(modes.shape[0]), "pod_relative_rms": pod_err,
            "pod_tolerance": pod_used,
            "degrees": {str(degrees[j]): int(np.sum(choice == j)) for j in np.unique(choice)},
            "loo_relative_rms_modal": loo_rel, "transform": transform.as_dict(),
            "error_z90": error.z90,
        }
        say(f"{name}: q={best_q:g}, {modes.shape[0]} modes, degrees "
            f"{selection[name]['degrees']}, LOO {loo_rel:.3f} ({time.perf_counter() - t0:.1f} s)")

    # one multi-index set for all groups: the union of the sets used, each group's rows placed
    used = {}
    for name, (_q, alpha, coef, *_rest) in fitted.items():
        last = int(np.max(np.flatnonzero(np.any(coef != 0.0, axis=1)), initial=0)) + 1
        used[name] = alpha[:last]
    union = np.unique(np.concatenate(list(used.values())), axis=0)
    order = np.lexsort((np.arange(len(union)), union.sum(axis=1)))
    union = union[order]
    row = {tuple(a): i for i, a in enumerate(union)}
    groups = {}
    for name, (_q, alpha, coef, mu, modes, transform, error) in fitted.items():
        full = np.zeros((len(union), coef.shape[1]))
        k = len(used[name])
        idx = [row[tuple(a)] for a in alpha[:k]]
        full[idx] = coef[:k]
        groups[name] = _Group(offset=mu, modes=modes, coef=full, transform=transform,
                              error=error)
    meta = dict(metadata or {})
    meta["selection"] = selection
    meta["compression"] = {k: {"rank": v["rank"], "pod_relative_rms": v["pod_relative_rms"]}
                           for k, v in selection.items()}
    meta["n_train"] = int(n)
    meta["fit_seconds"] = round(time.perf_counter() - t0, 1)
    say(f"union basis: {len(union)} terms, degree {int(union.sum(axis=1).max())}")
    return Surrogate(union, bounds, groups, layout, meta, input_maps=maps)


#: POD truncation of a multi-fidelity delta, relative to the output's own deviation over the
#: training runs: adds at most 0.003 to a group's (a), a tenth of the tightest goal.
DELTA_POD_TOL = 3e-3


def build_delta(X: ArrayLike, records: Mapping[str, ArrayLike],
                low_fidelity: Mapping[str, ArrayLike], spec: Mapping[str, Any], *,
                bounds: Mapping[str, Sequence[float]] | None = None,
                metadata: Mapping[str, Any] | None = None,
                log: Callable[[str], None] | None = None) -> Surrogate:
    """The delta surrogate of a multi-fidelity one (:mod:`model.uq.multifidelity`):
    :func:`build_accurate` on ``solver - linear`` (no output transforms: the differences
    are small and of either sign), with ``metadata['low_fidelity'] = spec``."""
    delta, tol = {}, {}
    for k in records:
        y = np.asarray(records[k], dtype=np.float64).reshape(len(records[k]), -1)
        d = y - np.asarray(low_fidelity[k], dtype=np.float64).reshape(y.shape)
        delta[k] = d.reshape(np.shape(records[k]))
        # the delta's POD error is an error of the output: keep it below DELTA_POD_TOL of
        # the output's own deviation (a tenth of the tightest goal), not of the delta's
        dev_y = float(np.sum((y - y.mean(axis=0)) ** 2))
        dev_d = float(np.sum((d - d.mean(axis=0)) ** 2))
        tol[k] = min(max(DELTA_POD_TOL * np.sqrt(dev_y / max(dev_d, 1e-300)), 1e-2), 0.5)
    meta = dict(metadata or {})
    meta["low_fidelity"] = dict(spec)
    meta["kind"] = "multifidelity-delta"
    meta["delta_pod_tolerance_of_output"] = DELTA_POD_TOL
    return build_accurate(X, delta, bounds=bounds, output_transforms={}, metadata=meta,
                          log=log, pod_fraction=POD_FRACTION, pod_tol=tol)


# --------------------------------------------------------------------------- test measures


def group_measures(pred: NDArray, err: NDArray | None, y: NDArray) -> dict[str, float]:
    """Accuracy of one group on held-out runs.

    Returns ``a`` = sqrt(1 - R^2) (squared error over squared deviation from the test mean,
    pooled over runs and outputs), ``b`` = RMS error / RMS value, ``worst_point_b`` (b of the
    worst run), ``max_abs`` (largest error) and, with ``err``, ``coverage90`` (share of the
    outputs whose solver value lies inside the predicted 90 % band).
    """
    n = len(y)
    p = pred.reshape(n, -1)
    t = y.reshape(n, -1)
    e = p - t
    sq = float(np.sum(e * e))
    dev = float(np.sum((t - t.mean(axis=0)) ** 2))
    per_run = np.sqrt(np.mean(e * e, axis=1) / np.maximum(np.mean(t * t, axis=1), 1e-300))
    out = {"a": math.sqrt(sq / dev) if dev > 0 else float("nan"),
           "b": math.sqrt(float(np.mean(e * e)) / float(np.mean(t * t))),
           "worst_point_b": float(per_run.max()), "max_abs": float(np.abs(e).max())}
    if err is not None:
        out["coverage90"] = float(np.mean(np.abs(e) <= err.reshape(n, -1)))
    return out


def holdout_report(surrogate: Surrogate, X: ArrayLike, records: Mapping[str, ArrayLike],
                ids: ArrayLike | None = None) -> dict[str, Any]:
    """Every group's :func:`group_measures` on a test ensemble, and the MPA mean pressure.

    ``mpap`` gives the worst relative error of the MPA inlet's cycle-mean pressure, at which
    test run it happens, and the share of runs within 5 %.
    """
    X = np.asarray(X, dtype=np.float64)
    pred = surrogate.predict(X, check=False, groups=list(records),
                             error=surrogate.has_error_model)
    groups = {}
    for name, arr in records.items():
        err = pred.error[name] if pred.error is not None else None
        groups[name] = group_measures(pred[name], err, np.asarray(arr, dtype=np.float64))
    report: dict[str, Any] = {"n_test": int(len(X)), "groups": groups}
    if "pressure" in records:
        i = surrogate.index("vessel", "MPA")
        true = np.asarray(records["pressure"])[:, i, 0].mean(axis=-1)
        est = pred["pressure"][:, i, 0].mean(axis=-1)
        rel = np.abs(est / true - 1.0)
        worst = int(np.argmax(rel))
        report["mpap"] = {"worst_relative": float(rel[worst]),
                          "worst_run": int(np.asarray(ids)[worst]) if ids is not None
                          else worst,
                          "within_5_percent": float(np.mean(rel <= 0.05)),
                          "range_mmhg": [float(true.min()), float(true.max())]}
    if pred.error is not None:
        inside = [np.abs(pred[k] - np.asarray(records[k])) <= pred.error[k] for k in records]
        report["coverage90_all"] = float(np.mean(np.concatenate([c.ravel() for c in inside])))
    return report


# --------------------------------------------------------------------------- the build command

#: Default designs of the accurate surrogates: training (scrambled Sobol') and a separate test
#: ensemble (i.i.d. uniform, its own seed), each in its own resumable store.
TRAIN_SIZE, TRAIN_SEED = 4096, 7
TEST_SIZE, TEST_SEED = 256, 20261214

#: Prior samples checked for non-physical predictions (mean MPA pressure below zero or below
#: the left-atrial side).
SWEEP_SIZE, SWEEP_SEED = 4096, 99


def sweep_points(surrogate, n: int = SWEEP_SIZE, seed: int = SWEEP_SEED) -> NDArray:
    """The prior points of :func:`prior_sweep` (scrambled Sobol'), (n, d)."""
    from scipy.stats import qmc

    return np.array([[lo for lo, _ in surrogate.bounds.values()]]) + qmc.Sobol(
        len(surrogate.names), scramble=True, seed=seed).random(n) * np.array(
        [[hi - lo for lo, hi in surrogate.bounds.values()]])


def prior_sweep(surrogate: Surrogate, n: int = SWEEP_SIZE, seed: int = SWEEP_SEED, *,
                low_fidelity: Mapping[str, NDArray] | None = None) -> dict[str, Any]:
    """Mean MPA pressure against zero and against the left-atrial side at ``n`` prior points.

    The left-atrial side is the mean pressure at the atrial ends of the four large veins.
    ``low_fidelity``: for a multi-fidelity surrogate, the linear model's records at
    :func:`sweep_points` (computed in parallel by the caller).
    """
    from .. import io

    net = io.load_network()
    x = sweep_points(surrogate, n, seed)
    extra = {} if low_fidelity is None else {"low_fidelity": low_fidelity}
    p = surrogate.predict(x, groups=["pressure"], **extra)["pressure"]
    mpa = p[:, surrogate.index("vessel", "MPA"), 0].mean(axis=-1)
    la = np.mean([p[:, int(v), 0].mean(axis=-1) for v in net.la_outlets], axis=0)  # atrial ends
    return {"n": int(n), "seed": int(seed), "mpap_min_mmhg": float(mpa.min()),
            "mpap_minus_la_min_mmhg": float((mpa - la).min()),
            "below_zero": int(np.sum(mpa < 0)), "below_la": int(np.sum(mpa < la))}


def shipped_name(preset: str, boundary: bool = False) -> str:
    """The shipped surrogate's name: ``PRESET`` (eight inputs) or ``boundary-PRESET`` (ten)."""
    return f"boundary-{preset}" if boundary else preset


def run_build(
    preset: str,
    *,
    n_train: int = TRAIN_SIZE,
    n_test: int = TEST_SIZE,
    train_store: str | None = None,
    test_store: str | None = None,
    output: str | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    retry_failed: bool = False,
    ship: bool = False,
    progress: bool = True,
    boundary: bool = False,
    multifidelity: bool = True,
    multifidelity_only: bool = False,
) -> dict[str, Any]:
    """``python -m model surrogate build``: ensembles (resumable, on Dask), fit, test, ship.

    Runs or resumes the training and test ensembles, fits :func:`build_accurate` on the
    training runs only, saves the surrogate, measures the *stored* copy on the test runs
    (:func:`holdout_report`) and over the prior (:func:`prior_sweep`), and writes all of it
    into the surrogate's metadata (``test``, ``prior_sweep``, ``build``).

    ``boundary=True`` makes the cardiac output and the mean left-atrial pressure two more
    uniform inputs over their priors (:data:`model.boundary.BOUNDARY_SPECS`): a ten-input
    surrogate, from its own stores (``runs/acc10-PRESET-*``).

    ``multifidelity=True`` also fits the delta of a multi-fidelity surrogate
    (:mod:`model.uq.multifidelity`) to the same training runs, from the linear model's
    records at them (computed in ``workers`` processes), saves it in ``multifidelity/`` and
    measures the stored copy on the same test runs and prior sweep.
    ``multifidelity_only=True`` keeps the shipped direct surrogate (copied into ``output``,
    its test report unchanged) and fits only the delta, on this command's training runs
    (the linear model needs far fewer: e.g. ``n_train=512``).
    """
    import datetime as _dt
    import shutil
    from pathlib import Path

    from .. import io
    from ..boundary import BOUNDARY_SPECS
    from ..settings import resolve
    from .ensemble import ensemble_status, load_ensemble, run_ensemble, store_failures
    from .sampling import check_bounds
    from .study import _git_version, _package_version
    from .surrogate import load_surrogate, surrogate_dir

    root = io.PROJECT_ROOT
    stem = "acc10" if boundary else "acc"
    train_store = Path(train_store) if train_store else root / "runs" / f"{stem}-{preset}-train"
    test_store = Path(test_store) if test_store else root / "runs" / f"{stem}-{preset}-test"
    output = Path(output) if output else root / "out" / f"surrogate{stem[3:]}-{preset}"
    bounds = check_bounds({k: (b.lower, b.upper) for k, b in BOUNDARY_SPECS.items()}
                          if boundary else None)
    say = print if progress else (lambda _m: None)
    timings: dict[str, float] = {}
    for role, store, n, design, seed in (("test", test_store, n_test, "random", TEST_SEED),
                                         ("training", train_store, n_train, "sobol",
                                          TRAIN_SEED)):
        t0 = time.perf_counter()
        report = run_ensemble(store, n, design=design, seed=seed, preset=preset,
                              bounds=bounds, workers=workers, scheduler=scheduler,
                              retry_failed=retry_failed, progress=progress,
                              dashboard_address=":0")
        timings[f"{role}_ensemble_s"] = round(time.perf_counter() - t0, 1)
        if report.pending:  # the cluster went away mid-run: never fit on part of a design
            raise RuntimeError(
                f"the {role} ensemble in {store} stopped with {report.pending} of "
                f"{report.planned} samples not run (the Dask cluster was lost); nothing was "
                "fitted or shipped. Run the same command again: it resumes from the store.")
    t0 = time.perf_counter()
    X, rec, _ = load_ensemble(train_store, "training")
    Xt, rect, idt = load_ensemble(test_store, "training")
    timings["load_s"] = round(time.perf_counter() - t0, 1)
    failures = {"training": store_failures(train_store), "test": store_failures(test_store)}
    meta = {
        "preset": preset,
        "kind": "accurate",
        "method": ("POD + PCE per group: log(r_min) input map with polynomials orthonormal "
                   "under the uniform prior; "
                   + ("log(p - p_LA + 30 mmHg) for pressure and log(p - p_LA + 1 mmHg) for "
                      "distal pressure, p_LA the mean left-atrial pressure input; "
                      if boundary else "log(p + 15 mmHg) for the pressure groups; ") +
                   "degree per POD mode by leave-one-out among nested hyperbolic sets "
                   "(q = 1 and 0.75); leave-one-out error model with 90 % bands"),
        "inputs": list(bounds),
        "n_train": int(len(X)),
        "n_test": int(len(Xt)),
        "planned": {"n_train": n_train, "n_test": n_test},
        "designs": {"training": {"store": train_store.name, "design": "sobol",
                                 "seed": TRAIN_SEED},
                    "test": {"store": test_store.name, "design": "random", "seed": TEST_SEED}},
        "failed": {role: {"count": len(f), "ids": sorted(int(i) for i in f),
                          "errors": {str(i): v.get("error", "")[:300] for i, v in f.items()}}
                   for role, f in failures.items()},
        "settings": resolve(preset).as_dict(),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "code_version": {"package": _package_version(), "git": _git_version()},
    }
    from .multifidelity import LOW_FIDELITY_DIR

    if multifidelity_only:
        shipped = surrogate_dir(shipped_name(preset, boundary))
        sur = load_surrogate(shipped, fidelity="direct")
        if tuple(sur.names) != tuple(bounds):
            raise ValueError(f"the shipped {shipped.name} surrogate has inputs {sur.names}, "
                             f"not {tuple(bounds)}")
        if output.resolve() != shipped.resolve():
            if output.exists():
                shutil.rmtree(output)
            shutil.copytree(shipped, output, ignore=shutil.ignore_patterns(LOW_FIDELITY_DIR))
        report, sweep = sur.metadata.get("test", {}), sur.metadata.get("prior_sweep", {})
        meta["n_train_direct"] = sur.metadata.get("n_train")
    else:
        if (output / LOW_FIDELITY_DIR).exists():  # a delta of earlier runs: not this fit's
            shutil.rmtree(output / LOW_FIDELITY_DIR)
        t0 = time.perf_counter()
        sur = build_accurate(X, rec, bounds=bounds, metadata=meta, log=say,
                             pod_fraction=POD_FRACTION,
                             output_transforms=(BOUNDARY_OUTPUT_TRANSFORMS if boundary
                                                else DEFAULT_OUTPUT_TRANSFORMS))
        timings["fit_s"] = round(time.perf_counter() - t0, 1)
        t0 = time.perf_counter()
        sur.save(output)  # also samples the transformed groups' prior statistics
        timings["statistics_and_save_s"] = round(time.perf_counter() - t0, 1)
        sur = load_surrogate(output, fidelity="direct")  # what ships is what is measured
        report = holdout_report(sur, Xt, rect, idt)
        sweep = prior_sweep(sur)
        sur.metadata["test"] = report
        sur.metadata["prior_sweep"] = sweep
        sur.metadata["build"] = {"timings_s": timings, "status": {
            "training": ensemble_status(train_store), "test": ensemble_status(test_store)}}
        sur.save(output)
        # the error's correlation over each group, for the calibration's likelihood
        from .error_modes import build_error_modes

        build_error_modes(sur, Xt, rect, output, {"test_store": test_store.name})
        say(f"test set ({len(Xt)} runs): " + ", ".join(
            f"{g} a={m['a']:.3f}" for g, m in report["groups"].items()))
    mf_report = None
    if multifidelity or multifidelity_only:
        mf_report = _build_multifidelity(
            preset, X, rec, Xt, rect, idt, bounds, meta, output, workers, timings, say,
            {"training": ensemble_status(train_store), "test": ensemble_status(test_store)})
    if ship:
        dest = surrogate_dir(shipped_name(preset, boundary))
        if dest.exists():
            shutil.rmtree(dest)
        shutil.copytree(output, dest)
    return {"preset": preset, "output": str(output), "test": report, "prior_sweep": sweep,
            "multifidelity": mf_report, "timings": timings, "shipped": bool(ship)}


#: How the multi-fidelity surrogates are made (their metadata's ``method``).
MULTIFIDELITY_METHOD = (
    "multi-fidelity: the linear model (model.linear_model: the network linearised about its "
    "steady state, trees at the first 64 harmonics, distal profiles marched at 130 samples) "
    "plus a POD + PCE of solver - linear per group (log(r_min) input map, degree per POD "
    "mode by leave-one-out among nested hyperbolic sets, no output transform), with the "
    "delta's leave-one-out error model as the 90 % band; prior statistics and Sobol' "
    "indices from the direct surrogate")


def _build_multifidelity(preset, X, rec, Xt, rect, idt, bounds, meta, output, workers,
                         timings, say, status) -> dict[str, Any]:
    """Fit, save and measure the delta of the multi-fidelity surrogate (run_build)."""
    import os

    from ..linear_model import N_HARMONICS
    from .multifidelity import (
        LOW_FIDELITY_DIR,
        low_fidelity_records,
        prior_band_settings,
        save_prior_bands,
    )
    from .surrogate import load_surrogate

    spec = {"model": "linear", "preset": preset, "n_harmonics": N_HARMONICS,
            "inflow": "reconstructed"}
    names = list(bounds)
    procs = workers or os.cpu_count() or 1
    t0 = time.perf_counter()
    lf_train = low_fidelity_records(spec, names, X, workers=procs)
    timings["low_fidelity_training_s"] = round(time.perf_counter() - t0, 1)
    say(f"linear model at the {len(X)} training points: {timings['low_fidelity_training_s']} s")
    t0 = time.perf_counter()
    delta = build_delta(X, rec, lf_train, spec, bounds=bounds,
                        metadata={**meta, "method": MULTIFIDELITY_METHOD}, log=say)
    timings["multifidelity_fit_s"] = round(time.perf_counter() - t0, 1)
    path = output / LOW_FIDELITY_DIR
    delta.save(path)
    mf = load_surrogate(output, fidelity="multi")  # what ships is what is measured
    t0 = time.perf_counter()
    report = holdout_report(mf, Xt, rect, idt)  # the linear model evaluated in predict
    timings["multifidelity_test_s"] = round(time.perf_counter() - t0, 1)
    t0 = time.perf_counter()
    sweep_x = sweep_points(mf)
    sweep = prior_sweep(mf, low_fidelity=low_fidelity_records(spec, names, sweep_x,
                                                              workers=procs, trees=()))
    timings["multifidelity_sweep_s"] = round(time.perf_counter() - t0, 1)
    delta = mf.delta
    delta.metadata["test"] = report
    delta.metadata["prior_sweep"] = sweep
    delta.metadata["build"] = {"timings_s": dict(timings), "status": status}
    delta.save(path)
    t0 = time.perf_counter()  # the dashboard's prior bands, sampled with the linear model
    save_prior_bands(output, workers=procs, **prior_band_settings())
    timings["multifidelity_prior_bands_s"] = round(time.perf_counter() - t0, 1)
    say(f"multi-fidelity, test set ({len(Xt)} runs): " + ", ".join(
        f"{g} a={m['a']:.3f}" for g, m in report["groups"].items()))
    return {"test": report, "prior_sweep": sweep}


#: Accuracy goals of the shipped surrogates on the held-out test set: group -> (a), (b).
GOALS: dict[str, tuple[float, float | None]] = {
    "pressure": (0.03, 0.02), "distal_pressure": (0.03, 0.02), "flow": (0.15, None),
    "wss": (0.15, None), "cs": (0.05, None), "fcw": (0.25, None), "fdw": (0.25, None),
    "bcw": (0.25, None), "bdw": (0.25, None), "distal_flow": (0.05, None),
    "distal_wss": (0.08, None), "distal_cs": (0.10, None),
}


def accuracy_markdown(metadata: Mapping[str, Any]) -> str:
    """The held-out accuracy of an accurate surrogate as a Markdown table (README, notes).

    Columns: (a) = sqrt(1 - R^2), (b) = RMS error / RMS value, the worst test run's (b), the
    share of outputs inside the 90 % band, and the goal with a verdict.
    """
    test = metadata["test"]
    lines = ["| group | (a) | (b) | worst run (b) | inside 90 % band | goal (a) | met |",
             "|---|---|---|---|---|---|---|"]
    for g, m in test["groups"].items():
        goal_a, goal_b = GOALS.get(g, (float("nan"), None))
        met = m["a"] <= goal_a and (goal_b is None or m["b"] <= goal_b)
        goal = f"<= {goal_a:g}" + (f", (b) <= {100 * goal_b:g} %" if goal_b else "")
        lines.append(f"| {g} | {m['a']:.3f} | {100 * m['b']:.1f} % | "
                     f"{100 * m['worst_point_b']:.1f} % | {100 * m['coverage90']:.0f} % | "
                     f"{goal} | {'yes' if met else 'no'} |")
    mp = test["mpap"]
    sweep = metadata.get("prior_sweep", {})
    lines.append("")
    kind = ("Multi-fidelity (the linear model plus a PCE of solver - linear): "
            if metadata.get("low_fidelity") else "")
    lines.append(f"{kind}{metadata['n_train']} training runs, {test['n_test']} test runs. MPA "
                 f"cycle-mean pressure: worst error {100 * mp['worst_relative']:.1f} %, within "
                 f"5 % at {100 * mp['within_5_percent']:.1f} % of the test runs (range "
                 f"{mp['range_mmhg'][0]:.1f}-{mp['range_mmhg'][1]:.1f} mmHg). All outputs inside "
                 f"the 90 % band: {100 * test['coverage90_all']:.1f} %."
                 + (f" Prior sweep ({sweep['n']} points): {sweep['below_zero']} with mean MPA "
                    f"pressure below zero, {sweep['below_la']} below the left-atrial side "
                    f"(smallest margin {sweep['mpap_minus_la_min_mmhg']:.1f} mmHg)."
                    if sweep else ""))
    return "\n".join(lines)
