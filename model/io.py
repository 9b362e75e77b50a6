"""File input and output: the only module that reads or writes files.

Assets (networks, waveforms, surrogates) are located relative to the package, never the
working directory: :func:`find_assets` finds them in a checkout (the repository's top-level
``assets/``, also what an editable install sees) and in an installed wheel (package data
``model/assets/``, mapped from the same folder by ``pyproject.toml``).
"""

from __future__ import annotations

import csv
import json
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .labels import LOCATIONS
from .network import Network, from_table

#: A file every asset folder holds (how :func:`find_assets` recognises one).
_ASSET_MARKER = ("networks", "paper.csv")


def find_assets() -> Path:
    """The folder of the shipped data: ``model/assets`` in an installed wheel, else the
    checkout's top-level ``assets/`` (repository or editable install).

    >>> (find_assets() / "networks" / "paper.csv").is_file()
    True
    """
    package = Path(__file__).resolve().parent
    candidates = (package / "assets", package.parent / "assets")
    for folder in candidates:
        if folder.joinpath(*_ASSET_MARKER).is_file():
            return folder
    return candidates[-1]  # asset_path says what is missing


#: The shipped data (networks, waveforms, surrogates).
ASSETS = find_assets()

#: Where generated runs (``runs/``) and outputs (``out/``) go by default: the repository in
#: a checkout, the working directory when the package is installed (never site-packages).
PROJECT_ROOT = (ASSETS.parent if ASSETS.parent != Path(__file__).resolve().parent
                else Path.cwd())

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
        raise FileNotFoundError(f"asset {path} is missing: neither the checkout's assets/ nor "
                                "the installed package data holds it")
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


def resample_period(values: np.ndarray, samples: int) -> np.ndarray:
    """Linearly resample a one-period waveform (both ends on period boundaries)."""
    values = np.asarray(values, dtype=float)
    if values.ndim != 1 or values.size < 2:
        raise ValueError(f"a waveform must be one-dimensional, got shape {values.shape}")
    if values.size == samples:
        return values
    return np.interp(np.linspace(0.0, 1.0, samples), np.linspace(0.0, 1.0, values.size),
                     values)


def load_inflow(inflow: str | Path = "reconstructed") -> np.ndarray:
    """MPA inflow over one period, 8193 samples. [mL/s]

    ``inflow`` is 'reconstructed' (default), 'generic' or a file path; a file of another
    length or with a time column is resampled to the model's cycle with a warning.
    """
    return _load_waveform(inflow, INFLOW_FILES, "inflow")


def load_la_pressure(la: str | Path | None = None) -> np.ndarray:
    """Left-atrial pressure over one period, 8193 samples. [mmHg]

    ``la`` is None or 'default' (the shipped waveform) or a file path, resampled as in
    :func:`load_inflow`.
    """
    return _load_waveform("default" if la is None else la, LA_FILES, "left-atrial pressure")


def _load_waveform(source: str | Path, shipped: Mapping[str, str], what: str) -> np.ndarray:
    """A shipped waveform by name, or a file read with :func:`read_waveform` (warns when it
    was resampled)."""
    if isinstance(source, str) and source in shipped:
        return read_waveform(asset_path("waveforms", shipped[source]))[0]
    values, resampled = read_waveform(source)
    if resampled:
        warnings.warn(
            f"{what} {source}: resampled to {WAVEFORM_SAMPLES} samples over the "
            "model's 0.85 s cycle", WaveformResampled, stacklevel=3)
    return values


#: Key (npz) or file stem (directory) of the JSON metadata of an array bundle.
_BUNDLE_METADATA = "metadata"


def write_array_bundle(
    path: str | Path, arrays: Mapping[str, np.ndarray], metadata: Mapping[str, Any]
) -> Path:
    """Write named arrays plus JSON metadata, as one ``.npz`` file or as a directory.

    Parameters
    ----------
    path : str or Path
        A name ending in ``.npz`` gives one uncompressed npz file; any other name gives a
        directory (created if needed) of ``<name>.npy`` files plus ``metadata.json``.
    arrays : mapping of str to ndarray
        Numeric arrays (no object arrays: the files are read without pickle).
    metadata : mapping
        JSON-serialisable description.

    Returns
    -------
    Path
        The file or directory written.

    Raises
    ------
    ValueError
        If ``metadata`` is not JSON-serialisable or an array name is reserved or unsafe.
    """
    path = Path(path)
    try:
        text = json.dumps(dict(metadata), indent=1, sort_keys=True)
    except TypeError as exc:
        raise ValueError(f"metadata is not JSON-serialisable: {exc}") from None
    for name in arrays:
        if name == _BUNDLE_METADATA or not name.isidentifier():
            raise ValueError(f"array name {name!r} is reserved or not an identifier")
    if path.suffix == ".npz":
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, **{_BUNDLE_METADATA: np.array(text)}, **dict(arrays))
        return path
    path.mkdir(parents=True, exist_ok=True)
    for name, value in arrays.items():
        np.save(path / f"{name}.npy", np.asarray(value), allow_pickle=False)
    (path / f"{_BUNDLE_METADATA}.json").write_text(text + "\n")
    return path


def read_array_bundle(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read what :func:`write_array_bundle` wrote (npz file or directory).

    Returns
    -------
    arrays : dict of str to ndarray
    metadata : dict

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        If it holds no bundle metadata.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist")
    if path.is_dir():
        meta_file = path / f"{_BUNDLE_METADATA}.json"
        if not meta_file.exists():
            raise ValueError(f"{path} is not an array bundle: {meta_file.name} is missing")
        metadata = json.loads(meta_file.read_text())
        arrays = {f.stem: np.load(f, allow_pickle=False) for f in sorted(path.glob("*.npy"))}
        return arrays, metadata
    with np.load(path, allow_pickle=False) as data:
        if _BUNDLE_METADATA not in data.files:
            raise ValueError(f"{path} is not an array bundle: no {_BUNDLE_METADATA!r} entry")
        arrays = {k: data[k] for k in data.files if k != _BUNDLE_METADATA}
        metadata = json.loads(str(data[_BUNDLE_METADATA]))
    return arrays, metadata


def _location_rows(solution):
    """(time, location, vessel) index grids in the row order of the reference output."""
    nt, nl, nv = solution.pressure_mmhg.shape
    ti, li, vi = np.meshgrid(np.arange(nt), np.arange(nl), np.arange(nv), indexing="ij")
    names = np.asarray(solution.network.names, dtype=object)
    locs = np.asarray(LOCATIONS, dtype=object)
    return ti.ravel(), locs[li.ravel()], names[vi.ravel()]


def _write_csv(path, header, columns, fmts):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    with tmp.open("w", newline="") as fh:
        fh.write(",".join(header) + "\n")
        rows = zip(*columns)
        fmt = ",".join(fmts) + "\n"
        fh.writelines(fmt % row for row in rows)
    tmp.replace(path)


def write_simulation_csv(solution, path, wss: bool = False) -> None:
    """The last cycle as CSV: ``time_in_cycle_s, vessel_name, location, pressure_mmHg,
    flow_ml_s, area_cm2`` (+ ``wss_dyn_cm2``), 512 samples x 3 locations x 27 vessels.
    Flow is positive in the direction of blood flow (toward the atrium in veins)."""
    ti, loc, name = _location_rows(solution)
    cols = [solution.time_in_cycle_s[ti], name, loc, solution.pressure_mmhg.ravel(),
            solution.blood_flow_ml_s.ravel(), solution.area_cm2.ravel()]
    header = ["time_in_cycle_s", "vessel_name", "location", "pressure_mmHg", "flow_ml_s",
              "area_cm2"]
    fmts = ["%.10f", "%s", "%s", "%.10g", "%.10g", "%.10g"]
    if wss:
        cols.append(solution.wall_shear_stress().ravel())
        header.append("wss_dyn_cm2")
        fmts.append("%.10g")
    _write_csv(path, header, cols, fmts)


def write_output_dir(solution, directory) -> None:
    """All outputs of one run (issue 4): ``proximal.csv``, ``wave_intensity.csv``,
    ``cyclic_stretch.csv``, ``distal.csv`` and the full solution ``solution.nc``."""
    from .qoi import qoi_times

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    write_simulation_csv(solution, directory / "proximal.csv", wss=True)
    names = np.asarray(solution.network.names, dtype=object)
    locs = np.asarray(LOCATIONS, dtype=object)

    wia = solution.wave_intensity()
    nl, nv, ni = wia.fcw.shape
    t = qoi_times(period_s=solution.period_s)[:ni]
    li, vi, ii = np.meshgrid(np.arange(nl), np.arange(nv), np.arange(ni), indexing="ij")
    order = np.lexsort((vi.ravel(), li.ravel(), ii.ravel()))  # time, location, vessel
    cols = [t[ii.ravel()][order], names[vi.ravel()][order], locs[li.ravel()][order]]
    cols += [getattr(wia, f).ravel()[order] for f in ("fcw", "fdw", "bcw", "bdw")]
    _write_csv(directory / "wave_intensity.csv",
               ["time_in_cycle_s", "vessel_name", "location", "fcw", "fdw", "bcw", "bdw"],
               cols, ["%.10f", "%s", "%s", "%.10g", "%.10g", "%.10g", "%.10g"])

    cs = solution.cyclic_stretch_percent()
    vi, li = np.meshgrid(np.arange(nv), np.arange(nl), indexing="ij")
    _write_csv(directory / "cyclic_stretch.csv", ["vessel_name", "location", "cs_percent"],
               [names[vi.ravel()], locs[li.ravel()], cs[li.ravel(), vi.ravel()]],
               ["%s", "%s", "%.10g"])

    rows = []
    for a, tree in zip(solution.network.terminal_arteries, solution.distal()):
        rows.extend(tree.table_rows(solution.network.names[a]))
    header = ["tree", "side", "pathway", "node", "radius_cm", "mean_pressure_mmHg",
              "mean_flow_ml_s", "wss_dyn_cm2", "cs_percent"]
    _write_csv(directory / "distal.csv", header, list(zip(*rows)) if rows else [[]] * 9,
               ["%s", "%s", "%s", "%d", "%.10g", "%.10g", "%.10g", "%.10g", "%.10g"])

    ds = solution.to_xarray()
    tmp = directory / "solution.nc.tmp"
    ds.to_netcdf(tmp, engine="netcdf4")
    tmp.replace(directory / "solution.nc")
