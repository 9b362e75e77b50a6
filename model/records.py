"""What one model evaluation keeps for the surrogate and the dashboard: the sample record.

A *record* is a flat mapping ``name -> float32 array`` with the fixed layout
:data:`RECORD_LAYOUT`, built from a converged :class:`model.solver.Solution` by
:func:`sample_record`. It is what an ensemble stores per sample (``model.uq.ensemble``) and
what the PCE layer is fitted to. This module is physics post-processing only: it does no I/O.

Layout (one place: :data:`RECORD_LAYOUT`; dims name the axes of each array)

==================  ===================================  =====================  ==========
name                dims                                 shape                  unit
==================  ===================================  =====================  ==========
pressure            vessel, location, time               (27, 3, 128)           mmHg
flow                vessel, location, time               (27, 3, 128)           mL/s
wss                 vessel, location, time               (27, 3, 128)           dyn/cm^2
cs                  vessel, location                     (27, 3)                %
fcw, fdw            vessel, location, interval           (27, 3, 127)           W/m^2
bcw, bdw            vessel, location, interval           (27, 3, 127)           W/m^2
distal_pressure     tree, side, pathway, point           (8, 2, 2, 50)          mmHg
distal_flow         tree, side, pathway, point           (8, 2, 2, 50)          mL/s
distal_wss          tree, side, pathway, point           (8, 2, 2, 50)          dyn/cm^2
distal_cs           tree, side, pathway, point           (8, 2, 2, 50)          %
==================  ===================================  =====================  ==========

* ``vessel`` is the network's index order (``Network.names``), ``location`` is
  :data:`model.labels.LOCATIONS` (proximal x = 0, mid node N//2, distal x = L): all three are
  kept, so the surrogate can choose (numerics §5.3).
* ``time`` is every 4th of the 512 output samples (numerics §7.1), labelled
  :func:`model.qoi.qoi_times`; ``interval`` is the 127 intervals between them (numerics §7.3).
* ``flow`` is in the direction of blood flow (veins negated, numerics Q5); ``wss`` is
  :func:`model.qoi.wall_shear_stress` of that flow (so venous WSS is positive towards the
  heart); ``cs`` is :func:`model.qoi.cyclic_stretch_percent` over the 128 points (the paper's
  percent, not the reference macro script's fraction, Q21).
* The wave intensities use :func:`model.wave_intensity.wave_intensity` with the network radius
  as reference radius and the stiffness of :func:`model.wave_intensity.wia_stiffness`
  (``settings.wia_vein_K`` picks K_ST or K_V for the veins, Q22). FCW, FDW >= 0 and
  BCW, BDW <= 0.
* ``tree`` is the terminal-artery order ``Network.terminal_arteries``; ``side`` is
  (arterial, venous); ``pathway`` is (alpha, beta); ``point`` is the normalised node index
  ``xi = linspace(0, 1, 50)``. Venous profiles run from the smallest vein (point 0) to the tree
  root (point 49), as in numerics §6.5. Time means are per node, ``distal_cs`` is numerics §6.4's
  percent and ``distal_wss`` the mean Poiseuille WSS.

Everything is float32 (7 significant digits, far below the model's discretisation error and
the PCE's validation error); :data:`RECORD_BYTES` gives the size of one record's arrays.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .labels import LOCATIONS
from .params import ModelParameters, validate
from .qoi import (
    QOI_SUBSAMPLE_STEP,
    QOI_TIME_POINTS,
    cyclic_stretch_percent,
    qoi_times,
    subsample,
    wall_shear_stress,
)
from .settings import Settings, resolve
from .units import PERIOD_S, Blood
from .wave_intensity import wave_classes, wia_stiffness

__all__ = [
    "DISTAL_FIELDS",
    "DISTAL_PATHWAYS",
    "DISTAL_POINTS",
    "DISTAL_SIDES",
    "FieldLayout",
    "RECORD_BYTES",
    "RECORD_DTYPE",
    "RECORD_LAYOUT",
    "check_record",
    "distal_profiles",
    "record_coords",
    "sample_record",
]


class FieldLayout(NamedTuple):
    """Axes, shape and unit of one record array."""

    dims: tuple[str, ...]
    shape: tuple[int, ...]
    unit: str


#: dtype of every record array.
RECORD_DTYPE = np.dtype(np.float32)

#: Vessels, locations and trees of the 27-vessel networks (both presets).
N_VESSELS, N_LOCATIONS, N_TREES = 27, 3, 8

#: Points of the distal profiles (numerics §6.5) and their side/pathway labels.
DISTAL_POINTS = 50
DISTAL_SIDES = ("arterial", "venous")
DISTAL_PATHWAYS = ("alpha", "beta")

_SERIES = ("vessel", "location", "time")
_INTERVALS = ("vessel", "location", "interval")
_PROFILE = ("tree", "side", "pathway", "point")
_N_SERIES = (N_VESSELS, N_LOCATIONS, QOI_TIME_POINTS)
_N_INTERVALS = (N_VESSELS, N_LOCATIONS, QOI_TIME_POINTS - 1)
_N_PROFILE = (N_TREES, len(DISTAL_SIDES), len(DISTAL_PATHWAYS), DISTAL_POINTS)

#: The record layout: name -> (dims, shape, unit). See the module docstring.
RECORD_LAYOUT: dict[str, FieldLayout] = {
    "pressure": FieldLayout(_SERIES, _N_SERIES, "mmHg"),
    "flow": FieldLayout(_SERIES, _N_SERIES, "mL/s"),
    "wss": FieldLayout(_SERIES, _N_SERIES, "dyn/cm^2"),
    "cs": FieldLayout(("vessel", "location"), (N_VESSELS, N_LOCATIONS), "%"),
    "fcw": FieldLayout(_INTERVALS, _N_INTERVALS, "W/m^2"),
    "fdw": FieldLayout(_INTERVALS, _N_INTERVALS, "W/m^2"),
    "bcw": FieldLayout(_INTERVALS, _N_INTERVALS, "W/m^2"),
    "bdw": FieldLayout(_INTERVALS, _N_INTERVALS, "W/m^2"),
    "distal_pressure": FieldLayout(_PROFILE, _N_PROFILE, "mmHg"),
    "distal_flow": FieldLayout(_PROFILE, _N_PROFILE, "mL/s"),
    "distal_wss": FieldLayout(_PROFILE, _N_PROFILE, "dyn/cm^2"),
    "distal_cs": FieldLayout(_PROFILE, _N_PROFILE, "%"),
}

#: The distal-profile names of the layout (filled by :func:`distal_profiles`).
DISTAL_FIELDS: tuple[str, ...] = tuple(k for k in RECORD_LAYOUT if k.startswith("distal_"))

#: Bytes of the arrays of one record (file headers add about 2 kB): 314,932.
RECORD_BYTES: int = sum(math.prod(f.shape) for f in RECORD_LAYOUT.values()) * RECORD_DTYPE.itemsize


def record_coords(network) -> dict[str, NDArray]:
    """Coordinate labels of the record axes (for plots and xarray).

    Parameters
    ----------
    network : Network
        The network the records were computed on.

    Returns
    -------
    dict
        ``vessel`` (names), ``location``, ``time`` [s] (:func:`model.qoi.qoi_times`),
        ``interval`` (left-end times [s]), ``tree`` (terminal-artery names), ``side``,
        ``pathway``, ``point`` (normalised node index xi).
    """

    t = qoi_times()
    return {
        "vessel": np.array(network.names),
        "location": np.array(LOCATIONS),
        "time": t,
        "interval": t[:-1],
        "tree": np.array([network.names[i] for i in network.terminal_arteries]),
        "side": np.array(DISTAL_SIDES),
        "pathway": np.array(DISTAL_PATHWAYS),
        "point": np.linspace(0.0, 1.0, DISTAL_POINTS),
    }


def _point(params, solution) -> ModelParameters:
    if params is None:
        return solution.params
    if isinstance(params, ModelParameters):
        return params
    return validate(params, allow_outside_prior=True)


def sample_record(
    solution,
    params: ModelParameters | Mapping[str, float] | None = None,
    settings: Settings | str | None = None,
    *,
    include_distal: bool = True,
    blood: Blood | None = None,
) -> dict[str, NDArray[np.float32]]:
    """The per-sample record of a converged solution (layout :data:`RECORD_LAYOUT`).

    Parameters
    ----------
    solution : Solution
        Output of :func:`model.solver.simulate`: arrays (512 time, 3 location, 27 vessel).
    params : ModelParameters or mapping, optional
        The parameters of the run (default ``solution.params``); K_A, K_ST and K_V set the
        wave speeds of the wave-intensity analysis.
    settings : Settings or preset name, optional
        Default ``solution.settings``; ``wia_vein_K`` (Q22) and, for the distal profiles,
        ``micro_tree_K`` (Q19) are read.
    include_distal : bool
        Add the ``distal_*`` profiles (:func:`distal_profiles`). False leaves them out (e.g.
        for timing the proximal part alone).
    blood : Blood, optional
        Density, viscosity and velocity-profile exponent (default the solution's,
        ``solution.blood``).

    Returns
    -------
    dict of str to ndarray (float32)
        One array per :data:`RECORD_LAYOUT` entry (less ``distal_*`` if not included).

    Raises
    ------
    ValueError
        If the solution does not have the 512 x 3 x 27 layout.
    NotImplementedError
        If ``include_distal`` and :mod:`model.distal` is not available.

    Examples
    --------
    >>> RECORD_LAYOUT["wss"]
    FieldLayout(dims=('vessel', 'location', 'time'), shape=(27, 3, 128), unit='dyn/cm^2')
    """
    point = _point(params, solution)
    if blood is None:
        blood = getattr(solution, "blood", None) or Blood()
    settings = resolve(solution.settings if settings is None else settings)
    net = solution.network
    expected = (QOI_SUBSAMPLE_STEP * QOI_TIME_POINTS, N_LOCATIONS, N_VESSELS)
    if solution.pressure_mmhg.shape != expected:
        raise ValueError(f"solution arrays have shape {solution.pressure_mmhg.shape}; "
                         f"records need {expected} (time, location, vessel)")

    def series(x: np.ndarray) -> NDArray[np.float64]:
        # (512, location, vessel) -> (vessel, location, 128): every 4th sample (numerics §7.1).
        return subsample(np.transpose(x, (2, 1, 0)), QOI_SUBSAMPLE_STEP, axis=-1)

    record = proximal_fields(series(solution.pressure_mmhg), series(solution.blood_flow_ml_s),
                             series(solution.area_cm2), point, net, settings, blood,
                             solution.period_s)
    if include_distal:
        record.update(distal_profiles(solution, point, settings))
    out = {k: np.ascontiguousarray(v, dtype=RECORD_DTYPE) for k, v in record.items()}
    check_record(out, require_distal=include_distal)
    return out


def proximal_fields(p: np.ndarray, q: np.ndarray, A: np.ndarray, point: ModelParameters,
                    net, settings: Settings, blood: Blood, period_s: float
                    ) -> dict[str, NDArray[np.float64]]:
    """The proximal entries of a record (pressure, flow, WSS, CS and the four wave
    intensities) from the 128-point series (vessel, location, time) of pressure [mmHg],
    flow [mL/s] and area [cm^2]."""
    K = wia_stiffness(point, net.is_vein, settings)
    # wave_intensity's four classes (the same bits), without its other fields
    fcw, fdw, bcw, bdw = wave_classes(qoi_times(period_s=period_s), p, q, A,
                                      net.radius[:, np.newaxis], K[:, np.newaxis],
                                      rho=blood.rho)
    return {
        "pressure": p,
        "flow": q,
        "wss": wall_shear_stress(q, A, mu=blood.mu, gamma=blood.gamma),
        "cs": cyclic_stretch_percent(A, axis=-1),
        "fcw": fcw,
        "fdw": fdw,
        "bcw": bcw,
        "bdw": bdw,
    }


def distal_profiles(
    solution, params: ModelParameters, settings: Settings
) -> dict[str, NDArray[np.float64]]:
    """The 50-point distal profiles of the eight structured trees (numerics §6, §6.5).

    Each tree is driven by one period of the distal (x = L) pressures of its terminal artery
    and of the paired vein (numerics §5.3, §6.1) and marched down its alpha and beta pathways by
    :func:`model.distal.march_pathways`; :meth:`model.distal.Pathway.profile` gives the
    50-point profiles (venous ones reversed, point 0 = smallest vein).

    Parameters
    ----------
    solution : Solution
        Converged solution (512 samples per period).
    params : ModelParameters
        Tree parameters (alpha, beta, lrr_A, lrr_V, r_min and K_ST or K_V).
    settings : Settings
        ``micro_tree_K`` (Q19), the tree frequencies and laws.

    Returns
    -------
    dict
        ``distal_pressure`` [mmHg], ``distal_flow`` [mL/s], ``distal_wss`` [dyn/cm^2] and
        ``distal_cs`` [%], each ``(tree 8, side 2, pathway 2, point 50)``.

    Raises
    ------
    NotImplementedError
        If :mod:`model.distal` is not available.
    """
    distal = LOCATIONS.index("distal")
    return pathway_profiles(solution.network, solution.pressure_mmhg[:, distal], params,
                            settings, blood=solution.blood, period_s=solution.period_s,
                            trees=own_pathways(solution, params, settings))


def own_pathways(solution, params: ModelParameters, settings: Settings):
    """The solution's kept pathway admittances (``Solution.pathways``, tree -> admittances)
    where they are what the march would evaluate: the same point and tree settings, the
    network's tree stiffness (K_ST, Q19) and the records' harmonics. Else None."""
    kept = getattr(solution, "pathways", None)
    if kept is None:
        return None
    from .distal import micro_stiffness
    from .structured_tree import tree_settings

    if (params != solution.params or micro_stiffness(params, settings) != float(params.K_ST)
            or tree_settings(settings) != tree_settings(solution.settings)
            or any(t.omega.size != solution.pressure_mmhg.shape[0] // 2 + 1 for t in kept)):
        return None
    return dict(enumerate(kept))


def pathway_profiles(net, p_distal_mmhg: np.ndarray, params: ModelParameters,
                     settings: Settings, *, blood: Blood | None = None,
                     period_s: float = PERIOD_S, trees=None,
                     workspace=None) -> dict[str, NDArray[np.float64]]:
    """The distal profiles (as :func:`distal_profiles`) from one period of the distal
    (x = L) pressures of every vessel, ``p_distal_mmhg`` (N, V), N even. ``trees``: tree
    index (terminal-artery order) -> its pathway admittances at the N/2 + 1 harmonics,
    already evaluated (:func:`model.distal.march_pathways`); only those trees are marched
    then, the others' profiles are NaN. ``workspace``: scratch for the march
    (:func:`model.distal.march_profiles`). [mmHg]"""
    try:
        from .distal import PROFILE_QUANTITIES, march_profiles
    except ImportError:
        raise NotImplementedError(
            "model.distal is not available: the distal profiles of the record cannot be "
            "computed (use include_distal=False / --no-distal for proximal-only records)"
        ) from None

    blood = Blood() if blood is None else blood
    out = {name: np.full(RECORD_LAYOUT[name].shape, np.nan) for name in DISTAL_FIELDS}
    chosen = [t for t in range(net.terminal_arteries.size) if trees is None or t in trees]
    if not chosen:
        return out
    pairs = [(int(a), int(net.paired_vein[a]), float(net.radius[a]))
             for a in net.terminal_arteries[chosen]]
    prof = march_profiles(p_distal_mmhg, pairs, params, settings, blood=blood,
                          period_s=period_s, n_points=DISTAL_POINTS,
                          trees=None if trees is None else [trees[t] for t in chosen],
                          workspace=workspace)
    # (tree, pathway, side, quantity, point) -> field[tree, side, pathway, point]
    for q, name in enumerate(PROFILE_QUANTITIES):
        out[f"distal_{name}"][chosen] = prof[:, :, :, q].transpose(0, 2, 1, 3)
    return out


def check_record(record: Mapping[str, np.ndarray], *, require_distal: bool = True) -> None:
    """Check a record against :data:`RECORD_LAYOUT`.

    Parameters
    ----------
    record : mapping of str to ndarray
    require_distal : bool
        Whether the ``distal_*`` entries must be present.

    Raises
    ------
    ValueError
        Naming a missing, unknown or mis-shaped entry.
    """
    needed = [k for k in RECORD_LAYOUT if require_distal or k not in DISTAL_FIELDS]
    missing = [k for k in needed if k not in record]
    unknown = [k for k in record if k not in RECORD_LAYOUT]
    if missing or unknown:
        raise ValueError(f"record entries missing: {missing}; unknown: {unknown}")
    for name, value in record.items():
        shape = RECORD_LAYOUT[name].shape
        if np.shape(value) != shape:
            raise ValueError(f"record entry {name!r} has shape {np.shape(value)}, "
                             f"expected {shape} {RECORD_LAYOUT[name].dims}")
