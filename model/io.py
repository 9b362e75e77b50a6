"""File input and output: the only module that reads or writes files.

Assets (networks, waveforms) are located with ``importlib.resources``-style paths relative
to the installed project, never the working directory.
"""

from __future__ import annotations

import csv
import warnings
from pathlib import Path

import numpy as np

from .network import Network, from_table

ASSETS = Path(__file__).resolve().parent.parent / "assets"

INFLOW_FILES = {
    "reconstructed": "mpa_inflow_reconstructed.dat",
    "generic": "mpa_inflow_generic.dat",
}
LA_FILES = {"default": "la_pressure.dat"}

#: Samples of a boundary waveform over one period (both ends on a period boundary).
WAVEFORM_SAMPLES = 8193


class WaveformResampled(UserWarning):
    """A user-supplied waveform was resampled to the model's cycle."""


def asset_path(*parts: str) -> Path:
    path = ASSETS.joinpath(*parts)
    if not path.exists():
        raise FileNotFoundError(f"asset {path} is missing; is the project installed editable?")
    return path


def load_network(name: str = "paper") -> Network:
    """Load a vessel table from ``assets/networks/<name>.csv`` ('paper' or 'reference')."""
    if name not in ("paper", "reference"):
        raise ValueError(f"unknown network {name!r}; choose 'paper' or 'reference'")
    path = asset_path("networks", f"{name}.csv")
    with path.open() as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    return from_table(rows, name)


def read_waveform(path: str | Path, samples: int = WAVEFORM_SAMPLES) -> tuple[np.ndarray, bool]:
    """Read a one-column waveform covering exactly one period.

    A file with another number of samples is linearly resampled (treating its samples as
    equally spaced over one period, both ends included) to ``samples`` points. A file with
    two columns is read as (time, value) and resampled over its own time span.

    Returns
    -------
    values : ndarray, (samples,)
    resampled : bool
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"waveform file {path} does not exist")
    data = np.loadtxt(path, ndmin=2)
    if data.shape[1] == 1:
        values = data[:, 0]
        t = np.linspace(0.0, 1.0, values.size)
    elif data.shape[1] == 2:
        t, values = data[:, 0], data[:, 1]
        if np.any(np.diff(t) <= 0):
            raise ValueError(f"waveform file {path}: time column must increase")
        t = (t - t[0]) / (t[-1] - t[0])
    else:
        raise ValueError(f"waveform file {path}: expected 1 or 2 columns, got {data.shape[1]}")
    if values.size < 4 or not np.all(np.isfinite(values)):
        raise ValueError(f"waveform file {path}: needs at least 4 finite samples")
    if data.shape[1] == 1 and values.size == samples:
        return values.astype(float), False
    new_t = np.linspace(0.0, 1.0, samples)
    return np.interp(new_t, t, values), True


def load_inflow(inflow: str | Path = "reconstructed") -> np.ndarray:
    """MPA inflow over one period, 8193 samples. [mL/s]

    ``inflow`` is 'reconstructed' (default), 'generic' or a file path; a file of another
    length or with a time column is resampled to the model's cycle with a warning.
    """
    if isinstance(inflow, str) and inflow in INFLOW_FILES:
        return read_waveform(asset_path("waveforms", INFLOW_FILES[inflow]))[0]
    values, resampled = read_waveform(inflow)
    if resampled:
        warnings.warn(
            f"inflow {inflow}: resampled to {WAVEFORM_SAMPLES} samples over the model's "
            "0.85 s cycle", WaveformResampled, stacklevel=2)
    return values


def load_la_pressure(la: str | Path | None = None) -> np.ndarray:
    """Left-atrial pressure over one period, 8193 samples. [mmHg]"""
    if la is None or (isinstance(la, str) and la in LA_FILES):
        return read_waveform(asset_path("waveforms", LA_FILES["default"]))[0]
    values, resampled = read_waveform(la)
    if resampled:
        warnings.warn(
            f"left-atrial pressure {la}: resampled to {WAVEFORM_SAMPLES} samples over the "
            "model's 0.85 s cycle", WaveformResampled, stacklevel=2)
    return values
