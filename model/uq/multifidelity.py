"""Multi-fidelity surrogates: the linear model plus a PCE of the solver's departure from it.

A direct POD + PCE of the solver's outputs (:mod:`model.uq.accurate`) cannot follow the
jumps of the flow split between the eight trees: the number of vessels of a structured tree
is an integer function of alpha, beta and r_min. The linear model
(:class:`model.linear_model.LinearModel`: the network linearised about its steady state,
with the same trees) has the same jumps, because they live in the trees' admittances, and
costs tens of milliseconds instead of a second. What is left for the regression, the
nonlinear part ``solver - linear``, is small and smooth:

    y(x) ~ y_lin(x) + sum_k z_k(x) phi_k,    z_k a PCE per POD mode of (y - y_lin).

:class:`MultiFidelitySurrogate` predicts that way, with the delta's leave-one-out error
model as its 90 % band (the band of the sum: the linear model is exact, not fitted). Its
prior statistics (``mean``, ``sd``, ``sobol``, ``generalized``, ``pce``) are those of the
direct surrogate it ships with (``direct``): integrals over the prior, where the jumps
average out, and instant. The accuracy of both is measured on the same held-out test runs
(``metadata['test']`` of each).

On disk: the direct surrogate's directory holds the delta surrogate in
``multifidelity/`` (``metadata['low_fidelity']`` names the linear model's set-up).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .surrogate import LOW_FIDELITY_DIR, MultiFidelitySurrogate, _linear_model

__all__ = ["LOW_FIDELITY_DIR", "MultiFidelitySurrogate", "low_fidelity_records",
           "prior_quantile_bands", "PRIOR_BANDS_FILE"]

#: The shipped prior quantile bands of a multi-fidelity surrogate (in its ``multifidelity/``).
PRIOR_BANDS_FILE = "prior_bands.npz"

#: How prior bands are sampled (the dashboard's ``app.evaluator.prior_bands`` defaults):
#: scrambled-Sobol' points, their seed, the quantiles.
BAND_SAMPLES, BAND_SEED, BAND_QUANTILES = 1024, 20261215, (0.05, 0.95)


def prior_band_settings() -> dict[str, Any]:
    """What shipped prior bands are sampled with: every output group at the defaults."""
    from .surrogate import record_output_layout

    return {"groups": tuple(record_output_layout()), "n": BAND_SAMPLES, "seed": BAND_SEED,
            "quantiles": BAND_QUANTILES}


def low_fidelity_records(spec: Mapping[str, Any], names: Sequence[str], X: NDArray,
                         *, workers: int | None = None, chunk: int = 32,
                         progress: Callable[[int, int], None] | None = None,
                         trees: Sequence[int] | None = None
                         ) -> dict[str, NDArray[np.float32]]:
    """The linear model's records at the rows of X (n, d), stacked: group -> (n, ...).

    ``workers`` > 1 evaluates them in that many processes (each builds its own model once
    per chunk of ``chunk`` rows); ``progress(done, n)`` is called after each chunk.
    ``trees``: march only these trees (``()``: no distal profiles, NaN; e.g. for proximal
    outputs only).
    """
    X = np.asarray(X, dtype=np.float64)
    n = len(X)
    spec = dict(spec)
    chunks = [X[i:i + chunk] for i in range(0, n, chunk)]
    out: dict[str, NDArray[np.float32]] | None = None

    def put(i0: int, recs: list[dict[str, np.ndarray]]) -> None:
        nonlocal out
        if out is None:
            out = {k: np.empty((n,) + v.shape, dtype=np.float32) for k, v in recs[0].items()}
        for j, r in enumerate(recs):
            for k, v in r.items():
                out[k][i0 + j] = v

    done = 0
    if workers is not None and workers > 1 and len(chunks) > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers) as ex:
            # one thread each: the processes already share the cores
            tasks = [(spec, tuple(names), c, trees, 1) for c in chunks]
            for i, recs in enumerate(ex.map(_chunk_records, tasks)):
                put(i * chunk, recs)
                done += len(recs)
                if progress:
                    progress(done, n)
    else:
        for i, c in enumerate(chunks):
            recs = _chunk_records((spec, tuple(names), c, trees, None))
            put(i * chunk, recs)
            done += len(recs)
            if progress:
                progress(done, n)
    if out is None:
        raise ValueError("no points given")
    return out


def _chunk_records(args: tuple) -> list[dict[str, np.ndarray]]:
    spec, names, X, trees, threads = args
    model = _linear_model(spec)
    if threads is not None:
        model.threads = threads
    return [model.record(dict(zip(names, (float(v) for v in x), strict=True)), trees=trees,
                         allow_outside_prior=True) for x in X]


def prior_quantile_bands(mf: MultiFidelitySurrogate, groups: Sequence[str], *, n: int,
                         seed: int, quantiles: tuple[float, float],
                         workers: int | None = None) -> dict[str, NDArray[np.float64]]:
    """Prior quantiles of a multi-fidelity surrogate's outputs by sampling it: n scrambled
    Sobol' points over its bounds, the linear model at them in ``workers`` processes.
    Returns ``{f"{group}__lo": ..., f"{group}__hi": ...}`` (the group's shape)."""
    from scipy.stats import qmc

    lower = np.array([mf.bounds[k][0] for k in mf.names])
    upper = np.array([mf.bounds[k][1] for k in mf.names])
    x = lower + qmc.Sobol(len(lower), scramble=True, seed=seed).random(n) * (upper - lower)
    lf = low_fidelity_records(mf.low_fidelity, mf.names, x, workers=workers)
    pred = mf.predict(x, check=False, groups=list(groups), low_fidelity=lf)
    out = {}
    for g in groups:
        lo, hi = np.quantile(np.asarray(pred[g], dtype=np.float64), quantiles, axis=0)
        out[f"{g}__lo"], out[f"{g}__hi"] = lo, hi
    return out


def save_prior_bands(directory: str | Path, groups: Sequence[str], *, n: int, seed: int,
                     quantiles: tuple[float, float], workers: int | None = None) -> Path:
    """Compute :func:`prior_quantile_bands` of the multi-fidelity surrogate in
    ``directory`` and store them in its ``multifidelity/`` (``PRIOR_BANDS_FILE``)."""
    from .surrogate import load_surrogate

    directory = Path(directory)
    mf = load_surrogate(directory, fidelity="multi")
    bands = prior_quantile_bands(mf, groups, n=n, seed=seed, quantiles=quantiles,
                                 workers=workers)
    path = directory / LOW_FIDELITY_DIR / PRIOR_BANDS_FILE
    np.savez_compressed(path, n=n, seed=seed, quantiles=np.asarray(quantiles),
                        groups=np.asarray(list(groups)),
                        **{k: v.astype(np.float32) for k, v in bands.items()})
    return path
