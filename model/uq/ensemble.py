"""Ensembles of full model solves on Dask: resumable, observable, scalable.

:func:`run_ensemble` plans a design (:mod:`model.uq.sampling`), writes it to a store directory
(:mod:`model.uq.store`) *before* any run, and evaluates the samples that are not done yet on a
``dask.distributed`` cluster: a ``LocalCluster`` of single-threaded worker processes by
default, or any running scheduler given by address (``tcp://HOST:PORT``), so the same command
scales from a laptop to many machines. Each result is written by the client as it arrives, one
atomic file per sample, so a run killed at any moment (even with SIGKILL) loses at most the
samples in flight; re-running the same command completes only the missing ones.

Typical use::

    run_ensemble("runs/study", n=1900, n_validation=100, seed=0)   # or: python -m model
    ensemble_status("runs/study")   # {'planned': 2000, 'done': ..., 'failed': ..., ...}
    X, records, ids = load_ensemble("runs/study", subset="training")

Design choices
--------------
* **The client writes the records.** Workers return records (about 315 kB each) and never
  touch the store: remote workers need not see its file system, there is one writer (no races
  between processes, one lock), and a sample cannot be both written and re-run. The transfer
  costs about a millisecond per sample next to seconds of solving.
* **Failures are data.** The task wrapper catches the evaluation's exception on the worker and
  returns its text and traceback, which the client writes to ``failed/ID.json``; a lost worker
  (segfault, out of memory) is recorded the same way. Failed samples are counted, never
  dropped, and only re-run with ``retry_failed``: a sample that fails once in a deterministic
  model usually fails again.
* **A store belongs to one ensemble.** Reopening it with other sizes, design, seed, bounds,
  preset/settings, inflow or evaluate function is refused before anything is written. A store
  whose samples are all done or failed starts no cluster.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import functools
import importlib
import importlib.util
import os
import platform
import resource
import sys
import time
import traceback
import uuid
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from importlib import metadata as _metadata
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..settings import PRESETS, Settings, resolve
from .sampling import DESIGNS, check_bounds, training_validation_design
from .store import FORMAT, EnsembleStore, StoreError, sha256_array

__all__ = [
    "RunReport",
    "StoreError",
    "ensemble_status",
    "load_ensemble",
    "model_evaluate",
    "resolve_evaluate",
    "run_ensemble",
]

Evaluate = Callable[[dict[str, float]], Mapping[str, Any]]

#: Name recorded in design.json for the default (real-model) evaluation.
MODEL_EVALUATE = "model.uq.ensemble:model_evaluate"

#: Seconds to wait for a remote scheduler before giving up.
CONNECT_TIMEOUT_S = 30

#: Packages whose versions are recorded in design.json.
_VERSIONED = ("pulmo-uq", "numpy", "scipy", "numba", "dask", "distributed")

#: design.json keys that identify an ensemble, with the option that sets each.
_IDENTITY = {
    "n_training": "--n",
    "n_validation": "--n-validation",
    "design": "--design",
    "seed": "--seed",
    "names": "parameter names",
    "bounds": "--bounds",
    "allow_outside_prior": "--allow-outside-prior",
    "preset": "--preset",
    "settings": "--preset (settings)",
    "inflow_sha256": "--inflow",
    "evaluate": "--evaluate",
    "include_distal": "--no-distal",
}


# --------------------------------------------------------------------------- evaluation


#: glibc allocator variables that Dask sets for its workers and ours leave unset
#: (:func:`_worker_environ`).
WORKER_ALLOCATOR_VARIABLES = ("MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_",
                              "MALLOC_TOP_PAD_", "MALLOC_MMAP_MAX_")

#: The message start of a CFL violation (model.errors.CFLError; the retry policy below
#: dispatches on the type) and how often a sample retries with a halved time step. Halving dt
#: at fixed dx keeps the scheme and grid; the refined run is a converged solution of the same
#: model (MPA pressure changes by ~0.01 mmHg, issue 3 note).
CFL_MESSAGE = "CFL condition violated"
CFL_RETRIES = 2
#: A run that has not converged periodically within ``settings.max_periods``
#: (model.errors.NoPeriodicConvergenceError) is retried once with this many periods (some
#: prior corners converge geometrically at a rate of ~0.9 per period, too slowly for the
#: extrapolation's safeguard); the note records it.
NO_CONVERGENCE_MESSAGE = "no periodic convergence"
SLOW_CONVERGENCE_PERIODS = 120


def model_evaluate(
    values: Mapping[str, float],
    *,
    settings: Settings,
    inflow: NDArray[np.float64] | str = "reconstructed",
    allow_outside_prior: bool = False,
    include_distal: bool = True,
) -> dict[str, NDArray[np.float32]]:
    """The real model on one sample: :func:`model.solver.simulate` + :func:`sample_record`.

    Parameters
    ----------
    values : mapping name -> float
        The eight parameters. [units of PARAMETERS]
    settings : Settings
    inflow : ndarray (8193,) or str
        MPA inflow over one period. [mL/s]
    allow_outside_prior : bool
        Passed to ``simulate``.
    include_distal : bool
        Passed to :func:`model.records.sample_record`.

    Returns
    -------
    dict of str to ndarray
        The record (:data:`model.records.RECORD_LAYOUT`).
    """
    from ..errors import CFLError, NoPeriodicConvergenceError, SimulationError
    from ..records import sample_record
    from ..solver import simulate

    notes: dict[str, Any] = {}
    run_settings = settings
    attempt = 0
    while True:
        try:
            solution = simulate(dict(values), settings=run_settings, inflow=inflow,
                                allow_outside_prior=allow_outside_prior,
                                keep_pathways=include_distal)
            break
        except SimulationError as exc:
            text = str(exc)
            if isinstance(exc, CFLError) and attempt < CFL_RETRIES:
                # the time step, not the model, failed: refine dt and solve again
                attempt += 1
                run_settings = dataclasses.replace(
                    run_settings, steps_per_period=2 * run_settings.steps_per_period)
                notes.setdefault("first_error", text.split(";")[0])
                notes.update(cfl_retries=attempt,
                             steps_per_period=run_settings.steps_per_period)
                continue
            if (isinstance(exc, NoPeriodicConvergenceError)
                    and run_settings.max_periods < SLOW_CONVERGENCE_PERIODS):
                # slowly (geometrically) converging trees: allow more periods, once
                run_settings = dataclasses.replace(run_settings,
                                                   max_periods=SLOW_CONVERGENCE_PERIODS)
                notes.setdefault("first_error", text.split(":")[0])
                notes["max_periods"] = SLOW_CONVERGENCE_PERIODS
                continue
            if notes:
                # the same type and attributes: callers dispatch on the type
                raise exc.with_message(f"{exc} (after retries: {notes})") from exc
            raise
    record = Record(sample_record(solution, solution.params, settings,
                                  include_distal=include_distal))
    record.notes = notes
    return record


class Record(dict):
    """A record (name -> array) with ``notes``: what the evaluation did besides the plain
    solve (e.g. CFL retries), written into the sample's metadata by the client."""

    notes: dict[str, Any]


def resolve_evaluate(spec: str) -> Evaluate:
    """Import a ``module:function`` evaluate callable (e.g. ``model.uq._toy:toy_evaluate``).

    Raises
    ------
    ValueError
        If it cannot be imported or is not callable.
    """
    module_name, colon, attr = spec.partition(":")
    if not colon or not module_name or not attr:
        raise ValueError(f"evaluate {spec!r} must be written MODULE:FUNCTION")
    try:
        fn = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"cannot import evaluate {spec!r}: {exc}") from None
    if not callable(fn):
        raise ValueError(f"evaluate {spec!r} is not callable")
    return fn


def _callable_name(fn: Callable) -> str:
    if isinstance(fn, functools.partial):
        keys = ",".join(sorted(fn.keywords))
        return f"{_callable_name(fn.func)}[partial:{keys}]"
    return f"{getattr(fn, '__module__', '?')}:{getattr(fn, '__qualname__', type(fn).__name__)}"


def _evaluate_sample(evaluate: Evaluate, sample_id: int, values: dict[str, float]
                     ) -> dict[str, Any]:
    """Worker side of one sample: run ``evaluate``, catch its failure (runs on the worker)."""
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        from distributed import get_worker

        worker = get_worker().address
    except (ImportError, ValueError):
        worker = None
    try:
        raw = evaluate(dict(values))
        if not isinstance(raw, Mapping):
            raise TypeError(f"evaluate returned {type(raw).__name__}, not a mapping of arrays")
        notes = dict(getattr(raw, "notes", None) or {})
        record = {}
        for name, value in raw.items():
            arr = np.asarray(value)
            if not isinstance(name, str) or arr.dtype.kind not in "biuf":
                raise TypeError(f"record entry {name!r} is not a numeric array "
                                f"(dtype {arr.dtype})")
            record[name] = arr
        return {"id": sample_id, "ok": True, "record": record, "notes": notes,
                "elapsed_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
                "worker": worker}
    except Exception as exc:  # any failure of the model is a result to record
        return {"id": sample_id, "ok": False, "error": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(), "elapsed_s": time.perf_counter() - t0,
                "cpu_s": time.process_time() - c0, "worker": worker}


def _peak_rss_bytes() -> int:
    """Peak resident memory of the calling process (runs on each worker). [bytes]"""
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


# --------------------------------------------------------------------------- specification


def _versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in _VERSIONED:
        try:
            out[name] = _metadata.version(name)
        except _metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _check_count(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        what = "a positive integer" if minimum > 0 else "a non-negative integer"
        raise ValueError(f"{name} = {value!r} must be {what}")
    return int(value)


def _settings_and_preset(preset: str | Settings) -> tuple[Settings, str]:
    if isinstance(preset, Settings):
        return preset, "custom"
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    return resolve(preset), preset


def _load_inflow(inflow: str | Path | np.ndarray) -> tuple[NDArray[np.float64], str]:
    from .. import io as _io

    if isinstance(inflow, np.ndarray):
        return np.asarray(inflow, dtype=float), "array"
    label = str(inflow)
    if label not in _io.INFLOW_FILES:
        label = str(Path(inflow).resolve())
    return _io.load_inflow(inflow), label


def _mismatch(stored: Mapping[str, Any], asked: Mapping[str, Any]) -> list[str]:
    out = []
    for key, option in _IDENTITY.items():
        if key == "seed" and asked.get("seed") is None:
            continue  # no seed asked: resume whatever the store was seeded with
        if stored.get(key) != asked.get(key):
            s, a = stored.get(key), asked.get(key)
            if key == "settings":
                diff = sorted(k for k in set(s or {}) | set(a or {})
                              if (s or {}).get(k) != (a or {}).get(k))
                s, a = {k: (s or {}).get(k) for k in diff}, {k: (a or {}).get(k) for k in diff}
            out.append(f"{key} ({option}): store has {s!r}, asked {a!r}")
    return out


@dataclass(frozen=True, slots=True)
class RunReport:
    """What one :func:`run_ensemble` call did.

    Attributes
    ----------
    store : str
    planned, done, failed, pending : int
        Store totals after the call.
    evaluated : int
        Samples evaluated by this call (successes and failures).
    newly_failed : int
        Of those, the failures.
    wall_s : float
        From the first submission to the last result (0 if nothing ran). [s]
    startup_s : float
        Cluster start or connection time. [s]
    sample_s : tuple of float
        Wall time of each sample evaluated, measured on its worker. [s]
    sample_cpu_s : tuple of float
        CPU time of each (well below ``sample_s`` when the cores are shared). [s]
    worker_peak_rss : dict
        Peak resident memory of each worker process at the end of the run. [bytes]
    dashboard : str or None
        The Dask dashboard address.
    """

    store: str
    planned: int
    done: int
    failed: int
    pending: int
    evaluated: int = 0
    newly_failed: int = 0
    wall_s: float = 0.0
    startup_s: float = 0.0
    sample_s: tuple[float, ...] = ()
    sample_cpu_s: tuple[float, ...] = ()
    worker_peak_rss: dict | None = None
    dashboard: str | None = None

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


# --------------------------------------------------------------------------- engine


def _default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def _dask_client(workers: int | None, scheduler: str | None, dashboard_address: str):
    """A distributed Client: on a new LocalCluster, or connected to ``scheduler``."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except OSError as exc:
            raise ConnectionError(f"cannot reach the Dask scheduler at {scheduler}: {exc}"
                                  ) from exc
        try:
            yield client
        finally:
            client.close()
        return
    # One single-threaded process per core: the solver is numba code holding the GIL, and
    # processes keep one sample's memory from another's. The workers keep glibc's own
    # allocator settings (see _worker_environ).
    with (dask.config.set({"distributed.nanny.pre-spawn-environ": _worker_environ()}),
          LocalCluster(n_workers=workers or _default_workers(), threads_per_worker=1,
                       processes=True, dashboard_address=dashboard_address) as cluster,
          Client(cluster) as client):
        yield client


def _worker_environ() -> dict[str, Any]:
    """Dask's environment for new worker processes, less the allocator variables.

    Dask sets ``MALLOC_TRIM_THRESHOLD_`` (64 KiB) so that idle workers hand memory back.
    Setting it also fixes glibc's mmap threshold at 128 KiB, so every array above that is
    mapped and unmapped anew: a sample allocates its impulse responses, histories and
    records again each time, and the page faults cost 0.17 s of a 0.56 s sample. A
    sample's memory is bounded (about 220 MiB per worker), so nothing is lost by leaving
    glibc's adaptive thresholds.
    """
    import dask

    env = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}) or {})
    for name in WORKER_ALLOCATOR_VARIABLES:
        env.pop(name, None)
    return env


def _say(message: str, progress: bool) -> None:
    if progress:
        print(message, file=sys.stderr, flush=True)


def _open_or_create(store: EnsembleStore, asked: dict[str, Any], n: int, n_validation: int,
                    design: str, seed: int | None, box: dict, inflow_values: np.ndarray
                    ) -> tuple[dict[str, Any], np.ndarray, bool]:
    """Check an existing store against ``asked`` or plan a new one (in memory only)."""
    if store.exists():
        spec = store.read_spec()
        problems = _mismatch(spec, asked)
        if problems:
            raise StoreError(
                f"store {store.path} was created for another ensemble; refusing to mix them:\n  "
                + "\n  ".join(problems)
                + "\nre-run with the store's arguments (see `ensemble status`) or choose "
                  "another --store")
        return spec, store.read_design(), False
    store.check_creatable()
    plan = training_validation_design(n, n_validation, box, design, seed)
    planned = n + n_validation
    spec = dict(asked)
    spec.update({
        "format": FORMAT,
        "seed": plan.seed,
        "seed_given": seed is not None,
        "planned": planned,
        "id_width": max(5, len(str(planned - 1))),
        "validation_design": "random",
        "roles": {"training": [0, n], "validation": [n, planned]},
        "design_sha256": sha256_array(plan.X),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "versions": _versions(),
    })
    if spec["evaluate"] == MODEL_EVALUATE:
        from ..records import RECORD_LAYOUT

        spec["record_layout"] = {k: {"dims": list(v.dims), "shape": list(v.shape),
                                     "unit": v.unit} for k, v in RECORD_LAYOUT.items()}
    return spec, plan.X, True


def run_ensemble(
    store: str | Path,
    n: int,
    design: str = "sobol",
    seed: int | None = 0,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    preset: str | Settings = "corrected",
    inflow: str | Path | np.ndarray = "reconstructed",
    workers: int | None = None,
    scheduler: str | None = None,
    retry_failed: bool = False,
    evaluate: Evaluate | None = None,
    n_validation: int = 0,
    *,
    allow_outside_prior: bool = False,
    include_distal: bool = True,
    dashboard_address: str = ":8787",
    progress: bool = True,
) -> RunReport:
    """Plan, store and evaluate an ensemble; resume it if the store already exists.

    Parameters
    ----------
    store : str or Path
        Store directory (created; see :mod:`model.uq.store`).
    n : int
        Training samples (> 0): ids ``0 .. n-1``.
    design : {'sobol', 'lhs', 'random'}
        Training design (:mod:`model.uq.sampling`).
    seed : int or None
        Root seed of the design; None draws fresh entropy for a new store (recorded) and
        accepts an existing store's seed.
    bounds : mapping name -> (lower, upper), optional
        Sampling bounds of some parameters; the others keep the Table-2 prior. Checked by
        :func:`model.uq.sampling.check_bounds`: inside the prior unless
        ``allow_outside_prior``, and always physically possible.
    preset : str or Settings
        Numerical settings: a preset name, or a Settings object (recorded as 'custom').
    inflow : {'reconstructed', 'generic'}, path or ndarray
        MPA inflow (:func:`model.io.load_inflow`); stored in the store and hashed.
    workers : int, optional
        Worker processes of the LocalCluster (default: the cores available).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://HOST:PORT``) to use instead of a
        LocalCluster; its workers must be able to import this package.
    retry_failed : bool
        Also re-run the samples recorded as failed.
    evaluate : callable, optional
        Module-level, picklable ``params_dict -> record dict`` (default: the real model,
        :func:`model_evaluate`).
    n_validation : int
        Validation samples (>= 0), ids ``n .. n + n_validation - 1``, from an independent
        stream (:func:`model.uq.sampling.training_validation_design`).
    allow_outside_prior : bool
        Accept bounds (and so samples) outside the prior.
    include_distal : bool
        Whether model records include the distal profiles.
    dashboard_address : str
        Where a LocalCluster serves its dashboard (':0' picks a free port).
    progress : bool
        Print the dashboard address and a tqdm progress bar (rate, ETA, failures) to stderr.

    Returns
    -------
    RunReport

    Raises
    ------
    ParameterError
        For bad bounds (before anything is written).
    ValueError
        For bad sizes, design, preset, workers/scheduler, inflow or evaluate (before anything
        is written); :class:`StoreError` (a ValueError) for a store made for another ensemble,
        a non-store directory or a store in use.
    ConnectionError
        If ``scheduler`` cannot be reached (the store is then created but nothing run).

    Notes
    -----
    Call it under ``if __name__ == "__main__":`` in scripts: the LocalCluster starts worker
    processes that import the main module.
    """
    from ..io import load_network

    # ---- validate everything before touching the file system
    n = _check_count("n", n, 1)
    n_validation = _check_count("n_validation", n_validation, 0)
    if design not in DESIGNS:
        raise ValueError(f"unknown design {design!r}; choose one of {', '.join(DESIGNS)}")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer)
                             or seed < 0):
        raise ValueError(f"seed = {seed!r} must be a non-negative integer or None")
    if workers is not None and scheduler is not None:
        raise ValueError("give workers (a LocalCluster) or scheduler (an address), not both")
    if workers is not None:
        workers = _check_count("workers", workers, 1)
    if scheduler is not None and (not isinstance(scheduler, str) or not scheduler.strip()):
        raise ValueError(f"scheduler = {scheduler!r} must be an address like tcp://HOST:PORT")
    settings, preset_name = _settings_and_preset(preset)
    network = load_network(settings.network)
    box = check_bounds(bounds, allow_outside_prior=allow_outside_prior,
                       min_root_radius=network.min_tree_root_radius())
    inflow_values, inflow_label = _load_inflow(inflow)
    if inflow_values.shape != (settings.steps_per_period + 1,):
        raise ValueError(f"inflow has {inflow_values.shape} samples; the settings need "
                         f"{settings.steps_per_period + 1}")
    if evaluate is None:
        evaluate_name = MODEL_EVALUATE
        if include_distal and importlib.util.find_spec("model.distal") is None:
            # Refuse now rather than fail every sample after its solve.
            raise ValueError("the distal profiles of the records need model.distal, which is "
                             "not available; pass include_distal=False (--no-distal) for "
                             "proximal-only records")
    elif callable(evaluate):
        evaluate_name = _callable_name(evaluate)
    else:
        raise ValueError(f"evaluate = {evaluate!r} is not callable")
    asked = {
        "n_training": n,
        "n_validation": n_validation,
        "design": design,
        "seed": None if seed is None else int(seed),
        "names": list(box),
        "bounds": {k: [float(lo), float(hi)] for k, (lo, hi) in box.items()},
        "allow_outside_prior": bool(allow_outside_prior),
        "preset": preset_name,
        "settings": settings.as_dict(),
        "inflow": inflow_label,
        "inflow_sha256": sha256_array(inflow_values),
        "evaluate": evaluate_name,
        "include_distal": bool(include_distal) if evaluate is None else None,
    }
    st = EnsembleStore(store)
    spec, X, new = _open_or_create(st, asked, n, n_validation, design, seed, box,
                                   inflow_values)
    if new:
        st.create(spec, X, inflow_values)
    else:
        inflow_values = st.read_inflow()
    planned, width = int(spec["planned"]), int(spec["id_width"])
    n_train = int(spec["n_training"])
    names = list(spec["names"])

    with st.locked():
        states = st.states(planned)
        todo = states["pending"] + (states["failed"] if retry_failed else [])
        # validation runs first: a store stopped part-way can already be fitted and validated
        todo.sort(key=lambda i: (i < n_train, i))
        if not todo:
            _say(f"store {st.path}: nothing to do ({len(states['done'])} done, "
                 f"{len(states['failed'])} failed of {planned})", progress)
            return RunReport(str(st.path), planned, len(states["done"]),
                             len(states["failed"]), 0)
        if evaluate is None:
            evaluate = functools.partial(model_evaluate, settings=settings, inflow=inflow_values,
                                         allow_outside_prior=allow_outside_prior,
                                         include_distal=include_distal)
        return _execute(st, evaluate, X, names, n_train, width, planned, states, todo,
                        workers, scheduler, dashboard_address, progress)


def _execute(st: EnsembleStore, evaluate: Evaluate, X: np.ndarray, names: list[str],
             n_train: int, width: int, planned: int, states: dict[str, list[int]],
             todo: list[int], workers: int | None, scheduler: str | None,
             dashboard_address: str, progress: bool) -> RunReport:
    """Evaluate ``todo`` on Dask and write each result as it arrives (lock held)."""
    from distributed import as_completed
    from tqdm import tqdm

    done = len(states["done"])
    retrying = set(todo) & set(states["failed"])
    failed = len(states["failed"]) - len(retrying)  # failures kept, plus new ones
    t0 = time.perf_counter()
    sample_s: list[float] = []
    sample_cpu_s: list[float] = []
    evaluated = newly_failed = 0
    with _dask_client(workers, scheduler, dashboard_address) as client:
        startup_s = time.perf_counter() - t0
        dashboard = client.dashboard_link
        n_workers = len(client.scheduler_info().get("workers", {}))
        _say(f"Dask dashboard: {dashboard}  ({n_workers} workers; store {st.path}: "
             f"{len(todo)} to run, {done} done, {failed} failed of {planned})", progress)
        # Ship the evaluate callable (with its settings and inflow) to each worker once,
        # instead of inside every task.
        [evaluate_future] = client.scatter([evaluate], broadcast=True, hash=False)
        token = uuid.uuid4().hex[:8]
        t_submit = time.perf_counter()
        futures = [
            client.submit(_evaluate_sample, evaluate_future, sid,
                          {k: float(v) for k, v in zip(names, X[sid])},
                          key=f"sample-{sid:0{width}d}-{token}", pure=False)
            for sid in todo
        ]
        sid_of = {f.key: sid for f, sid in zip(futures, todo)}
        # as_completed holds the futures; dropping ours frees each result once written.
        arrivals = as_completed(futures)
        del futures
        bar = tqdm(total=planned, initial=done + failed, unit="run", desc="ensemble",
                   disable=not progress, file=sys.stderr, dynamic_ncols=True, smoothing=0.1)
        bar.set_postfix(failed=failed, refresh=False)
        try:
            for future in arrivals:
                sid = sid_of[future.key]
                if future.status == "cancelled":  # scheduler gone: the sample stays pending
                    continue
                if future.status == "finished":
                    result = future.result()
                else:  # the task itself failed: lost worker, unpicklable result, ...
                    exc = future.exception()
                    result = {"ok": False, "error": f"{type(exc).__name__}: {exc}",
                              "traceback": "".join(traceback.format_tb(future.traceback())),
                              "elapsed_s": None, "cpu_s": None, "worker": None}
                future.release()
                evaluated += 1
                meta = {"id": sid, "role": "training" if sid < n_train else "validation",
                        "params": {k: float(v) for k, v in zip(names, X[sid])},
                        "elapsed_s": result["elapsed_s"], "cpu_s": result["cpu_s"],
                        "worker": result["worker"],
                        "finished": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")}
                if result["elapsed_s"] is not None:
                    sample_s.append(float(result["elapsed_s"]))
                    sample_cpu_s.append(float(result["cpu_s"]))
                if result.get("notes"):
                    meta["notes"] = result["notes"]
                if result["ok"]:
                    st.write_sample(sid, width, result["record"], meta)
                    done += 1
                else:
                    meta.update(error=result["error"], traceback=result["traceback"])
                    st.write_failure(sid, width, meta)
                    failed += 1
                    newly_failed += 1
                    if progress:
                        first_line = (result["error"].splitlines() or [""])[0]
                        bar.write(f"sample {sid} failed: {first_line}", file=sys.stderr)
                bar.set_postfix(failed=failed, refresh=False)
                bar.update(1)
            wall_s = time.perf_counter() - t_submit
            rss = client.run(_peak_rss_bytes)
        finally:
            bar.close()
    states = st.states(planned)
    report = RunReport(str(st.path), planned, len(states["done"]), len(states["failed"]),
                       len(states["pending"]), evaluated, newly_failed, wall_s, startup_s,
                       tuple(sample_s), tuple(sample_cpu_s), rss, dashboard)
    _say(f"store {st.path}: {report.done} done, {report.failed} failed, {report.pending} "
         f"pending of {planned} ({evaluated} evaluated, {newly_failed} failed, "
         f"{wall_s:.1f} s)", progress)
    return report


# --------------------------------------------------------------------------- reading


def ensemble_status(store: str | Path) -> dict[str, int]:
    """Counts of planned, done, failed and pending samples of a store.

    Raises
    ------
    StoreError
        If ``store`` is not an ensemble store.

    Examples
    --------
    >>> ensemble_status("no/such/store")  # doctest: +IGNORE_EXCEPTION_DETAIL
    Traceback (most recent call last):
    model.uq.store.StoreError: no/such/store is not an ensemble store (no design.json)
    """
    st = EnsembleStore(store)
    spec = st.read_spec()
    states = st.states(int(spec["planned"]))
    return {"planned": int(spec["planned"]), "done": len(states["done"]),
            "failed": len(states["failed"]), "pending": len(states["pending"])}


def store_failures(store: str | Path) -> dict[int, dict[str, Any]]:
    """The failure notes of a store, by sample id."""
    st = EnsembleStore(store)
    spec = st.read_spec()
    width = int(spec["id_width"])
    return {i: st.read_failure(i, width) for i in st.states(int(spec["planned"]))["failed"]}


def load_ensemble(
    store: str | Path,
    subset: str = "all",
    fields: tuple[str, ...] | list[str] | None = None,
) -> tuple[NDArray[np.float64], dict[str, np.ndarray], NDArray[np.int64]]:
    """The completed samples of a store, stacked.

    Parameters
    ----------
    store : str or Path
    subset : {'all', 'training', 'validation'}
        Which rows of the design.
    fields : sequence of str, optional
        Record entries to load (default all).

    Returns
    -------
    X : ndarray, (n_done, d)
        Parameters of the completed samples, columns ``design.json['names']``.
    records : dict of str to ndarray
        Each record entry stacked along a new first axis, ``(n_done, ...)``.
    ids : ndarray of int, (n_done,)
        Sample ids (rows of the design), increasing. Failed and pending samples are absent.

    Raises
    ------
    StoreError
        If ``store`` is not an ensemble store.
    ValueError
        For an unknown subset, or records whose entries or shapes disagree.
    """
    st = EnsembleStore(store)
    spec = st.read_spec()
    planned, width, n_train = int(spec["planned"]), int(spec["id_width"]), int(spec["n_training"])
    ranges = {"all": (0, planned), "training": (0, n_train), "validation": (n_train, planned)}
    if subset not in ranges:
        raise ValueError(f"subset {subset!r} must be one of {', '.join(ranges)}")
    lo, hi = ranges[subset]
    ids = np.array([i for i in st.states(planned)["done"] if lo <= i < hi], dtype=np.int64)
    X = st.read_design()[ids]
    stacks: dict[str, list[np.ndarray]] = {}
    first: dict[str, tuple] | None = None
    for i in ids:
        record, _ = st.read_sample(int(i), width, None if fields is None else tuple(fields))
        layout = {k: (v.shape, v.dtype) for k, v in record.items()}
        if first is None:
            first = layout
            stacks = {k: [] for k in record}
        elif layout != first:
            raise ValueError(f"record {int(i)} of {st.path} has entries {layout}, unlike the "
                             f"first record's {first}")
        for k, v in record.items():
            stacks[k].append(v)
    records = {k: np.stack(v) for k, v in stacks.items()}
    return X, records, ids
