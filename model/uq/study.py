"""The paper's UQ study in one call: ensembles, PCEs, validation, figures, surrogate, table.

:func:`run_study` runs (or resumes, reusing the ensemble store) the training and validation
ensembles (:func:`model.uq.ensemble.run_ensemble`), then

1. fits PCEs of every degree in ``degrees`` to growing training subsets and measures their
   validation MSE in the MPA and the four large veins (pressure, flow, WSS at the QoI location
   and CS: paper Fig. 2, eq. 35);
2. builds the full-record surrogate (:func:`model.uq.surrogate.build_surrogate`) of the best
   degree on all training runs and records its validation error per quantity group;
3. renders figures 2-10 (:mod:`model.uq.figures`) and the comparison table with the paper's
   numbers.

Outputs in ``output``::

    fig02_validation.png/.html ... fig10_realisation.png/.html
    comparison.md, comparison.csv   every claim of the paper's Results, paper vs ours, with
                                    tolerance and verdict (this preset, and the other preset's
                                    shipped surrogate where it exists; model.uq.claims)
    validation.json                 Fig. 2 errors and the surrogate's per-group errors
    surrogate/                      the surrogate (metadata.json + surrogate.npz), with the
                                    Fig. 2 errors (fig2_errors.json) and the Fig. 10
                                    realisation (realisation.npz) that ship beside it
    study.json                      sizes, timings, failures

``ship=True`` copies the surrogate to ``assets/surrogates/paper-<preset>/`` (refused for a quick
study: shipped surrogates come from the full 1900 + 100 design).

:func:`write_comparison` regenerates ``docs/study/comparison.md`` and ``.csv`` from the shipped
paper-study surrogates alone (``python -m model study --compare``), and
:func:`load_fig2_errors` / :func:`load_realisation` read the small data shipped beside them, so
that every figure can be drawn from a clone.
"""

from __future__ import annotations

import datetime as _dt
import json
import shutil
import subprocess
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import io
from ..params import bounds as prior_bounds
from ..settings import resolve
from .analysis import PROXIMAL_GROUPS
from .ensemble import ensemble_status, load_ensemble, run_ensemble, store_failures
from .surrogate import (
    build_surrogate,
    group_errors,
    load_surrogate,
    pod_errors,
    record_output_layout,
    surrogate_dir,
)

__all__ = ["FULL", "QUICK", "StudySize", "fig2_errors", "load_fig2_errors", "load_realisation",
           "render_shipped", "run_study", "save_realisation", "write_comparison"]

#: Files shipped beside a paper-study surrogate (assets/surrogates/paper-PRESET/).
FIG2_FILE = "fig2_errors.json"
REALISATION_FILE = "realisation.npz"

#: The Fig. 2 quantities (record groups) and their display order.
FIG2_QUANTITIES = PROXIMAL_GROUPS  # the quantities of Fig. 2 (model.uq.analysis)


@dataclass(frozen=True)
class StudySize:
    """Sizes of a study: design, degrees and the training sizes of Fig. 2."""

    n_train: int
    n_validation: int
    degrees: tuple[int, ...]
    fig2_sizes: tuple[int, ...]
    shipped_degree: int | None = None  # None: the degree with the smallest validation error
    label: str = ""


#: The paper's study: 1900 training + 100 validation runs, degrees 2-4, degree 4 shipped.
FULL = StudySize(1900, 100, (2, 3, 4), (500, 700, 900, 1100, 1300, 1500, 1700, 1900),
                 shipped_degree=4, label="full")
#: A smoke-sized study (a few minutes on 2 cores): degrees 1-2 only (degree 3 needs at
#: least 165 runs, degree 4 495).
QUICK = StudySize(64, 16, (1, 2), (32, 48, 64), label="quick")


def _git_version() -> str:
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=io.PROJECT_ROOT,
                             capture_output=True, text=True, timeout=10, check=False)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _portable(path: Path, root: Path) -> str:
    """A path for shipped metadata: relative to the project when inside it, never absolute
    machine paths otherwise (the last component only)."""
    try:
        return str(Path(path).resolve().relative_to(Path(root).resolve()))
    except ValueError:
        return Path(path).name


def _package_version() -> str:
    from importlib import metadata

    try:
        return metadata.version("pulmo-uq")
    except metadata.PackageNotFoundError:
        return "unknown"


def fig2_errors(
    X_train: np.ndarray,
    records_train: dict[str, np.ndarray],
    X_val: np.ndarray,
    records_val: dict[str, np.ndarray],
    degrees: Sequence[int],
    sizes: Sequence[int],
    vessels: Sequence[int],
    vessel_names: Sequence[str],
    location: int,
) -> dict[int, dict[int, dict[str, dict[str, float]]]]:
    """Validation MSE (paper eq. 35, averaged over time and held-out runs) of PCEs fitted to
    the first ``n`` training runs, per degree, size, quantity and vessel: the numbers of
    :func:`model.uq.analysis.validation_errors` on vessel and location indices.

    Returns
    -------
    dict
        ``errors[degree][n][quantity][vessel]`` [quantity unit^2]; sizes with fewer runs
        than basis terms are left out.
    """
    from .analysis import _validation_errors

    sizes = list(dict.fromkeys(min(int(n), len(X_train)) for n in sizes))
    return _validation_errors(X_train, records_train, X_val, records_val, degrees, sizes,
                              vessels, vessel_names, location, prior_bounds())


def _fig2_json(errors: dict) -> dict:
    return {str(d): {str(n): v for n, v in e.items()} for d, e in errors.items()}


def load_fig2_errors(preset: str | Path) -> dict | None:
    """The Fig. 2 errors shipped beside a paper-study surrogate (``errors[degree][n][quantity]
    [vessel]``, int keys), or None when there are none.

    Parameters
    ----------
    preset : str or Path
        'reference' / 'corrected' (the shipped ``paper-<preset>``) or a surrogate directory.
    """
    path = _study_dir(preset) / FIG2_FILE
    if not path.exists():
        return None
    raw = json.loads(path.read_text())
    return {int(d): {int(n): v for n, v in e.items()} for d, e in raw.items()}


def _study_dir(preset: str | Path) -> Path:
    if isinstance(preset, str) and preset in ("reference", "corrected"):
        return surrogate_dir(f"paper-{preset}")
    return Path(preset)


def save_realisation(realisation: dict[str, Any], directory: str | Path) -> Path:
    """Write a Fig. 10 realisation (:func:`model.uq.analysis.select_realisation`) as npz."""
    path = Path(directory) / REALISATION_FILE
    meta = {k: realisation[k] for k in ("params", "id", "n_searched", "n_veins_s1_s2",
                                        "source") if k in realisation}
    arrays = {k: np.asarray(realisation[k], dtype=np.float32) for k in ("time", "flow",
                                                                        "pressure")
              if k in realisation}
    np.savez_compressed(path, meta=json.dumps(meta), **arrays)
    return path


def load_realisation(preset: str | Path) -> dict[str, Any] | None:
    """The Fig. 10 realisation shipped beside a paper-study surrogate, or None."""
    path = _study_dir(preset) / REALISATION_FILE
    if not path.exists():
        return None
    with np.load(path) as z:
        out: dict[str, Any] = json.loads(str(z["meta"]))
        for k in z.files:
            if k != "meta":
                out[k] = np.asarray(z[k], dtype=float)
    return out


def _comparison_files(surrogates: dict[str, Any], fig2: dict[str, Any], directory: Path,
                      network=None) -> dict[str, dict[str, int]]:
    from .claims import comparison, comparison_tables, verdict_counts

    presets = [p for p in ("reference", "corrected") if p in surrogates]
    rows = comparison({p: surrogates[p] for p in presets}, fig2, network=network)
    md, csv = comparison_tables(rows, presets)
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "comparison.md").write_text(md)
    (directory / "comparison.csv").write_text(csv)
    return {p: verdict_counts(rows, p) for p in presets}


def write_comparison(directory: str | Path | None = None) -> dict[str, dict[str, int]]:
    """Regenerate ``comparison.md`` / ``.csv`` from the shipped paper-study surrogates.

    Parameters
    ----------
    directory : path, optional
        Default ``docs/study`` of the checkout (or of the working directory when installed).

    Returns
    -------
    dict
        Verdict counts per preset.
    """
    directory = Path(directory) if directory is not None else io.PROJECT_ROOT / "docs" / "study"
    surs = {p: load_surrogate(f"paper-{p}") for p in ("reference", "corrected")
            if (surrogate_dir(f"paper-{p}") / "metadata.json").exists()}
    fig2 = {p: load_fig2_errors(p) for p in surs}
    return _comparison_files(surs, fig2, directory)


def render_shipped(preset: str, output: str | Path | None = None, *, html: bool = False,
                   dpi: int = 150) -> list[Path]:
    """Figures 2-10 of a preset from the shipped data alone (paper-study surrogate, Fig. 2
    errors, Fig. 10 realisation), with the default conventions of :mod:`model.uq.figures`
    (5-95 % prior quantile bands, Fig. 8 on distance with log flow), plus the paper's
    conventions beside them: ``fig03_sd`` ... (mean +/- 1 sd) and ``fig09_pointwise``.

    Parameters
    ----------
    preset : {'reference', 'corrected'}
    output : path, optional
        Default ``docs/study/<preset>``.
    html : bool
        Also write the interactive HTML.
    dpi : int

    Returns
    -------
    list of Path
        The files written.
    """
    from . import figures

    settings = resolve(preset)
    network = io.load_network(settings.network)
    out = Path(output) if output is not None else io.PROJECT_ROOT / "docs" / "study" / preset
    sur = load_surrogate(f"paper-{preset}")
    written = figures.render_figures(sur, load_fig2_errors(preset), load_realisation(preset),
                                     out, network=network, location=settings.qoi_location,
                                     dpi=dpi, html=html)
    extra = {"fig03_sd": figures.fig3(sur, location=settings.qoi_location, band="sd"),
             "fig04_sd": figures.fig4(sur, location=settings.qoi_location, network=network,
                                      band="sd"),
             "fig05_sd": figures.fig5(sur, location=settings.qoi_location, network=network,
                                      band="sd"),
             "fig08_sd": figures.fig8(sur, band="sd", network=network),
             "fig09_pointwise": figures.fig9(sur, cs="pointwise")}
    for name, obj in extra.items():
        path = out / f"{name}.png"
        figures._save_png(obj, path, dpi)
        written.append(path)
    return written


def run_study(
    preset: str = "corrected",
    *,
    quick: bool = False,
    store: str | Path | None = None,
    output: str | Path | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    ship: bool = False,
    size: StudySize | None = None,
    retry_failed: bool = False,
    progress: bool = True,
    dashboard_address: str = ":0",
) -> dict[str, Any]:
    """Run or resume the study of one preset (see the module docstring).

    Parameters
    ----------
    preset : {'corrected', 'reference'}
    quick : bool
        Use :data:`QUICK` instead of :data:`FULL`.
    store, output : path, optional
        Ensemble store (default ``runs/<preset>[-quick]``) and output directory (default
        ``out/study-<preset>[-quick]``).
    workers, scheduler :
        As :func:`model.uq.ensemble.run_ensemble`.
    retry_failed : bool
        Re-run the samples recorded as failed.
    ship : bool
        Copy the surrogate to ``assets/surrogates/paper-<preset>`` (full study only; the
        dashboard's accurate surrogates are built by ``surrogate build``).
    size : StudySize, optional
        Override the sizes (tests).

    Returns
    -------
    dict
        What ``study.json`` holds.
    """
    settings = resolve(preset)
    size = size if size is not None else (QUICK if quick else FULL)
    if ship and size is not FULL:
        raise ValueError("ship=True needs the full study (1900 + 100 runs): shipped surrogates "
                         "come from the paper's design")
    suffix = "" if size is FULL else f"-{size.label or 'custom'}"
    root = io.PROJECT_ROOT
    store = Path(store) if store is not None else root / "runs" / f"{preset}{suffix}"
    output = Path(output) if output is not None else root / "out" / f"study-{preset}{suffix}"
    output.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}

    t0 = time.perf_counter()
    report = run_ensemble(store, size.n_train, n_validation=size.n_validation, preset=preset,
                          workers=workers, scheduler=scheduler, progress=progress,
                          retry_failed=retry_failed,
                          dashboard_address=dashboard_address)
    timings["ensemble_s"] = time.perf_counter() - t0
    status = ensemble_status(store)
    failures = store_failures(store)

    t0 = time.perf_counter()
    X_tr, rec_tr, ids_tr = load_ensemble(store, "training")
    X_va, rec_va, ids_va = load_ensemble(store, "validation")
    timings["load_s"] = time.perf_counter() - t0
    if len(X_tr) == 0 or len(X_va) == 0:
        raise RuntimeError(f"store {store} has no completed training or validation runs "
                           f"({status}); nothing to fit")

    network = io.load_network(settings.network)
    layout = record_output_layout(network)
    loc = layout["pressure"]["coords"]["location"].index(settings.qoi_location)
    la = [int(i) for i in network.la_outlets]
    vessels = [network.inflow, *la]
    vnames = [network.names[i] for i in vessels]

    t0 = time.perf_counter()
    sizes = sorted({min(s, len(X_tr)) for s in size.fig2_sizes})
    errors = fig2_errors(X_tr, rec_tr, X_va, rec_va, size.degrees, sizes, vessels, vnames, loc)
    timings["fig2_fits_s"] = time.perf_counter() - t0

    # the shipped degree: the paper's (4) or the best mean validation error at full size
    fitted = [d for d in size.degrees if errors.get(d)]
    if not fitted:
        raise RuntimeError(f"too few completed training runs ({len(X_tr)}) for any degree in "
                           f"{size.degrees}")
    if size.shipped_degree in fitted:
        degree = size.shipped_degree
    else:
        def score(d: int) -> float:
            last = errors[d][max(errors[d])]
            return float(np.mean([np.mean(list(v.values())) / max(
                np.var(rec_va[q][:, vessels, loc]), 1e-300) for q, v in last.items()]))
        degree = min(fitted, key=score)

    t0 = time.perf_counter()
    meta = {
        "preset": preset,
        "study": size.label,
        "n_train": int(len(X_tr)),
        "n_validation": int(len(X_va)),
        "planned": {"n_train": size.n_train, "n_validation": size.n_validation},
        "failed": {"count": len(failures),
                   "ids": sorted(int(i) for i in failures),
                   "errors": {str(i): f.get("error", "")[:300] for i, f in failures.items()}},
        "degree": degree,
        "settings": settings.as_dict(),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "code_version": {"package": _package_version(), "git": _git_version()},
        "store": _portable(store, root),
    }
    sur = build_surrogate(X_tr, rec_tr, degree, layout=layout, metadata=meta)
    timings["surrogate_fit_s"] = time.perf_counter() - t0
    # validate the stored surrogate (float16 modes, float32 coefficients), not the in-memory
    # fit: what ships is what is measured
    sur.save(output / "surrogate")
    sur = load_surrogate(output / "surrogate")
    val = group_errors(sur, X_va, rec_va)
    for name, pod in pod_errors(sur, rec_va).items():
        val[name]["pod_relative_rms"] = pod
    sur.metadata["validation"] = val
    sur.save(output / "surrogate")

    t0 = time.perf_counter()
    from . import figures

    # Fig. 10: the training run whose large-vein flows show S1 and S2 in the most veins
    time_s = np.asarray(layout["flow"]["coords"]["time"], dtype=float)
    realisation = figures.select_realisation(
        X_tr, {"flow": rec_tr["flow"], "pressure": rec_tr["pressure"]}, list(sur.names),
        time_s, network=network, location=settings.qoi_location)
    realisation["id"] = int(ids_tr[realisation["index"]])
    realisation["source"] = _portable(store, root)
    save_realisation(realisation, output / "surrogate")
    (output / "surrogate" / FIG2_FILE).write_text(json.dumps(_fig2_json(errors)) + "\n")
    paths = figures.render_figures(sur, errors, realisation, output, network=network,
                                   location=settings.qoi_location)
    timings["figures_s"] = time.perf_counter() - t0

    surs = {preset: sur}
    fig2 = {preset: errors}
    other = "reference" if preset == "corrected" else "corrected"
    if (surrogate_dir(f"paper-{other}") / "metadata.json").exists():
        surs[other] = load_surrogate(f"paper-{other}")
        fig2[other] = load_fig2_errors(other)
    _comparison_files(surs, fig2, output, network=network)

    (output / "validation.json").write_text(json.dumps(
        {"fig2_mse": _fig2_json(errors),
         "surrogate": val, "degree": degree}, indent=1) + "\n")
    if ship:
        dest = surrogate_dir(f"paper-{preset}")
        if dest.exists():
            shutil.rmtree(dest)
        shutil.copytree(output / "surrogate", dest)
    summary = {"preset": preset, "size": size.label, "store": str(store),
               "output": str(output), "status": status, "degree": degree,
               "timings": timings, "figures": [str(p) for p in paths],
               "ensemble_report": {"evaluated": report.evaluated,
                                   "newly_failed": report.newly_failed},
               "shipped": bool(ship)}
    (output / "study.json").write_text(json.dumps(summary, indent=1) + "\n")
    return summary
