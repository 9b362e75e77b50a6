"""The multiscale forward model: 27 proximal vessels coupled through 8 structured trees.

:func:`simulate` is the public entry point. It validates its inputs, builds the network and
the tree impulse responses, integrates cardiac periods with the two-step Lax-Wendroff scheme
(:mod:`model.kernels`) until the MPA inlet pressure is periodic, and returns a
:class:`Solution` holding the last period.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import io as _io
from . import kernels
from .boundary import ML_S_PER_L_MIN, apply_boundary, period_mean, split_boundary, validate_boundary
from .errors import (  # noqa: F401  (re-exported: model.solver.SimulationError and kin)
    CFLError,
    JunctionNewtonError,
    MatchingNewtonError,
    NonFiniteStateError,
    NoPeriodicConvergenceError,
    SimulationError,
    StepError,
    from_kernel_code,
)
from .labels import LOCATIONS  # noqa: F401  (re-exported: model.solver.LOCATIONS)
from .linear_network import periodic_state
from .network import Network
from .params import ModelParameters, validate
from .settings import Settings, resolve
from .units import DYN_PER_MMHG, PERIOD_S, SAMPLES_PER_PERIOD, SCALES, Blood, Scales

#: Block length of the partitioned history convolution (a power of two dividing 512).
CONVOLUTION_BLOCK = 256

#: Largest period-to-period decay ratio used for an extrapolation jump (factor 4).
MAX_EXTRAPOLATION_RATIO = 0.8

#: A period-to-period change d_n counts as one geometric mode, d_n = lambda d_{n-1}, when
#: the part of d_n not explained by lambda d_{n-1} is below this fraction of |d_n|.
SINGLE_MODE_RESIDUAL = 0.25


def single_mode_ratio(diff: np.ndarray, diff_prev: np.ndarray | None) -> float | None:
    """Decay ratio lambda of two consecutive period-to-period changes, if they are one mode.

    Returns ``lambda = d_n . d_{n-1} / |d_{n-1}|^2`` when 0 < lambda < 0.95 and
    ``|d_n - lambda d_{n-1}| <= SINGLE_MODE_RESIDUAL |d_n|``, else None. The first
    changes after a start or a jump still carry the fast transients (wave reflections
    that die out within a period) and fail the test; the slow mode left after them (the
    network's mean volume relaxing through the trees, lambda ~ 0.5) passes it.
    """
    if diff_prev is None:
        return None
    norm_prev = float(diff_prev @ diff_prev)
    norm = float(diff @ diff)
    if not (norm_prev > 0.0 and norm > 0.0):
        return None
    lam = float(diff @ diff_prev) / norm_prev
    resid = diff - lam * diff_prev
    if 0.0 < lam < 0.95 and float(resid @ resid) <= SINGLE_MODE_RESIDUAL**2 * norm:
        return lam
    return None


@dataclass(frozen=True)
class Solution:
    """The last (converged) cardiac period of a simulation.

    Arrays are indexed [time, location, vessel] with locations ``LOCATIONS`` (proximal =
    x = 0, the heart-side end; mid = node N//2; distal = x = L).

    Attributes
    ----------
    time_in_cycle_s : ndarray (512,)
        T/512 ... T. [s]
    pressure_mmhg : ndarray (512, 3, V)
        Transmural pressure. [mmHg]
    flow_ml_s : ndarray (512, 3, V)
        Flow, positive toward increasing x (vein flow toward the atrium is negative). [mL/s]
    area_cm2 : ndarray (512, 3, V)
        Lumen area. [cm^2]
    x_cm : ndarray (3, V)
        Node positions. [cm]
    """

    params: ModelParameters
    settings: Settings
    network: Network
    time_in_cycle_s: np.ndarray
    pressure_mmhg: np.ndarray
    flow_ml_s: np.ndarray
    area_cm2: np.ndarray
    x_cm: np.ndarray
    periods: int
    sse_history: tuple[float, ...]
    wall_time_s: float
    timings: dict = field(default_factory=dict)
    inflow_ml_s: np.ndarray | None = None
    la_pressure_mmhg: np.ndarray | None = None
    #: Boundary levels used: ``cardiac_output_l_min``, ``la_mean_pressure_mmhg`` (the means
    #: of the waveforms driving the run) and ``set`` (the inputs given, model.boundary).
    boundary: dict = field(default_factory=dict)
    #: Cardiac period of the run. [s]
    period_s: float = PERIOD_S
    #: Blood properties of the run.
    blood: Blood = field(default_factory=Blood)
    #: Each tree's pathway admittances at the records' harmonics (terminal-artery order),
    #: from the run's own tree evaluation, where ``simulate(..., keep_pathways=True)``;
    #: :func:`model.records.distal_profiles` uses them instead of evaluating the trees
    #: again. About 1 MB a tree. None otherwise.
    pathways: tuple | None = None

    @property
    def vessel_names(self) -> tuple[str, ...]:
        return self.network.names

    @property
    def blood_flow_ml_s(self) -> np.ndarray:
        """Flow positive in the direction of blood flow (veins negated, numerics Q5). [mL/s]"""
        sign = np.where(self.network.is_vein, -1.0, 1.0)
        return self.flow_ml_s * sign

    @property
    def time_s(self) -> np.ndarray:
        """Absolute simulated time of the samples. [s]"""
        return (self.periods - 1) * self.period_s + self.time_in_cycle_s

    def wall_shear_stress(self) -> np.ndarray:
        """Wall shear stress mu (gamma+2) U / r with the dynamic radius (paper eq. 31),
        (512, 3, V), positive in the direction of blood flow. [dyn/cm^2]"""
        from .qoi import wall_shear_stress

        return wall_shear_stress(self.blood_flow_ml_s, self.area_cm2, mu=self.blood.mu,
                                 gamma=self.blood.gamma)

    def cyclic_stretch_percent(self) -> np.ndarray:
        """Cyclic stretch (r_max - r_min)/r_min over the 128-point series (numerics §7.2), in
        percent, (3, V). [%]"""
        from .qoi import cyclic_stretch_percent, subsample

        return cyclic_stretch_percent(subsample(self.area_cm2, axis=0), axis=0)

    def wave_intensity(self):
        """Wave-intensity analysis of every vessel and location on the 128-point series
        (numerics §7.3). Returns a :class:`model.wave_intensity.WaveIntensity` whose series have
        shape (3, V, 127), intensities in W/m^2 (forward >= 0, backward <= 0)."""
        from .qoi import qoi_times, subsample
        from .wave_intensity import wave_intensity, wia_stiffness

        def series(x):  # (512, 3, V) -> (3, V, 128)
            return np.moveaxis(subsample(x, axis=0), 0, -1)

        K = wia_stiffness(self.params, self.network.is_vein, self.settings)
        return wave_intensity(qoi_times(period_s=self.period_s), series(self.pressure_mmhg),
                              series(self.blood_flow_ml_s), series(self.area_cm2),
                              self.network.radius, K)

    def distal(self):
        """Pressure, flow, WSS and CS along the alpha and beta pathways of all eight
        structured trees (numerics §6), driven by the distal pressures of each terminal
        artery/vein pair. Returns a list of per-tree results (terminal-artery order)."""
        from .distal import march_pathways
        from .records import own_pathways

        kept = own_pathways(self, self.params, self.settings) or {}
        out = []
        for t, a in enumerate(self.network.terminal_arteries):
            v = self.network.paired_vein[a]
            out.append(march_pathways(self.pressure_mmhg[:, 2, a], self.pressure_mmhg[:, 2, v],
                                      float(self.network.radius[a]), self.params,
                                      self.settings, blood=self.blood,
                                      period_s=self.period_s, tree=kept.get(t)))
        return out

    def to_xarray(self):
        """The solution as an ``xarray.Dataset`` with dims (time, location, vessel)."""
        import xarray as xr

        coords = {
            "time": ("time", self.time_in_cycle_s, {"units": "s",
                                                    "long_name": "time in cycle"}),
            "location": list(LOCATIONS),
            "vessel": list(self.network.names),
            "is_vein": ("vessel", self.network.is_vein),
            "x": (("location", "vessel"), self.x_cm, {"units": "cm"}),
        }
        dims = ("time", "location", "vessel")
        ds = xr.Dataset(
            {
                "pressure": (dims, self.pressure_mmhg, {"units": "mmHg"}),
                "flow": (dims, self.blood_flow_ml_s,
                         {"units": "mL/s", "long_name": "flow in the direction of blood flow"}),
                "area": (dims, self.area_cm2, {"units": "cm^2"}),
                "wss": (dims, self.wall_shear_stress(), {"units": "dyn/cm^2"}),
                "cyclic_stretch": (("location", "vessel"), self.cyclic_stretch_percent(),
                                   {"units": "%"}),
            },
            coords=coords,
            attrs={
                "periods": self.periods,
                "sse_history_mmhg2": list(self.sse_history),
                "wall_time_s": self.wall_time_s,
                **{f"param_{k}": v for k, v in self.params.as_dict().items()},
                **{f"boundary_{k}": v for k, v in self.boundary.items() if k != "set"},
                **{f"setting_{k}": (int(v) if isinstance(v, bool) else v)
                   for k, v in self.settings.as_dict().items()},
            },
        )
        return ds

    def summary(self) -> str:
        p = self.pressure_mmhg[:, 0, self.network.inflow]
        q = self.blood_flow_ml_s[:, 0, self.network.inflow]
        qv = self.blood_flow_ml_s[:, 0, self.network.la_outlets].sum(axis=1)
        return (f"MPA inlet pressure {p.max():.1f}/{p.min():.1f}/{p.mean():.1f} mmHg "
                f"(sys/dia/mean), mean MPA flow {q.mean():.2f} mL/s, mean venous return "
                f"{qv.mean():.2f} mL/s; {self.periods} periods, {self.wall_time_s:.2f} s"
                + (f"; cardiac output {self.boundary['cardiac_output_l_min']:.2f} L/min, mean "
                   f"left-atrial pressure {self.boundary['la_mean_pressure_mmhg']:.2f} mmHg"
                   if self.boundary else ""))


@dataclass
class _Model:
    """Compiled arrays of one model evaluation (internal)."""

    N: np.ndarray
    noff: np.ndarray
    hoff: np.ndarray
    A0v: np.ndarray
    A0sv: np.ndarray
    frv: np.ndarray
    thv: np.ndarray
    hv: np.ndarray
    rec_nodes: np.ndarray
    x_cm: np.ndarray

    def kernel_args(self) -> tuple:
        """``grid`` of :func:`model.kernels.run_steps`."""
        return (self.noff, self.hoff, self.N, self.A0v, self.A0sv, self.frv, self.thv)


def _compile(net: Network, point: ModelParameters, settings: Settings, k: float,
             scales: Scales = SCALES) -> _Model:
    N, h_cm = net.grid_points(settings)
    h = h_cm / scales.length
    noff = np.concatenate([[0], np.cumsum(N + 1)[:-1]]).astype(np.int64)
    hoff = np.concatenate([[0], np.cumsum(N)[:-1]]).astype(np.int64)
    r0 = net.radius / scales.length
    A0v = math.pi * r0**2
    K = np.where(net.is_vein, point.K_V, point.K_A)
    frv = 4.0 * K / (3.0 * scales.pressure)
    thv = k / h
    V = net.n_vessels
    mid = N // 2
    rec_nodes = np.empty((3 * V, 2), dtype=np.int64)
    x_cm = np.empty((3, V))
    for loc, node in enumerate((np.zeros(V, dtype=np.int64), mid, N)):
        rec_nodes[loc * V:(loc + 1) * V, 0] = noff + node
        rec_nodes[loc * V:(loc + 1) * V, 1] = np.arange(V)
        x_cm[loc] = node * h_cm
    return _Model(N.astype(np.int64), noff, hoff, A0v, np.sqrt(A0v), frv, thv, h, rec_nodes,
                  x_cm)


def steady_state(net: Network, m: _Model, y: np.ndarray | None, k: float, fric: float,
                 fr2: float, q_mean_nd: float, p_la_nd: float,
                 conductance: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Mean-flow (steady) state of the network, nondimensional.

    Each vessel is a Poiseuille-like resistance ``-fric Fr^2 L / A0^2`` (the steady
    momentum balance without convective terms), each tree its DC conductance
    ``k sum_m y11[m]`` (or ``conductance`` (T,), when given, with ``y`` unused); nodal
    analysis with the MPA inflow injected and the left-atrial
    pressure imposed. Returns (end pressures (V, 2), vessel flows (V,)) with flows positive
    toward increasing x."""
    V = net.n_vessels
    # graph nodes: 2 per vessel end, merged through the topology
    start, end, n_nodes = net.end_nodes()
    Lmat = np.zeros((n_nodes, n_nodes))
    rhs = np.zeros(n_nodes)
    length = m.N * m.hv
    R = -fric * fr2 * length / m.A0v**2

    def edge(i, j, g):
        Lmat[i, i] += g
        Lmat[j, j] += g
        Lmat[i, j] -= g
        Lmat[j, i] -= g

    for v in range(V):
        edge(start[v], end[v], 1.0 / R[v])
    if conductance is None:
        conductance = k * y[:, 0].sum(axis=-1)
    for t, a in enumerate(net.terminal_arteries):
        edge(end[a], end[net.paired_vein[a]], float(conductance[t]))
    rhs[start[net.inflow]] += q_mean_nd
    fixed = {int(start[v]) for v in net.la_outlets}
    for i in fixed:
        Lmat[i, :] = 0.0
        Lmat[i, i] = 1.0
        rhs[i] = p_la_nd
    p = np.linalg.solve(Lmat, rhs)
    ends = np.column_stack([p[start], p[end]])
    flows = (ends[:, 0] - ends[:, 1]) / R
    return ends, flows


def initial_delay_line(H2: np.ndarray, B: int, P: int) -> np.ndarray:
    """Conjugated block spectra of the history before t = 0 (see kernels.block_history).

    Slot (-q) mod P holds the block pushed at step -q B: the pressures P[-q B - i], i < B,
    of the periodic history H2 (T, 2, nt), zero-padded to 2 B and transformed."""
    nt = H2.shape[2]
    Xc = np.empty(H2.shape[:2] + (P, B + 1), dtype=np.complex128)
    i = np.arange(B)
    for q in range(P):
        block = np.zeros(H2.shape[:2] + (2 * B,))
        block[..., :B] = H2[..., (-q * B - i) % nt]
        Xc[:, :, (-q) % P] = np.conj(np.fft.rfft(block, axis=-1))
    return Xc


def tree_impulse_responses(net: Network, point: ModelParameters, settings: Settings, *,
                           blood: Blood | None = None,
                           period_s: float = PERIOD_S) -> np.ndarray:
    """Impulse responses (T, 4, N_t) of the trees at the terminal arteries (numerics §4.7).

    The venous tree's root radius is the artery's (Q20)."""
    return tree_responses(net, point, settings, blood=blood, period_s=period_s)[0]


def tree_responses(net: Network, point: ModelParameters, settings: Settings, *,
                   blood: Blood | None = None, period_s: float = PERIOD_S,
                   keep_pathways: bool = False) -> tuple[np.ndarray, tuple | None]:
    """:func:`tree_impulse_responses` and, with ``keep_pathways``, each tree's pathway
    admittances at the records' 257 harmonics from the same evaluation
    (:func:`model.structured_tree.impulse_response_and_pathways`), else None."""
    from .structured_tree import impulse_response, impulse_response_and_pathways
    from .workspace import Workspace

    blood = Blood() if blood is None else blood
    radii = [float(net.radius[a]) for a in net.terminal_arteries]
    work = Workspace()  # one scratch for the trees, one after the other
    if not keep_pathways:
        return np.stack([impulse_response(r, point, settings, blood=blood, period_s=period_s,
                                          workspace=work) for r in radii]), None
    pairs = [impulse_response_and_pathways(r, point, settings, blood=blood, period_s=period_s,
                                           workspace=work) for r in radii]
    return np.stack([y for y, _ in pairs]), tuple(paths for _, paths in pairs)


# --------------------------------------------------------------------------- a run's inputs


@dataclass(frozen=True)
class RunInputs:
    """The validated inputs of one run (what :func:`simulate` is given, resolved).

    Attributes
    ----------
    point : ModelParameters
    settings : Settings
    network : Network
    boundary : model.boundary.BoundaryInputs
        The boundary inputs as given (unset ones None).
    inflow_ml_s : ndarray (N_t + 1,)
        MPA inflow over one period, levels applied and resampled to the time step. [mL/s]
    la_pressure_mmhg : ndarray (N_t + 1,)
        Left-atrial pressure over one period, likewise. [mmHg]
    blood : Blood
    period_s : float
        Cardiac period. [s]
    scales : Scales
        The nondimensional scales of these blood properties.
    """

    point: ModelParameters
    settings: Settings
    network: Network
    boundary: Any
    inflow_ml_s: np.ndarray
    la_pressure_mmhg: np.ndarray
    blood: Blood
    period_s: float
    scales: Scales


def prepare_inputs(
    params: Mapping[str, float] | ModelParameters | None = None,
    *,
    settings: Settings | str | None = None,
    preset: str | None = None,
    inflow: str | Path | np.ndarray = "reconstructed",
    la: str | Path | np.ndarray | None = None,
    allow_outside_prior: bool = False,
    network: Network | None = None,
    cardiac_output: float | None = None,
    la_mean_pressure: float | None = None,
    blood: Blood | None = None,
    period_s: float = PERIOD_S,
) -> RunInputs:
    """Resolve and validate the inputs of a run (arguments as for :func:`simulate`).

    Raises
    ------
    ParameterError
        Invalid parameters or boundary inputs.
    ValueError
        Inconsistent arguments or waveforms.
    """
    if preset is not None and settings is not None:
        raise ValueError("give settings or preset, not both")
    settings = resolve(preset if preset is not None else settings)
    net = network if network is not None else _io.load_network(settings.network)
    boundary_values: dict[str, float | None] = {}
    if isinstance(params, Mapping):
        params, boundary_values = split_boundary(params)
    for name, value in (("cardiac_output", cardiac_output),
                        ("la_mean_pressure", la_mean_pressure)):
        if value is not None:
            boundary_values[name] = value
    point = validate(params, allow_outside_prior=allow_outside_prior,
                     min_root_radius=net.min_tree_root_radius())
    boundary = validate_boundary(boundary_values, allow_outside_prior=allow_outside_prior)
    q_in = (np.asarray(inflow, dtype=float) if isinstance(inflow, np.ndarray)
            else _io.load_inflow(inflow))
    p_la = (np.asarray(la, dtype=float) if isinstance(la, np.ndarray)
            else _io.load_la_pressure(la))
    q_in, p_la = apply_boundary(q_in, p_la, boundary)
    nt = settings.steps_per_period
    q_in, p_la = (_io.resample_period(arr, nt + 1) for arr in (q_in, p_la))
    for name, arr in (("inflow", q_in), ("left-atrial pressure", p_la)):
        if arr.shape != (nt + 1,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must hold {nt + 1} finite samples over one period, "
                             f"got shape {arr.shape}")
    blood = Blood() if blood is None else blood
    scales = SCALES if blood == SCALES.blood else Scales(blood=blood)
    if not (math.isfinite(period_s) and period_s > 0.0):
        raise ValueError(f"period_s = {period_s} must be a positive number of seconds")
    return RunInputs(point, settings, net, boundary, q_in, p_la, blood, period_s, scales)


# --------------------------------------------------------------------------- kernel inputs
# The arguments of kernels.run_steps, grouped by what they are. The kernel takes one tuple
# of arrays and scalars per group (``kernel_args()``, in the order run_steps documents).


@dataclass(frozen=True, slots=True)
class Coefficients:
    """Scalars of the scheme: step k, Fr^2, friction, momentum-flux factors, mmHg scale."""

    k: float
    fr2: float
    fric: float
    ff: float
    gf: float
    p_scale_mmhg: float

    @staticmethod
    def of(inputs: RunInputs, k: float) -> Coefficients:
        blood, scales = inputs.blood, inputs.scales
        return Coefficients(k, scales.froude2,
                            -2.0 * math.pi * (blood.gamma + 2.0) / scales.reynolds,
                            (blood.gamma + 2.0) / (blood.gamma + 1.0),
                            inputs.settings.ghost_flux_factor,
                            scales.pressure / DYN_PER_MMHG)

    def kernel_args(self) -> tuple:
        return (self.k, self.fr2, self.fric, self.ff, self.gf, self.p_scale_mmhg)


@dataclass(frozen=True, slots=True)
class Topology:
    """Index arrays of the junctions (parent, daughters), terminal pairs and LA outlets."""

    inflow: int
    jp: np.ndarray
    jd1: np.ndarray
    jd2: np.ndarray
    ta: np.ndarray
    tv: np.ndarray
    la_v: np.ndarray

    @staticmethod
    def of(net: Network) -> Topology:
        jp = net.junction_parents.astype(np.int64)
        ta = net.terminal_arteries.astype(np.int64)
        return Topology(net.inflow, jp, net.daughters[jp, 0].astype(np.int64),
                        net.daughters[jp, 1].astype(np.int64), ta,
                        net.paired_vein[ta].astype(np.int64), net.la_outlets.astype(np.int64))

    def kernel_args(self) -> tuple:
        return (self.inflow, self.jp, self.jd1, self.jd2, self.ta, self.tv, self.la_v)


@dataclass(frozen=True, slots=True)
class Forcing:
    """The boundary waveforms (nondimensional) and the switches of the boundary conditions."""

    q_nd: np.ndarray
    p_la_nd: np.ndarray
    la_consistent: bool
    la_average: bool
    char_matching: bool

    @staticmethod
    def of(inputs: RunInputs) -> Forcing:
        s, sc = inputs.settings, inputs.scales
        return Forcing(inputs.inflow_ml_s / sc.flow,
                       inputs.la_pressure_mmhg * DYN_PER_MMHG / sc.pressure,
                       s.la_area_law == "consistent", s.la_half_step == "average",
                       s.matching == "characteristic")

    def kernel_args(self) -> tuple:
        return (self.q_nd, self.p_la_nd, self.la_consistent, self.la_average,
                self.char_matching)


@dataclass(frozen=True, slots=True)
class Convolution:
    """The trees' impulse responses, partitioned for the block convolution (numerics §3.6)."""

    y: np.ndarray
    memory_from: int
    B: int
    G: np.ndarray
    bitrev: np.ndarray
    tw: np.ndarray

    @staticmethod
    def of(y: np.ndarray, settings: Settings) -> Convolution:
        y = np.ascontiguousarray(y)
        nt = settings.steps_per_period
        B = CONVOLUTION_BLOCK
        bitrev, tw = kernels.fft_tables(2 * B)
        return Convolution(y, 0 if settings.first_period_memory else nt + 1, B,
                           kernels.partition_kernels(y, B), bitrev, tw)

    def kernel_args(self) -> tuple:
        return (self.y, self.memory_from, self.B, self.G, self.bitrev, self.tw)


@dataclass(slots=True)
class State:
    """The solver's state, owned and updated in place by the kernels.

    ``A, Q`` at the nodes and their next values ``An, Qn``; predictor values at the half
    points; the distal-pressure history ``H2`` and its block spectra ``Xc``, ``Cold``; the
    ghost states of the terminal pairs and junctions (Newton's initial guesses)."""

    A: np.ndarray
    Q: np.ndarray
    An: np.ndarray
    Qn: np.ndarray
    Ah: np.ndarray
    Qh: np.ndarray
    R2h: np.ndarray
    S2h: np.ndarray
    H2: np.ndarray
    Xc: np.ndarray
    Cold: np.ndarray
    ghosts: np.ndarray
    jghost: np.ndarray

    def kernel_args(self) -> tuple:
        return (self.A, self.Q, self.An, self.Qn, self.Ah, self.Qh, self.R2h, self.S2h,
                self.H2, self.Xc, self.Cold, self.ghosts, self.jghost)

    def periodic_part(self) -> tuple[np.ndarray, ...]:
        """The arrays that carry over from period to period (extrapolated together)."""
        return (self.A, self.Q, self.H2, self.Xc, self.ghosts, self.jghost)


@dataclass(slots=True)
class Recording:
    """Where the kernels write the samples: every ``every`` steps, the nodes ``nodes``."""

    every: int
    samples: np.ndarray
    nodes: np.ndarray
    err: np.ndarray


#: Newton tolerances of the junction and matching solves (numerics §3.7).
NEWTON_TOL_JUNCTION = 1e-12
NEWTON_TOL_MATCHING = 1e-12


def advance(n0: int, nsteps: int, grid: _Model, coef: Coefficients, topo: Topology,
            forcing: Forcing, conv: Convolution, state: State, out: Recording) -> None:
    """``nsteps`` steps of :func:`model.kernels.run_steps` from global step ``n0``.

    The kernel writes the samples of its steps from slot 0 of the array it is given; a run
    that starts inside a period gets the view from that step's slot on, so that the samples
    land at their place in the period."""
    nt = out.every * out.samples.shape[0]
    samples = out.samples[(n0 % nt) // out.every:]
    kernels.run_steps(n0, nsteps, state.kernel_args(), grid.kernel_args(), coef.kernel_args(),
                      topo.kernel_args(), forcing.kernel_args(), conv.kernel_args(),
                      (NEWTON_TOL_JUNCTION, NEWTON_TOL_MATCHING),
                      (out.every, samples, out.nodes, out.err))


# --------------------------------------------------------------------------- start states


@dataclass(frozen=True)
class StartState:
    """Where the first period starts: the areas and flows at the nodes, the distal-pressure
    history over the period before, and a note for the timings (``initial_state``).

    ``kind`` is 'rest' (A = A0, Q = 10 mL/s, the reference's), 'steady' (the mean-flow
    solution, :func:`steady_state`) or 'periodic' (the network linearised about the steady
    state, :func:`model.linear_network.periodic_state`; the steady state where the linear
    solution has near-zero areas)."""

    kind: str

    def __call__(self, sim: Simulation) -> tuple[np.ndarray, np.ndarray, np.ndarray, str, bool]:
        """(A, Q, H2, note, linear) for a simulation (nondimensional)."""
        inp, m, net, nt = sim.inputs, sim.grid, sim.inputs.network, sim.steps_per_period
        sc, coef = inp.scales, sim.coef
        n_nodes = int((m.N + 1).sum())
        A = np.repeat(m.A0v, m.N + 1).copy()
        Q = np.full(n_nodes, 1.0)  # numerics §2.1: Q = 10 mL/s everywhere at t = 0
        H2 = np.zeros((net.terminal_arteries.size, 2, nt))  # P(A0) = 0 at rest
        note, linear = self.kind, False
        if self.kind == "rest":
            return A, Q, H2, note, linear
        q_in, p_la = inp.inflow_ml_s, inp.la_pressure_mmhg
        ends, flows = steady_state(
            net, m, sim.y, coef.k, coef.fric, coef.fr2, float(np.mean(q_in[1:])) / sc.flow,
            float(np.mean(p_la[1:])) * DYN_PER_MMHG / sc.pressure)
        P = np.concatenate([np.linspace(ends[v, 0], ends[v, 1], m.N[v] + 1)
                            for v in range(net.n_vessels)])
        Q = np.repeat(flows, m.N + 1)
        H2[:, 0, :] = ends[net.terminal_arteries, 1][:, None]
        H2[:, 1, :] = ends[net.paired_vein[net.terminal_arteries], 1][:, None]
        if self.kind == "periodic":
            lin = periodic_state(
                net, m.noff, m.N, m.hv, m.A0v, m.frv, sim.y, coef.k, coef.fric, coef.fr2,
                q_in[:nt] / sc.flow, p_la[:nt] * DYN_PER_MMHG / sc.pressure, ends, flows)
            fr_nodes = np.repeat(m.frv, m.N + 1)
            if np.all(1.0 + lin.pressure / fr_nodes > 0.1):
                P, Q, H2 = lin.pressure, lin.flow, lin.terminal_history
                linear = True
            else:
                note = "steady: the linearised periodic state has near-zero areas"
        A = np.repeat(m.A0v, m.N + 1) * (1.0 + P / np.repeat(m.frv, m.N + 1)) ** 2
        return A, Q, H2, note, linear


#: A callable ``recorder(period, samples)`` that :meth:`Simulation.run` calls after every
#: period with the period's number (1 = the first) and its samples (512, 3 V, 3): pressure
#: [mmHg], flow and area (nondimensional) at the recorded nodes (a view: copy to keep it).
Recorder = Callable[[int, np.ndarray], None]


class PressureHistory:
    """A :data:`Recorder` that keeps the inlet pressure of one vessel (default the MPA, the
    network's inflow vessel 0) in every period run. [mmHg]"""

    def __init__(self, vessel: int = 0) -> None:
        self.vessel = vessel
        self.periods: list[int] = []
        self.pressure_mmhg: list[np.ndarray] = []

    def __call__(self, period: int, samples: np.ndarray) -> None:
        self.periods.append(period)
        self.pressure_mmhg.append(samples[:, self.vessel, 0].copy())


# --------------------------------------------------------------------------- the simulation


class Simulation:
    """One model evaluation that the caller holds: network, trees, settings and state.

    Built from the same arguments as :func:`simulate` (plus ``start``), it validates them,
    computes the trees' impulse responses and compiles the grid; the state is then set by the
    start-state strategy. :meth:`step` advances it, :meth:`run` iterates periods to a
    periodic state and returns the :class:`Solution`, calling an optional recorder after
    every period.

    Parameters
    ----------
    params, settings, preset, inflow, la, allow_outside_prior, network, impulse_responses,
    cardiac_output, la_mean_pressure, blood, period_s
        As for :func:`simulate`.
    start : StartState or str, optional
        Start-state strategy ('rest', 'steady', 'periodic'; default
        ``settings.initial_state``).

    Examples
    --------
    >>> sim = Simulation(preset="reference")  # doctest: +SKIP
    >>> sim.step(sim.steps_per_period)        # one period  # doctest: +SKIP
    >>> solution = sim.run()                  # to the periodic state  # doctest: +SKIP
    """

    def __init__(self, params: Mapping[str, float] | ModelParameters | None = None, *,
                 impulse_responses: np.ndarray | None = None,
                 start: StartState | str | None = None, keep_pathways: bool = False,
                 **kwargs) -> None:
        self._t_start = time.perf_counter()
        self.inputs = inp = prepare_inputs(params, **kwargs)
        net, settings = inp.network, inp.settings
        nt = self.steps_per_period
        self.timings: dict = {}  # seconds, and the periods, extrapolations and initial state
        t0 = time.perf_counter()
        #: The trees' pathway admittances (:func:`tree_responses`), kept for the distal
        #: records when asked for.
        self.pathways: tuple | None = None
        if impulse_responses is None:
            y, self.pathways = tree_responses(net, inp.point, settings, blood=inp.blood,
                                              period_s=inp.period_s,
                                              keep_pathways=keep_pathways)
        else:
            y = np.asarray(impulse_responses, dtype=float)
            if y.shape != (net.terminal_arteries.size, 4, nt):
                raise ValueError(f"impulse_responses must have shape "
                                 f"{(net.terminal_arteries.size, 4, nt)}, got {y.shape}")
        self.timings["trees_s"] = time.perf_counter() - t0
        self.y = y
        k = inp.scales.period_nd(inp.period_s) / nt
        self.grid = _compile(net, inp.point, settings, k, inp.scales)
        self.coef = Coefficients.of(inp, k)
        self.topology = Topology.of(net)
        self.forcing = Forcing.of(inp)
        self.recording = Recording(nt // SAMPLES_PER_PERIOD,
                                   np.zeros((SAMPLES_PER_PERIOD, self.grid.rec_nodes.shape[0], 3)),
                                   self.grid.rec_nodes, np.zeros(3, dtype=np.int64))
        self.convolution: Convolution | None = None
        self.start = StartState(settings.initial_state) if start is None else (
            StartState(start) if isinstance(start, str) else start)
        self.reset()

    @property
    def steps_per_period(self) -> int:
        return self.inputs.settings.steps_per_period

    def reset(self, start: StartState | None = None) -> None:
        """Set the state from the start-state strategy; the step counter to 0."""
        if start is not None:
            self.start = start
        t0 = time.perf_counter()
        A, Q, H2, note, self.linear_start = self.start(self)
        self.timings["initial_state"] = note
        self.timings["initial_state_s"] = time.perf_counter() - t0
        m, topo, T = self.grid, self.topology, self.topology.ta.size
        n_half = int(m.N.sum())
        if self.convolution is None:
            self.convolution = Convolution.of(self.y, self.inputs.settings)
        conv = self.convolution
        # ghost (or boundary) A, Q of artery and vein at the terminal pairs, then the step
        # before's
        ta, tv = topo.ta, topo.tv
        ghosts = np.empty((T, 8))
        ghosts[:, 0] = A[m.noff[ta] + m.N[ta]]
        ghosts[:, 1] = Q[m.noff[ta] + m.N[ta]]
        ghosts[:, 2] = A[m.noff[tv] + m.N[tv]]
        ghosts[:, 3] = Q[m.noff[tv] + m.N[tv]]
        ghosts[:, 4:] = ghosts[:, :4]
        # junction ghosts: current, then those of the two steps before
        jghost = np.empty((topo.jp.size, 18))
        for j, (p_, d1_, d2_) in enumerate(zip(topo.jp, topo.jd1, topo.jd2)):
            for c, node in enumerate((m.noff[p_] + m.N[p_], m.noff[d1_], m.noff[d2_])):
                jghost[j, 2 * c] = Q[node]
                jghost[j, 2 * c + 1] = A[node]
        jghost[:, 6:12] = jghost[:, 12:] = jghost[:, :6]
        self.state = State(A, Q, A.copy(), Q.copy(), *(np.zeros(n_half) for _ in range(4)),
                           H2, initial_delay_line(H2, conv.B, conv.G.shape[2]),
                           np.zeros((T, 2, conv.B + 1)), ghosts, jghost)
        self.recording.err[:] = 0
        self.n = 0
        self.period_times: list[float] = []

    def step(self, nsteps: int) -> None:
        """Advance ``nsteps`` time steps (a multiple of the convolution block, 256).

        Raises
        ------
        StepError
            A CFL violation, a Newton failure or a non-finite state, with the vessel, time,
            period and step (the state is then invalid: :meth:`reset` it).
        """
        if nsteps % CONVOLUTION_BLOCK or self.n % CONVOLUTION_BLOCK:
            raise ValueError(f"steps must come in blocks of {CONVOLUTION_BLOCK}")
        err, nt = self.recording.err, self.steps_per_period
        while nsteps > 0:  # one kernel call per period (the samples are one period's)
            chunk = min(nsteps, nt - self.n % nt)
            advance(self.n, chunk, self.grid, self.coef, self.topology, self.forcing,
                    self.convolution, self.state, self.recording)
            if err[0] != kernels.ERR_NONE:
                raise self._failure()
            self.n += chunk
            nsteps -= chunk

    def _failure(self) -> StepError:
        err, nt = self.recording.err, self.steps_per_period
        t_fail = err[2] * self.coef.k * self.inputs.scales.time
        vessel = self.inputs.network.names[int(err[1])]
        period, step = int(err[2] // nt + 1), int(err[2])
        return from_kernel_code(
            int(err[0]),
            f"{kernels.ERROR_CAUSES[int(err[0])]} in vessel {vessel} at "
            f"t = {t_fail:.5f} s (period {period}, step {step}); "
            f"parameters {self.inputs.point.as_dict()}",
            vessel=vessel, time_s=float(t_fail), period=period, step=step)

    def run_period(self, period: int) -> np.ndarray:
        """Integrate period ``period`` (0 = the first) from its start; returns the MPA inlet
        pressure samples (512,). [mmHg]"""
        self.n = period * self.steps_per_period
        tp = time.perf_counter()
        try:
            self.step(self.steps_per_period)
        finally:
            self.period_times.append(time.perf_counter() - tp)
        return self.recording.samples[:, self.topology.inflow, 0].copy()

    def run(self, recorder: Recorder | None = None) -> Solution:
        """Iterate periods until the MPA inlet pressure is periodic; the last period.

        If the first period fails from the linearised start, the run starts again from the
        steady state (the trees are kept) and says so in ``timings['initial_state']``.

        Raises
        ------
        StepError
            A step failed.
        NoPeriodicConvergenceError
            ``settings.max_periods`` periods without convergence.
        """
        try:
            return self._iterate(recorder)
        except StepError as exc:
            if not (self.linear_start and self.n < self.steps_per_period):
                raise
            # the linear start may be far off in extreme corners: start again from the
            # steady state, and say so
            self.inputs = dataclasses.replace(
                self.inputs, settings=self.inputs.settings.replace(initial_state="steady"))
            self.reset(StartState("steady"))
            sol = self._iterate(recorder)
            sol.timings["initial_state"] = f"steady: the linearised periodic start failed ({exc})"
            return sol

    def _iterate(self, recorder: Recorder | None) -> Solution:
        settings = self.inputs.settings
        state, err, t0 = self.state.periodic_part(), self.recording.err, time.perf_counter()
        sse: list[float] = []
        extrapolations = 0

        def period(n: int) -> np.ndarray:
            p = self.run_period(n)
            if recorder is not None:
                recorder(n + 1, self.recording.samples)
            return p

        prev = period(0)
        periods = 1
        snap_prev = [a.copy() for a in state] if settings.period_extrapolation else None
        diff_prev: np.ndarray | None = None
        # after a jump the next period is a settling period: nothing to compare it with
        settling = False
        pre_jump: list[np.ndarray] | None = None  # the state before a jump, and its period's
        pre_jump_pressure = prev  # MPA pressure, to return to if the jump is not viable
        while True:
            if periods >= settings.max_periods:
                raise self._no_convergence(periods, sse)
            try:
                cur = period(periods)
            except StepError:
                if not settling or pre_jump is None:
                    raise
                # the extrapolated state was not viable: go back and stop extrapolating
                for arr, old in zip(state, pre_jump):
                    arr[...] = old
                err[:] = 0
                prev = pre_jump_pressure
                snap_prev = None
                settling = False
                pre_jump = None
                continue
            periods += 1
            # after a jump, the period is compared with the extrapolated limit cycle
            diff = cur - prev
            sse.append(float(diff @ diff))
            prev = cur
            if sse[-1] < settings.convergence_tol_mmhg2:
                break
            if settling:  # the jump missed: start a new pair of period-to-period changes
                settling = False
                snap_prev = [a.copy() for a in state]
                diff_prev = None
                continue
            if snap_prev is None:
                continue
            snap = [a.copy() for a in state]
            lam = single_mode_ratio(diff, diff_prev)
            if lam is not None:
                lam = min(lam, MAX_EXTRAPOLATION_RATIO)
                factor = lam / (1.0 - lam)
                for arr, new, old in zip(state, snap, snap_prev):
                    arr[...] = new + factor * (new - old)
                if np.all(self.state.A > 0.0):
                    extrapolations += 1
                    pre_jump, pre_jump_pressure = snap, cur
                    settling = True
                    prev = cur + factor * diff  # MPA pressure of the extrapolated limit cycle
                    continue
                for arr, new in zip(state, snap):  # refuse a jump to negative areas
                    arr[...] = new
            snap_prev = snap
            diff_prev = diff
        if settings.output_extra_period:
            period(periods)
            periods += 1
        self.timings["extrapolations"] = extrapolations
        self.timings["period_times_s"] = self.period_times
        self.timings["time_stepping_s"] = time.perf_counter() - t0
        return self.solution(periods, sse)

    def _no_convergence(self, periods: int, sse: list[float]) -> NoPeriodicConvergenceError:
        settings, period_s = self.inputs.settings, self.inputs.period_s
        return NoPeriodicConvergenceError(
            f"no periodic convergence of the MPA inlet pressure after {periods} periods "
            f"(t = {periods * period_s:.2f} s): sum of squared changes per period "
            f"{', '.join(f'{s:.3g}' for s in sse)} mmHg^2, tolerance "
            f"{settings.convergence_tol_mmhg2} mmHg^2",
            vessel=self.inputs.network.names[self.topology.inflow],
            time_s=periods * period_s, period=periods, step=periods * self.steps_per_period,
            sse_history=tuple(sse))

    def solution(self, periods: int, sse: Sequence[float]) -> Solution:
        """The :class:`Solution` of the samples recorded last (the last period run)."""
        inp = self.inputs
        t0 = time.perf_counter()
        V, scales = inp.network.n_vessels, inp.scales
        out = self.recording.samples.reshape(SAMPLES_PER_PERIOD, 3, V, 3)
        pressure = out[..., 0].copy()
        flow = out[..., 1] * scales.flow
        area = out[..., 2] * scales.length**2
        t_cycle = np.arange(1, SAMPLES_PER_PERIOD + 1) * inp.period_s / SAMPLES_PER_PERIOD
        self.timings["output_s"] = time.perf_counter() - t0
        given = {k: v for k, v in inp.boundary.as_dict().items() if v is not None}
        boundary_used = {
            "cardiac_output_l_min": period_mean(inp.inflow_ml_s) / ML_S_PER_L_MIN,
            "la_mean_pressure_mmhg": period_mean(inp.la_pressure_mmhg),
            "set": given,
        }
        return Solution(inp.point, inp.settings, inp.network, t_cycle, pressure, flow, area,
                        self.grid.x_cm, periods, tuple(sse),
                        time.perf_counter() - self._t_start, self.timings, inp.inflow_ml_s,
                        inp.la_pressure_mmhg, boundary_used, inp.period_s, inp.blood,
                        self.pathways)


def simulate(
    params: Mapping[str, float] | ModelParameters | None = None,
    *,
    settings: Settings | str | None = None,
    preset: str | None = None,
    inflow: str | Path | np.ndarray = "reconstructed",
    la: str | Path | np.ndarray | None = None,
    allow_outside_prior: bool = False,
    network: Network | None = None,
    impulse_responses: np.ndarray | None = None,
    cardiac_output: float | None = None,
    la_mean_pressure: float | None = None,
    blood: Blood | None = None,
    period_s: float = PERIOD_S,
    keep_pathways: bool = False,
) -> Solution:
    """Run the multiscale model to a periodic state and return its last period.

    Parameters
    ----------
    params : mapping or ModelParameters, optional
        The eight parameters (missing ones nominal), see :data:`model.params.PARAMETERS`.
    settings, preset : Settings or str, optional
        Numerical settings, or a preset name ('corrected' default, 'reference').
    inflow : {'reconstructed', 'generic'}, path or ndarray (8193,)
        MPA inflow over one period. [mL/s]
    la : path or ndarray (8193,), optional
        Left-atrial pressure over one period (default: shipped waveform). [mmHg]
    allow_outside_prior : bool
        Accept parameters outside the Table-2 prior.
    network : Network, optional
        Vessel table (default: the one named by the settings).
    impulse_responses : ndarray (T, 4, N_t), optional
        Nondimensional terminal impulse responses (y11, y12, y21, y22) replacing the
        structured trees, e.g. a pure resistance for verification problems.
    cardiac_output : float, optional
        Scales the inflow waveform to this mean, its shape kept (:mod:`model.boundary`;
        default: the waveform as loaded, 6.86 L/min for the shipped one). [L/min] Also
        accepted as a key of ``params``.
    la_mean_pressure : float, optional
        Shifts the left-atrial waveform to this mean, its pulsatile part kept (default: as
        loaded, 5.9 mmHg for the shipped one). [mmHg] Also accepted as a key of ``params``.
    blood : Blood, optional
        Density, viscosity and velocity-profile exponent (default :class:`Blood()
        <model.units.Blood>`), in the trees and the 1D equations alike.
    period_s : float
        Cardiac period: the waveforms cover one period of this length (default 0.85 s, the
        reference's, numerics Q29). [s]
    keep_pathways : bool
        Keep the trees' pathway admittances in ``Solution.pathways`` (about 8 MB), from
        the run's own tree evaluation, so that its distal records need no second one
        (the ensembles do this).

    Returns
    -------
    Solution

    Raises
    ------
    ParameterError
        Invalid parameters (before any work).
    SimulationError
        CFL violation, Newton failure, non-finite state or no periodic convergence.
    """
    return Simulation(params, settings=settings, preset=preset, inflow=inflow, la=la,
                      allow_outside_prior=allow_outside_prior, network=network,
                      impulse_responses=impulse_responses, cardiac_output=cardiac_output,
                      la_mean_pressure=la_mean_pressure, blood=blood,
                      period_s=period_s, keep_pathways=keep_pathways).run()
