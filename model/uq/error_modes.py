"""The direct surrogate's error as a correlated field: error modes from held-out runs.

A surrogate's error is not noise at each output: it is a smooth error of whole waveforms (a
level, the first harmonics, the shapes its truncated POD modes would have added), so its
covariance over a measured series matters to a likelihood, not only its variance. The error
model of the group (:class:`~model.uq.surrogate.ErrorModel`) gives the variance at each output
and a scale ``w(x)`` over the prior; this module adds the correlation, estimated from the
surrogate's residuals on runs it was not fitted to.

For a group with outputs ``t`` (transformed units, ``model.uq.surrogate.OutputTransform``),
the normalised residuals of n held-out runs are ``R_i = (t_solver(x_i) - t_sur(x_i)) / w(x_i)``
(n, m). Their second moment ``R^T R / n`` (uncentred: a mean error is an error too) is
kept as its leading ``k`` principal components and a per-output remainder,

    ``Sigma = E^T E + diag(rest)``, ``E = S_k V_k^T / sqrt(n)`` (k, m),
    ``rest_j = mean_i (R_i - R_i V_k V_k^T)_j^2``,

and the surrogate's error covariance at ``x`` is ``w(x)^2 Sigma`` (times the transform's
slope at the outputs, for output units). The calibration's likelihood uses it over the
measured columns (:class:`model.uq.calibrate.ForwardMap`).

Measured for the shipped corrected surrogate on its test store (256 runs; fitted on one half,
checked on the other): for the MPA pressure waveform with 1 mmHg noise at 512 times, the
mean of ``r^T (s^2 I + C)^-1 r`` over the check runs against its expectation under the model,
``tr((s^2 I + C)^-1 C)``, is 0.88 with k = 16 (1.0 is calibrated); the per-mode model it
replaces (:func:`model.uq.calibrate.modal_error_factors`) gave 3.98, an error model four
times too sure of itself along the directions that 512 samples resolve.

Stored as ``error_modes.npz`` beside the surrogate's ``surrogate.npz`` (float16 components,
split into byte planes like the surrogate's modes); :func:`model.uq.surrogate.load_surrogate`
attaches them as ``Surrogate.error_modes``. Built by ``scripts/error_modes.py`` from the
surrogate's test store.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["ERROR_MODES_FILE", "ErrorModes", "build_error_modes", "fit_error_modes",
           "group_residuals", "half_split_check", "load_error_modes", "save_error_modes"]

ERROR_MODES_FILE = "error_modes.npz"
#: Principal components kept per group (the cross-validated check above: 0.64, 0.77, 0.88,
#: 0.95 for k = 8, 12, 16, 24 on the 512-point MPA waveform; 0.82-1.01 on 64 points).
DEFAULT_COMPONENTS = 16
#: The groups a calibration can measure.
SERIES_GROUPS = ("pressure", "flow", "wss")
#: Seed of the half split of the held-out runs (:func:`half_split_check`).
SPLIT_SEED = 0


@dataclass(frozen=True)
class ErrorModes:
    """``Sigma = components^T components + diag(rest)`` of one group's normalised error."""

    components: NDArray[np.float32]  # (k, m)
    rest: NDArray[np.float32]  # (m,)

    def factors(self, columns: NDArray[np.int64]) -> NDArray[np.float64]:
        """The components on some columns, (k, len(columns))."""
        return np.asarray(self.components[:, columns], dtype=np.float64)

    def variance(self, columns: NDArray[np.int64]) -> NDArray[np.float64]:
        """The marginal variance ``diag(Sigma)`` on some columns."""
        f = self.factors(columns)
        return np.sum(f * f, axis=0) + np.asarray(self.rest[columns], dtype=np.float64)


def group_residuals(surrogate, group: str, X: NDArray[np.float64], y: NDArray[np.float64]
                    ) -> NDArray[np.float64]:
    """Normalised residuals ``R`` (n, m) of a direct surrogate's group at held-out runs:
    inputs ``X`` (n, d) in ``surrogate.names`` order, solver outputs ``y`` (n, m)."""
    g = surrogate._groups[group]
    if g.error is None:
        raise ValueError(f"the {group} group has no error model to scale its residuals")
    X = np.asarray(X, dtype=np.float64)
    t_sur = (surrogate.basis.evaluate(X) @ np.asarray(g.coef, dtype=np.float64)
             @ np.asarray(g.modes, dtype=np.float64) + g.offset)
    base = X[:, surrogate.names.index(g.transform.base)] if g.transform.base else None
    t_sol = g.transform.forward(np.asarray(y, dtype=np.float64).reshape(len(X), -1), base)
    w = np.exp(np.clip(g.error.basis.evaluate(X) @ g.error.coef, -20.0, 20.0))
    return (t_sol - t_sur) / w[:, None]


def fit_error_modes(residuals: NDArray[np.float64], k: int = DEFAULT_COMPONENTS
                    ) -> ErrorModes:
    """Leading ``k`` components and remainder of the residuals' second moment (module
    docstring)."""
    r = np.asarray(residuals, dtype=np.float64)
    n = len(r)
    if n < 2:
        raise ValueError(f"need at least 2 residual vectors, got {n}")
    k = int(min(k, n, r.shape[1]))
    _u, s, vt = np.linalg.svd(r, full_matrices=False)
    comps = s[:k, None] * vt[:k] / np.sqrt(n)
    rest = np.mean((r - (r @ vt[:k].T) @ vt[:k]) ** 2, axis=0)
    return ErrorModes(comps.astype(np.float32), rest.astype(np.float32))


def save_error_modes(directory: str | Path, modes: Mapping[str, ErrorModes],
                     info: Mapping[str, Any]) -> Path:
    """Write ``error_modes.npz`` into a surrogate's directory; ``info``: how it was made."""
    arrays: dict[str, NDArray] = {"info": np.frombuffer(json.dumps(dict(info)).encode(),
                                                        dtype=np.uint8)}
    for name, m in modes.items():
        bits = np.ascontiguousarray(m.components, dtype=np.float16).view(np.uint16)
        arrays[f"{name}__hi"] = (bits >> 8).astype(np.uint8)
        arrays[f"{name}__lo"] = (bits & 0xFF).astype(np.uint8)
        arrays[f"{name}__rest"] = np.asarray(m.rest, dtype=np.float32)
    path = Path(directory) / ERROR_MODES_FILE
    np.savez_compressed(path, **arrays)
    return path


def load_error_modes(directory: str | Path, groups: Iterable[str] | None = None
                     ) -> tuple[dict[str, ErrorModes], dict[str, Any]]:
    """The error modes of a surrogate's directory and how they were made ({} if none)."""
    path = Path(directory) / ERROR_MODES_FILE
    if not path.exists():
        return {}, {}
    out = {}
    with np.load(path, allow_pickle=False) as data:
        info = json.loads(bytes(data["info"]).decode())
        names = {k.split("__")[0] for k in data.files if "__" in k}
        for name in sorted(names if groups is None else names & set(groups)):
            bits = (data[f"{name}__hi"].astype(np.uint16) << 8) | data[f"{name}__lo"]
            out[name] = ErrorModes(bits.view(np.float16).astype(np.float32),
                                   data[f"{name}__rest"].astype(np.float32))
    return out, info


def half_split_check(surrogate, X: NDArray[np.float64], y: NDArray[np.float64],
                     k: int = DEFAULT_COMPONENTS, vessel: int = 0, location: int = 0,
                     seed: int = SPLIT_SEED) -> dict[str, float]:
    """How well error modes fitted to half of the held-out runs describe the other half.

    For one pressure series (default: the MPA, proximal), the mean over the check runs of
    ``r^T (s^2 I + C)^-1 r`` (``r`` the surrogate's error, ``C`` the modes' covariance there,
    in mmHg) against the mean of its expectation under the model, ``tr((s^2 I + C)^-1 C)``:
    1 is calibrated, above 1 over-confident. ``s^2 = 0.25`` on the 128-point grid stands for
    1 mmHg of noise at 512 times, ``2.0`` for 64 times. ``y``: the solver's pressure group
    (n, m)."""
    g = surrogate._groups["pressure"]
    nl, nt = surrogate.layout["pressure"]["shape"][1:]
    perm = np.random.default_rng(seed).permutation(len(X))
    fit, check = perm[: len(X) // 2], perm[len(X) // 2:]
    y = np.asarray(y, dtype=np.float64).reshape(len(X), -1)
    modes = fit_error_modes(group_residuals(surrogate, "pressure", X[fit], y[fit]), k)
    cols = np.arange((vessel * nl + location) * nt, (vessel * nl + location + 1) * nt)
    f = modes.factors(cols)
    rest = np.asarray(modes.rest[cols], dtype=np.float64)
    xc = np.asarray(X[check], dtype=np.float64)
    w = np.exp(np.clip(g.error.basis.evaluate(xc) @ g.error.coef, -20.0, 20.0))
    t = (surrogate.basis.evaluate(xc) @ np.asarray(g.coef, dtype=np.float64)
         @ np.asarray(g.modes, dtype=np.float64)[:, cols] + g.offset[cols])
    base = xc[:, surrogate.names.index(g.transform.base)] if g.transform.base else None
    y_sur = g.transform.inverse(t, base)
    amp = w[:, None] * g.transform.slope(y_sur, base)
    out = {}
    for s2, label in ((0.25, "512"), (2.0, "64")):
        m, e = [], []
        for i in range(len(check)):
            fo = amp[i][None, :] * f
            c = fo.T @ fo + np.diag(amp[i] ** 2 * rest)
            a = np.linalg.inv(s2 * np.eye(nt) + c)
            r = y[check[i], cols] - y_sur[i]
            m.append(r @ a @ r)
            e.append(np.trace(a @ c))
        out[f"mpa_waveform_{label}_points"] = round(float(np.mean(m) / np.mean(e)), 3)
    return out


def build_error_modes(surrogate, X: NDArray[np.float64], records: Mapping[str, NDArray],
                      directory: str | Path, info: Mapping[str, Any] | None = None,
                      k: int = DEFAULT_COMPONENTS) -> Path:
    """Fit the error modes of the measurable groups to held-out runs (inputs ``X`` in
    ``surrogate.names`` order, the solver's ``records``), check them by a half split, and
    write them into ``directory`` (the surrogate's)."""
    modes = {g: fit_error_modes(group_residuals(surrogate, g, X, records[g]), k)
             for g in SERIES_GROUPS if g in records}
    meta = {"runs": int(len(X)), "components": int(k), "groups": sorted(modes),
            **dict(info or {}),
            "half_split_check": {"seed": SPLIT_SEED, "fit_runs": int(len(X) // 2),
                                 "check_runs": int(len(X) - len(X) // 2),
                                 "noise_sd_mmHg": 1.0,
                                 "mean_mahalanobis_over_expectation": half_split_check(
                                     surrogate, X, records["pressure"], k)}}
    return save_error_modes(directory, modes, meta)
