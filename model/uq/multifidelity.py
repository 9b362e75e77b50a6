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

from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .surrogate import Prediction, Surrogate

__all__ = ["LOW_FIDELITY_DIR", "MultiFidelitySurrogate", "low_fidelity_records"]

#: Subdirectory of a surrogate directory that holds the delta surrogate.
LOW_FIDELITY_DIR = "multifidelity"


def _linear_model(spec: Mapping[str, Any]):
    from ..linear_model import LinearModel

    if spec.get("model") != "linear":
        raise ValueError(f"unknown low-fidelity model {spec.get('model')!r}")
    return LinearModel(spec["preset"], n_harmonics=int(spec["n_harmonics"]),
                       inflow=spec.get("inflow", "reconstructed"))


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
            tasks = [(spec, tuple(names), c, trees) for c in chunks]
            for i, recs in enumerate(ex.map(_chunk_records, tasks)):
                put(i * chunk, recs)
                done += len(recs)
                if progress:
                    progress(done, n)
    else:
        for i, c in enumerate(chunks):
            recs = _chunk_records((spec, tuple(names), c, trees))
            put(i * chunk, recs)
            done += len(recs)
            if progress:
                progress(done, n)
    if out is None:
        raise ValueError("no points given")
    return out


def _chunk_records(args: tuple) -> list[dict[str, np.ndarray]]:
    spec, names, X, trees = args
    model = _linear_model(spec)
    return [model.record(dict(zip(names, (float(v) for v in x), strict=True)), trees=trees,
                         allow_outside_prior=True) for x in X]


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

    def low_fidelity_record(self, x: Iterable[float], trees: Sequence[int] | None = None
                            ) -> dict[str, np.ndarray]:
        """The linear model's record at one point (in the order ``names``); ``trees``: only
        these trees' distal profiles (the others NaN)."""
        point = dict(zip(self.names, (float(v) for v in x), strict=True))
        return self.model.record(point, trees=trees, allow_outside_prior=True)

    def predict(self, params: Any, *, check: bool = True,
                groups: Sequence[str] | None = None, error: bool = False,
                low_fidelity: Mapping[str, NDArray] | None = None) -> Prediction:
        """All outputs at one or several points (as :meth:`Surrogate.predict`).

        ``low_fidelity``: the linear model's records at the points, when already computed
        (group -> (k, ...), e.g. by :func:`low_fidelity_records` in parallel); otherwise
        they are computed here, one point after the other (tens of ms each).
        """
        x, single = self.delta._points(params, check)
        pred = self.delta.predict(x, check=False, groups=groups, error=error)
        names = list(pred)
        if low_fidelity is None:
            recs = [self.low_fidelity_record(row) for row in x]
            lf = {k: np.stack([r[k] for r in recs]) for k in names}
        else:
            lf = {k: np.asarray(low_fidelity[k]).reshape((len(x),) + pred[k].shape[1:])
                  for k in names}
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
        values, errors = self.delta.predict_columns(x, columns, error=error)
        # march only the trees whose distal profiles are asked for (a dashboard shows one)
        trees: set[int] = set()
        for name, ranges in columns.items():
            shape = self.layout[name]["shape"]
            if self.layout[name]["dims"][0] == "tree":
                per_tree = int(np.prod(shape[1:]))
                for a, b in ranges:
                    trees.update(range(a // per_tree, (b - 1) // per_tree + 1))
        lf = self.low_fidelity_record(np.asarray(x, dtype=np.float64).ravel(),
                                      trees=sorted(trees))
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
        from .surrogate import load_surrogate

        directory = Path(directory)
        return MultiFidelitySurrogate(load_surrogate(directory / LOW_FIDELITY_DIR,
                                                     fidelity="direct"),
                                      load_surrogate(directory, fidelity="direct"))
