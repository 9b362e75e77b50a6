"""Cheap stand-ins for the model, for testing the ensemble engine (not public API).

Each is a module-level ``params_dict -> record`` function, so Dask workers can import it.
Keyword arguments (bound with ``functools.partial``) configure :func:`toy_evaluate`; when they
are not given, environment variables (inherited by LocalCluster workers) do, because a function
named on a command line (``--evaluate model.uq._toy:toy_evaluate``) takes no other arguments:

``PULMO_TOY_LOG``
    If set, a file to which every evaluation appends one line, ``repr`` of its parameter
    values, *before* it computes: a test can count how often each sample was evaluated.
``PULMO_TOY_DELAY_S``
    Seconds each evaluation sleeps (default 0), to keep samples in flight.
``PULMO_TOY_FAIL_ABOVE``
    If set, :func:`toy_evaluate` raises for ``alpha`` above this value, and
    ``PULMO_TOY_FAIL_MARKER`` (a file path) lifts the failure when the file exists, so a
    test can make samples fail and then succeed on retry.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from ..params import NAMES


class ToyFailure(RuntimeError):
    """Raised by :func:`toy_evaluate` on purpose."""


def _log(values: Mapping[str, float], path: str | None) -> None:
    if path:
        line = repr(tuple(float(values[n]) for n in NAMES)) + "\n"
        # One small O_APPEND write per line: concurrent workers cannot interleave it.
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, line.encode())
        finally:
            os.close(fd)


def toy_evaluate(
    values: Mapping[str, float],
    *,
    log: str | None = None,
    delay_s: float | None = None,
    fail_above: float | None = None,
    fail_marker: str | None = None,
) -> dict[str, NDArray[np.float64]]:
    """A smooth function of the eight parameters with a record-like output.

    Parameters
    ----------
    values : mapping name -> float
    log : str, optional
        File to append ``repr`` of the parameter values to, before computing (default
        ``$PULMO_TOY_LOG``).
    delay_s : float, optional
        Seconds to sleep (default ``$PULMO_TOY_DELAY_S`` or 0). [s]
    fail_above : float, optional
        Raise :class:`ToyFailure` for ``alpha`` above this (default ``$PULMO_TOY_FAIL_ABOVE``)
        ...
    fail_marker : str, optional
        ... unless this file exists (default ``$PULMO_TOY_FAIL_MARKER``).

    Returns
    -------
    dict
        ``y`` (3,): a sum, a product and a sine of the scaled inputs; ``series`` (4, 5): a
        small time-series-like array.

    Raises
    ------
    ToyFailure
        When ``fail_above`` asks for it.
    """
    env = os.environ
    log = env.get("PULMO_TOY_LOG") if log is None else log
    delay_s = float(env.get("PULMO_TOY_DELAY_S") or 0) if delay_s is None else delay_s
    if fail_above is None and env.get("PULMO_TOY_FAIL_ABOVE"):
        fail_above = float(env["PULMO_TOY_FAIL_ABOVE"])
    fail_marker = env.get("PULMO_TOY_FAIL_MARKER") if fail_marker is None else fail_marker
    _log(values, log)
    if delay_s > 0:
        time.sleep(delay_s)
    if (fail_above is not None and float(values["alpha"]) > fail_above
            and not (fail_marker and os.path.exists(fail_marker))):
        raise ToyFailure(f"alpha = {values['alpha']:.6g} is above {fail_above} (on purpose)")
    x = np.array([float(values[n]) for n in NAMES])
    u = x / np.array([8e5, 2.5e5, 8.5e5, 0.86, 0.65, 30.0, 30.0, 0.0055])
    y = np.array([u.sum(), np.prod(u), np.sin(u[3] * u[4])])
    t = np.linspace(0.0, 1.0, 5)
    series = np.outer(u[:4], np.sin(2 * np.pi * t) + 1.0)
    return {"y": y, "series": series}


def always_fail(values: Mapping[str, float]) -> dict[str, NDArray[np.float64]]:
    """Raise :class:`ToyFailure` for every sample (for testing failure handling)."""
    raise ToyFailure(f"sample with alpha = {values['alpha']:.6g} fails (on purpose)")
