"""The dashboard's "Fit to measurements" panel without widgets: reading what the user gives,
the background fit, and the numbers the panel shows.

* :func:`measurements_from_upload` reads an uploaded CSV or JSON with the ``calibrate``
  command's own reader (:func:`model.uq.calibrate.read_measurements`: the same checks, the
  same messages, naming the upload instead of a temporary path);
  :func:`measurements_from_values` checks typed systolic, diastolic and mean pressures.
  Both raise :class:`FitInputError`, whose message is plain text (the panel escapes it).
* :func:`fit` is the worker-process entry point run in the dashboard's background queue
  (:data:`app.verify.QUEUE`, the same bounded queue as Verify). It runs
  :func:`model.uq.calibrate.calibrate` on one core and writes, as they come, its progress
  lines and its first answer (the MAP and the Laplace marginals,
  :func:`model.uq.calibrate.laplace_answer`) to files the page polls
  (:class:`FitFiles`); it returns the final result as plain lists and numbers.
* :func:`marginal_rows`, :func:`predictive_data` and :func:`verdict_lines` turn a result
  into what the panel draws.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from model.uq.calibrate import (
    NOISE_UNITS,
    CalibrationError,
    Measurements,
    Series,
    read_measurements,
)

__all__ = ["FitFiles", "FitInputError", "MAX_UPLOAD_BYTES", "fit", "marginal_rows",
           "measurements_from_upload", "measurements_from_values", "predictive_data",
           "verdict_lines"]

#: Largest upload read (a simulate CSV of all 27 vessels x 3 locations is about 5 MB; a
#: measurement file is far smaller). [bytes]
MAX_UPLOAD_BYTES = 8_000_000
#: Plausible range of a typed pressure (mmHg): outside it the value is refused as a typo.
PRESSURE_RANGE_MMHG = (0.0, 250.0)
#: Wall-time bound of the panel's MCMC (one ensemble, on one core of the server). [s]
MCMC_SECONDS = 40.0


class FitInputError(ValueError):
    """What the user gave cannot be fitted; the message says why, in plain text."""


def measurements_from_upload(filename: str, content: bytes) -> Measurements:
    """Measurements from an uploaded file (its name decides CSV or JSON).

    Raises
    ------
    FitInputError
        No file, the wrong suffix, too large, not UTF-8 text, or anything
        :func:`~model.uq.calibrate.read_measurements` refuses (with its message).
    """
    name = Path(str(filename or "")).name
    if not content:
        raise FitInputError(f"{name or 'the upload'}: the file is empty")
    suffix = Path(name).suffix.lower()
    if suffix not in (".csv", ".json"):
        raise FitInputError(f"{name}: give a .csv (the simulate --output format) or a .json "
                            "(catheter summaries) file")
    if len(content) > MAX_UPLOAD_BYTES:
        raise FitInputError(f"{name}: {len(content) / 1e6:.1f} MB is more than the "
                            f"{MAX_UPLOAD_BYTES / 1e6:.0f} MB a fit reads")
    try:
        text = bytes(content).decode("utf-8-sig")
    except UnicodeDecodeError:
        raise FitInputError(f"{name}: not UTF-8 text") from None
    with tempfile.TemporaryDirectory(prefix="pulmo-fit-") as tmp:
        path = Path(tmp) / f"upload{suffix}"
        path.write_text(text)
        try:
            m = read_measurements(path)
        except CalibrationError as exc:
            raise FitInputError(str(exc).replace(str(path), name)) from None
    return Measurements(m.series, m.boundary, name, m.notes)


def _typed(value: Any, what: str) -> float | None:
    if value is None or (isinstance(value, str) and not value.strip()):
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise FitInputError(f"{what}: {str(value)[:40]!r} is not a number") from None
    lo, hi = PRESSURE_RANGE_MMHG
    if not math.isfinite(v) or not lo <= v <= hi:
        raise FitInputError(f"{what} {v:g} mmHg is outside {lo:g}-{hi:g} mmHg")
    return v


def measurements_from_values(systolic: Any = None, diastolic: Any = None, mean: Any = None,
                             vessel: str = "MPA") -> Measurements:
    """Catheter summaries typed by hand (mmHg), any of the three; at least one.

    Raises
    ------
    FitInputError
        No value, a value that is not a number or is outside 0-250 mmHg, systolic not above
        diastolic, or a mean outside [diastolic, systolic].
    """
    sys_, dia, mean_ = (_typed(systolic, "systolic"), _typed(diastolic, "diastolic"),
                        _typed(mean, "mean"))
    if sys_ is None and dia is None and mean_ is None:
        raise FitInputError("type at least one of systolic, diastolic and mean pressure")
    if sys_ is not None and dia is not None and not sys_ > dia:
        raise FitInputError(f"systolic {sys_:g} mmHg is not above diastolic {dia:g} mmHg")
    if mean_ is not None and ((sys_ is not None and mean_ > sys_)
                              or (dia is not None and mean_ < dia)):
        raise FitInputError(f"mean {mean_:g} mmHg is not between diastolic and systolic")
    stats = [(v, s) for v, s in ((sys_, "max"), (dia, "min"), (mean_, "mean")) if v is not None]
    series = Series("pressure", vessel, "proximal", np.array([v for v, _ in stats]),
                    stats=tuple(s for _, s in stats))
    typed = ", ".join(f"{k} {v:g}" for k, v in (("systolic", sys_), ("diastolic", dia),
                                               ("mean", mean_)) if v is not None)
    return Measurements((series,), {}, f"typed {vessel} pressures ({typed} mmHg)")


@dataclass(frozen=True)
class FitFiles:
    """Where a running fit writes its progress lines and its first answer (JSON)."""

    progress: str
    first: str

    @classmethod
    def new(cls) -> FitFiles:
        d = tempfile.mkdtemp(prefix="pulmo-fit-")
        return cls(os.path.join(d, "progress.txt"), os.path.join(d, "first.json"))

    def last_progress(self) -> str:
        try:
            lines = Path(self.progress).read_text().splitlines()
        except OSError:
            return ""
        return lines[-1] if lines else ""

    def first_answer(self) -> dict[str, Any] | None:
        try:
            return json.loads(Path(self.first).read_text())
        except (OSError, ValueError):
            return None  # not there yet (or half written: read again at the next poll)

    def remove(self) -> None:
        for p in (self.progress, self.first):
            try:
                os.remove(p)
            except OSError:
                pass
        try:
            os.rmdir(os.path.dirname(self.progress))
        except OSError:
            pass


def _series_info(s: Series) -> dict[str, Any]:
    return {"label": s.label, "group": s.group, "vessel": s.vessel, "location": s.location,
            "unit": NOISE_UNITS[s.group], "values": s.values.tolist(),
            "times": None if s.times is None else s.times.tolist(), "stats": list(s.stats)}


_SURROGATES: dict[str, Any] = {}


def _surrogate(preset: str):
    """The preset's surrogate, loaded once per worker process."""
    from model.uq.surrogate import load_surrogate

    if preset not in _SURROGATES:
        _SURROGATES[preset] = load_surrogate(preset, fidelity="direct")  # MCMC: fast path
    return _SURROGATES[preset]


def fit(data: Measurements, preset: str, noise_sd: Mapping[str, float] | None,
        files: FitFiles, seed: int = 0, mcmc_seconds: float = MCMC_SECONDS) -> dict[str, Any]:
    """Calibrate ``data`` on the ``preset`` surrogate (worker-process entry point).

    One core: one MCMC ensemble; the full solver at the MAP only. Returns plain data:
    ``map``, ``parameters`` (the summary of :meth:`Calibration.summary`), ``diagnostics``,
    ``verify``, ``predictive`` (per series: MAP, 5-95 % band), ``series`` and ``timings``.
    """
    from model.uq.calibrate import _jsonable, calibrate

    t0 = time.perf_counter()

    # the page removes the files of a cancelled fit: writing then fails, and is skipped
    def progress(message: str) -> None:
        try:
            with open(files.progress, "a") as fh:
                fh.write(f"{time.perf_counter() - t0:.1f} s: {message}\n")
        except OSError:
            pass

    def first(answer: dict[str, Any]) -> None:
        answer = {**answer, "series": [_series_info(s) for s in data.series],
                  "elapsed_s": time.perf_counter() - t0}
        tmp = files.first + ".part"
        try:
            Path(tmp).write_text(json.dumps(_jsonable(answer)))
            os.replace(tmp, files.first)  # the page never reads a half-written file
        except OSError:
            pass

    sur = _surrogate(preset)
    progress("finding the MAP ...")
    res = calibrate(data, sur, noise_sd=noise_sd, samples=2000, seed=seed, verify=True,
                    verify_draws=0, workers=1, mcmc_seconds=mcmc_seconds, profile_points=7,
                    progress=progress, first_answer=first)
    summary = res.summary()
    out = {"stage": "posterior", "map": res.map_values, "parameters": summary["parameters"],
           "diagnostics": summary["diagnostics"], "verify": {
               k: v for k, v in res.verify.items() if k != "runs"},
           "predictive": [{k: np.asarray(v).tolist() for k, v in p.items()}
                          for p in res.predictive],
           "series": [_series_info(s) for s in data.series], "timings": res.timings,
           "notes": list(data.notes)}
    return _jsonable(out)


# --------------------------------------------------------------------------- what is shown


def marginal_rows(answer: Mapping[str, Any], bounds: Mapping[str, Sequence[float]]
                  ) -> list[dict[str, Any]]:
    """One row per input of the surrogate: its quantiles and MAP as fractions of its prior
    range (for the interval plot) and the numbers (for the table)."""
    rows = []
    for name, (lo, hi) in bounds.items():
        p = answer["parameters"].get(name)
        if p is None:
            continue
        span = float(hi) - float(lo)

        def frac(v: float, lo: float = float(lo), span: float = span) -> float:
            return (float(v) - lo) / span

        q25, q75 = p.get("q25"), p.get("q75")
        rows.append({"name": name, "map": p["map"], "q05": p["q05"], "q50": p["q50"],
                     "q95": p["q95"], "f_map": frac(p["map"]), "f05": frac(p["q05"]),
                     "f95": frac(p["q95"]), "f50": frac(p["q50"]),
                     "f25": frac(q25) if q25 is not None else None,
                     "f75": frac(q75) if q75 is not None else None,
                     "verdict": p.get("verdict"), "ci95": p.get("ci95_profile")})
    return rows


def predictive_data(answer: Mapping[str, Any], index: int = 0) -> dict[str, list[float]]:
    """Columns of the predictive plot of series ``index``: x (time [s], or 0, 1, 2 for
    summaries), the data, the surrogate at the MAP and, after the MCMC, the 5-95 % band."""
    s = answer["series"][index]
    pr = answer["predictive"][index]
    x = s["times"] if s["times"] is not None else list(range(len(s["values"])))
    out = {"x": list(map(float, x)), "data": list(map(float, s["values"])),
           "map": list(map(float, pr["map"]))}
    if "q05" in pr:
        out["q05"] = list(map(float, pr["q05"]))
        out["q95"] = list(map(float, pr["q95"]))
    return out


def verdict_lines(answer: Mapping[str, Any]) -> list[str]:
    """Plain-text lines: the identifiability verdict and 95 % profile interval of each input
    (after the MCMC), the chains' diagnostics and the solver's check of the MAP."""
    lines = []
    for name, p in answer["parameters"].items():
        if "verdict" in p:
            lo, hi = p["ci95_profile"]
            lines.append(f"{name}: {p['verdict']} (95 % profile interval {lo:.4g} to "
                         f"{hi:.4g})")
    d = answer.get("diagnostics")
    if d:
        lines.append(
            f"MCMC: {d['steps']} steps x {d['walkers']} walkers, R-hat max "
            f"{d['rhat_max']:.3f}, bulk ESS min {d['ess_min']:.0f}, "
            f"{d['steps_per_autocorrelation_time']:.0f} autocorrelation times kept: "
            + ("converged" if d["converged"] else "NOT converged (do not trust the intervals)"))
    v = answer.get("verify") or {}
    if "error" in v:
        lines.append(f"The full solver failed at the MAP: {v['error']}")
    for group, unit in (("pressure", "mmHg"), ("flow", "ml_s"), ("wss", "dyn_cm2")):
        key = f"{group}_rms_{unit}"
        if key in v:
            lines.append(f"Full solver at the MAP vs data: {group} RMS {v[key]:.3g} "
                         f"{unit.replace('_', '/')} (surrogate vs data "
                         f"{v.get(f'{group}_surrogate_rms_{unit}', float('nan')):.3g})")
    return lines


def default_mcmc_seconds() -> float:
    """``PULMO_FIT_MCMC_SECONDS`` if set (a positive number), else :data:`MCMC_SECONDS`."""
    try:
        v = float(os.environ.get("PULMO_FIT_MCMC_SECONDS", MCMC_SECONDS))
    except ValueError:
        return MCMC_SECONDS
    return v if math.isfinite(v) and v > 0 else MCMC_SECONDS
