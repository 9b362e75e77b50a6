"""Full-solver runs for the dashboard's Verify button, in background processes.

A solve costs 0.5-1.5 s of CPU (the first in a worker also loads the compiled kernels); run
in the server process it would freeze every page of every user for that long. :data:`QUEUE`
is one :class:`SolverQueue` per server process, shared by all sessions: a
``ProcessPoolExecutor`` with a bounded number of workers (the runs at once)
and a bounded number of accepted runs (running plus waiting); a page asking for more is told
the solver is busy instead of growing the queue without end.

:func:`solve` is the function the worker processes run; it must live in an importable module
(not in a served script) so that the ``spawn`` start method can find it. ``spawn`` rather than
``fork`` because the server process has threads (Tornado, Bokeh), and forking a threaded
process can deadlock. The workers run at a lower scheduling priority (:data:`WORKER_NICE`,
POSIX), so that a solve takes the cores only when the pages' moves leave them idle (no
difference was measured in the load benchmark, whose sessions press Verify once:
``docs/dashboard/README.md``).

Environment
-----------
``PULMO_VERIFY_WORKERS``
    Solver processes at once (default 1: the machines this runs on have few cores).
``PULMO_VERIFY_MAX_PENDING``
    Runs accepted at once, running plus waiting (default 4).
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from concurrent.futures import BrokenExecutor, CancelledError, Executor, Future, ProcessPoolExecutor
from typing import Any

__all__ = ["QUEUE", "QueueFull", "SolverQueue", "solve", "warm_up"]


def solve(params: Mapping[str, float], preset: str) -> dict[str, Any]:
    """Run the full model and return its sample record (worker-process entry point).

    Parameters
    ----------
    params : mapping name -> float
        The eight parameters [units of ``model.params.PARAMETERS``], and optionally the
        boundary inputs ``cardiac_output`` [L/min] and ``la_mean_pressure`` [mmHg], passed to
        :func:`model.solver.simulate` as its keywords (left out: the shipped waveforms as
        loaded, which is what an 8-input surrogate assumes).
    preset : str
        Numerical preset of the solver (``'corrected'`` or ``'reference'``), the same as the
        surrogate's.

    Returns
    -------
    dict
        ``record`` (group -> float32 array, the layout of a surrogate prediction),
        ``elapsed_s`` (wall time of the solve [s]) and ``pid`` (the worker's process id).

    Raises
    ------
    model.params.ParameterError
        Invalid parameters.
    model.solver.SimulationError
        The solver failed (CFL, Newton, no periodic convergence, ...).
    """
    from model.boundary import split_boundary
    from model.records import sample_record
    from model.solver import simulate

    t0 = time.perf_counter()
    rest, boundary = split_boundary(params)
    solution = simulate(rest, preset=preset, cardiac_output=boundary.get("cardiac_output"),
                        la_mean_pressure=boundary.get("la_mean_pressure"))
    record = sample_record(solution)
    return {"record": record, "elapsed_s": time.perf_counter() - t0, "pid": os.getpid()}


def warm_up() -> int:
    """Import the solver (numba loads its cached kernels) and the calibration's samplers in a
    worker, so that neither a first Verify nor a first fit pays for it; returns the pid."""
    import model.records  # noqa: F401
    import model.solver  # noqa: F401

    try:  # the fit panel's imports (a second or two of arviz and xarray)
        import arviz  # noqa: F401
        import emcee  # noqa: F401

        import model.uq.calibrate  # noqa: F401
    except ImportError:  # the solver still works without them
        pass

    return os.getpid()


class QueueFull(RuntimeError):
    """More runs were asked for than the queue accepts; try again later."""


class SolverQueue:
    """A bounded, shared queue of background solves.

    The queue hands a run to its executor only when a worker is free; until then the run
    waits here, in submission order, and :meth:`cancel` can withdraw it. (A
    ``ProcessPoolExecutor`` moves more runs than it has workers into its call queue, where
    they count as running and can no longer be cancelled: a closed page's solve would run.)

    Parameters
    ----------
    max_workers : int
        Runs at once (worker processes).
    max_pending : int
        Runs accepted at once, running plus waiting; :meth:`submit` refuses more.
    executor_factory : callable, optional
        ``f(max_workers) -> Executor``; default a ``spawn`` ``ProcessPoolExecutor``. Tests
        pass a thread pool.
    """

    def __init__(self, max_workers: int = 1, max_pending: int = 4,
                 executor_factory: Callable[[int], Executor] | None = None):
        if max_workers < 1 or max_pending < max_workers:
            raise ValueError("need max_workers >= 1 and max_pending >= max_workers")
        self.max_workers = int(max_workers)
        self.max_pending = int(max_pending)
        self._factory = executor_factory or _process_pool
        self._executor: Executor | None = None
        self._lock = threading.Lock()
        self._pending: list[Future] = []  # the runs' futures, running and waiting, in order
        self._waiting: deque[tuple[Future, Callable, tuple]] = deque()
        self._running: set[Future] = set()  # the executor's futures of the runs it has

    @property
    def pending(self) -> int:
        """Runs accepted and not finished (running plus waiting)."""
        with self._lock:
            return len(self._pending)

    def position(self, future: Future) -> int:
        """Runs ahead of ``future`` beyond the free workers: 0 when it runs (or will at once)."""
        with self._lock:
            try:
                i = self._pending.index(future)
            except ValueError:
                return 0
        return max(0, i - self.max_workers + 1)

    def busy(self) -> bool:
        """Whether a new run would have to wait."""
        return self.pending >= self.max_workers

    def submit(self, fn: Callable, /, *args: Any) -> Future:
        """Queue ``fn(*args)``. Raises :class:`QueueFull` when ``max_pending`` runs are queued.

        A pool whose worker died (killed, out of memory) refuses every later run; it is
        replaced by a fresh one when the next run starts, so one lost worker does not end
        Verify for every user of the server. The runs that were in the dead pool have
        already failed with ``BrokenProcessPool``, which their pages report (and left the
        pending list).
        """
        future: Future = Future()
        with self._lock:
            if len(self._pending) >= self.max_pending:
                raise QueueFull(f"the solver is busy: {len(self._pending)} runs are queued "
                                f"(at most {self.max_pending}); try again in a minute")
            self._pending.append(future)
            self._waiting.append((future, fn, args))
        future.add_done_callback(self._finished)
        self._dispatch()
        return future

    def _dispatch(self) -> None:
        """Start waiting runs while a worker is free."""
        while True:
            with self._lock:
                if not self._waiting or len(self._running) >= self.max_workers:
                    return
                future, fn, args = self._waiting.popleft()
                if not future.set_running_or_notify_cancel():
                    continue  # cancelled while it waited
                try:
                    inner = self._start(fn, args)
                except Exception as exc:  # the executor refused it: the run fails
                    failed = exc
                else:
                    failed = None
                    self._running.add(inner)
            if failed is not None:
                future.set_exception(failed)
            else:
                inner.add_done_callback(lambda done, outer=future: self._relay(done, outer))

    def _start(self, fn: Callable, args: tuple) -> Future:
        if self._executor is None:
            self._executor = self._factory(self.max_workers)
        try:
            return self._executor.submit(fn, *args)
        except BrokenExecutor:  # a worker died: the pool refuses every run; replace it
            broken, self._executor = self._executor, self._factory(self.max_workers)
            broken.shutdown(wait=False, cancel_futures=True)
            return self._executor.submit(fn, *args)

    def _relay(self, inner: Future, outer: Future) -> None:
        """A run ended in the executor: pass its outcome on and start the next run."""
        with self._lock:
            self._running.discard(inner)
            more = bool(self._waiting)
        if inner.cancelled():
            outer.set_exception(CancelledError("the solver stopped before this run"))
        elif inner.exception() is not None:
            outer.set_exception(inner.exception())
        else:
            outer.set_result(inner.result())
        # the next run starts from a thread of its own: this callback may run in the
        # executor's manager thread holding the executor's lock (a broken pool), and
        # submitting from here would wait for that lock forever
        if more:
            threading.Thread(target=self._dispatch, name="solver-queue", daemon=True).start()

    def _finished(self, future: Future) -> None:
        with self._lock:
            if future in self._pending:
                self._pending.remove(future)

    def cancel(self, future: Future) -> bool:
        """Cancel a waiting run (True), or release a running one (False: it runs to its end
        in the background and its result is discarded; it still counts as pending)."""
        return future.cancel()

    def shutdown(self) -> None:
        """Stop the workers now (waiting runs are cancelled, running ones killed)."""
        with self._lock:
            executor, self._executor = self._executor, None
            waiting = [future for future, _, _ in self._waiting]
            self._waiting.clear()
            self._running.clear()
            self._pending.clear()
        for future in waiting:
            future.cancel()
        if executor is None:
            return
        processes = list(getattr(executor, "_processes", {}).values())
        executor.shutdown(wait=False, cancel_futures=True)
        for proc in processes:
            if proc.is_alive():
                proc.terminate()
        for proc in processes:
            proc.join(timeout=5)


#: Niceness added to the solver worker processes (POSIX; 19 at most).
WORKER_NICE = 10


def _lower_priority() -> None:
    """Worker-process initializer: lower this process's scheduling priority by
    :data:`WORKER_NICE` (up to the lowest, 19); a platform without ``os.nice`` keeps its
    priority."""
    if hasattr(os, "nice"):
        os.nice(max(0, min(WORKER_NICE, 19 - os.nice(0))))


def _process_pool(max_workers: int) -> Executor:
    return ProcessPoolExecutor(max_workers=max_workers, initializer=_lower_priority,
                               mp_context=multiprocessing.get_context("spawn"))


def _env_int(name: str, default: int) -> int:
    try:
        return max(1, int(os.environ.get(name, default)))
    except ValueError:
        return default


_WORKERS = _env_int("PULMO_VERIFY_WORKERS", 1)

#: The queue shared by every session of this process.
QUEUE = SolverQueue(max_workers=_WORKERS,
                    max_pending=max(_WORKERS, _env_int("PULMO_VERIFY_MAX_PENDING", 4)))


def record_arrays(result: Mapping[str, Any]) -> dict[str, Any]:
    """The record of a :func:`solve` result as float64 arrays."""
    import numpy as np

    return {k: np.asarray(v, dtype=np.float64) for k, v in result["record"].items()}
