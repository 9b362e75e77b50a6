"""The multiscale forward model: 27 proximal vessels coupled through 8 structured trees.

:func:`simulate` is the public entry point. It validates its inputs, builds the network and
the tree impulse responses, integrates cardiac periods with the two-step Lax-Wendroff scheme
(:mod:`model.kernels`) until the MPA inlet pressure is periodic, and returns a
:class:`Solution` holding the last period.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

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
        return wave_intensity(qoi_times(), series(self.pressure_mmhg),
                              series(self.blood_flow_ml_s), series(self.area_cm2),
                              self.network.radius, K)

    def distal(self):
        """Pressure, flow, WSS and CS along the alpha and beta pathways of all eight
        structured trees (numerics §6), driven by the distal pressures of each terminal
        artery/vein pair. Returns a list of per-tree results (terminal-artery order)."""
        from .distal import march_pathways

        out = []
        for a in self.network.terminal_arteries:
            v = self.network.paired_vein[a]
            out.append(march_pathways(self.pressure_mmhg[:, 2, a], self.pressure_mmhg[:, 2, v],
                                      float(self.network.radius[a]), self.params,
                                      self.settings))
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


def steady_state(net: Network, m: _Model, y: np.ndarray, k: float, fric: float, fr2: float,
                 q_mean_nd: float, p_la_nd: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean-flow (steady) state of the network, nondimensional.

    Each vessel is a Poiseuille-like resistance ``-fric Fr^2 L / A0^2`` (the steady
    momentum balance without convective terms), each tree its DC conductance
    ``k sum_m y11[m]``; nodal analysis with the MPA inflow injected and the left-atrial
    pressure imposed. Returns (end pressures (V, 2), vessel flows (V,)) with flows positive
    toward increasing x."""
    V = net.n_vessels
    # graph nodes: 2 per vessel end, merged through the topology
    start = -np.ones(V, dtype=np.int64)
    end = np.arange(V, dtype=np.int64)  # node id of vessel v's x = L end is v
    nid = V
    for v in range(V):
        if net.parent[v] >= 0:
            start[v] = net.parent[v]
        else:
            start[v] = nid
            nid += 1
    n_nodes = nid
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
    for t, a in enumerate(net.terminal_arteries):
        edge(end[a], end[net.paired_vein[a]], k * y[t, 0].sum())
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
    from .structured_tree import impulse_response

    blood = Blood() if blood is None else blood
    return np.stack([impulse_response(float(net.radius[a]), point, settings, blood=blood,
                                      period_s=period_s)
                     for a in net.terminal_arteries])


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
    t_start = time.perf_counter()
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
    timings: dict = {}  # seconds, and the periods, extrapolations and initial state
    t0 = time.perf_counter()
    if impulse_responses is None:
        y = tree_impulse_responses(net, point, settings, blood=blood, period_s=period_s)
    else:
        y = np.asarray(impulse_responses, dtype=float)
        if y.shape != (net.terminal_arteries.size, 4, nt):
            raise ValueError(f"impulse_responses must have shape "
                             f"{(net.terminal_arteries.size, 4, nt)}, got {y.shape}")
    timings["trees_s"] = time.perf_counter() - t0

    period_nd = scales.period_nd(period_s)
    k = period_nd / nt
    m = _compile(net, point, settings, k, scales)
    fr2 = scales.froude2
    fric = -2.0 * math.pi * (blood.gamma + 2.0) / scales.reynolds
    ff = (blood.gamma + 2.0) / (blood.gamma + 1.0)
    gf = settings.ghost_flux_factor
    p_scale = scales.pressure / DYN_PER_MMHG

    n_nodes = int((m.N + 1).sum())
    A = np.repeat(m.A0v, m.N + 1).copy()
    Q = np.full(n_nodes, 1.0)  # numerics §2.1: Q = 10 mL/s everywhere at t = 0
    T = net.terminal_arteries.size
    timings["initial_state"] = settings.initial_state
    used_linear = False
    t0 = time.perf_counter()
    # history of the distal pressures over the last period: P(A0) = 0 at rest
    H2 = np.zeros((T, 2, nt))
    if settings.initial_state in ("steady", "periodic"):
        ends, flows = steady_state(
            net, m, y, k, fric, fr2, float(np.mean(q_in[1:])) / scales.flow,
            float(np.mean(p_la[1:])) * DYN_PER_MMHG / scales.pressure)
        P = np.concatenate([np.linspace(ends[v, 0], ends[v, 1], m.N[v] + 1)
                            for v in range(net.n_vessels)])
        Q = np.repeat(flows, m.N + 1)
        H2[:, 0, :] = ends[net.terminal_arteries, 1][:, None]
        H2[:, 1, :] = ends[net.paired_vein[net.terminal_arteries], 1][:, None]
        if settings.initial_state == "periodic":
            lin = periodic_state(
                net, m.noff, m.N, m.hv, m.A0v, m.frv, y, k, fric, fr2,
                q_in[:nt] / scales.flow, p_la[:nt] * DYN_PER_MMHG / scales.pressure, ends,
                flows)
            fr_nodes = np.repeat(m.frv, m.N + 1)
            if np.all(1.0 + lin.pressure / fr_nodes > 0.1):
                P, Q, H2 = lin.pressure, lin.flow, lin.terminal_history
                used_linear = True
            else:
                timings["initial_state"] = ("steady: the linearised periodic state has "
                                            "near-zero areas")
        A = np.repeat(m.A0v, m.N + 1) * (1.0 + P / np.repeat(m.frv, m.N + 1)) ** 2
    timings["initial_state_s"] = time.perf_counter() - t0
    An, Qn = A.copy(), Q.copy()
    n_half = int(m.N.sum())
    Ah, Qh, R2h, S2h = (np.zeros(n_half) for _ in range(4))

    ta = net.terminal_arteries.astype(np.int64)
    tv = net.paired_vein[ta].astype(np.int64)
    y = np.ascontiguousarray(y)
    # ghost (or boundary) A, Q of artery and vein at the terminal pairs, then the step before's
    ghosts = np.empty((T, 8))
    ghosts[:, 0] = A[m.noff[ta] + m.N[ta]]
    ghosts[:, 1] = Q[m.noff[ta] + m.N[ta]]
    ghosts[:, 2] = A[m.noff[tv] + m.N[tv]]
    ghosts[:, 3] = Q[m.noff[tv] + m.N[tv]]
    ghosts[:, 4:] = ghosts[:, :4]
    memory_from = 0 if settings.first_period_memory else nt + 1
    # Block convolution: the history known at the start of each block of B steps is summed
    # with FFT-partitioned kernels, the rest directly (fewer than B terms per step).
    B = CONVOLUTION_BLOCK
    G = kernels.partition_kernels(y, B)
    Xc = initial_delay_line(H2, B, G.shape[2])
    Cold = np.zeros((T, 2, B + 1))
    bitrev, tw = kernels.fft_tables(2 * B)

    jp = net.junction_parents.astype(np.int64)
    jd1 = net.daughters[jp, 0].astype(np.int64)
    jd2 = net.daughters[jp, 1].astype(np.int64)
    jghost = np.empty((jp.size, 18))  # current ghosts, then those of the two steps before
    for j, (p_, d1_, d2_) in enumerate(zip(jp, jd1, jd2)):
        for c, node in enumerate((m.noff[p_] + m.N[p_], m.noff[d1_], m.noff[d2_])):
            jghost[j, 2 * c] = Q[node]
            jghost[j, 2 * c + 1] = A[node]
    jghost[:, 6:12] = jghost[:, 12:] = jghost[:, :6]
    la_v = net.la_outlets.astype(np.int64)
    q_nd = q_in / scales.flow
    p_la_nd = p_la * DYN_PER_MMHG / scales.pressure
    la_consistent = settings.la_area_law == "consistent"
    la_average = settings.la_half_step == "average"
    char_matching = settings.matching == "characteristic"

    rec_every = nt // SAMPLES_PER_PERIOD
    rec = np.zeros((SAMPLES_PER_PERIOD, m.rec_nodes.shape[0], 3))
    err = np.zeros(3, dtype=np.int64)
    mpa_col = net.inflow  # proximal block comes first in rec_nodes
    tol_j, tol_m = 1e-12, 1e-12

    period_times: list[float] = []

    def run_period(n0: int) -> None:
        tp = time.perf_counter()
        kernels.run_steps(
            n0, nt, A, Q, An, Qn, Ah, Qh, R2h, S2h, m.noff, m.hoff, m.N, m.A0v, m.A0sv,
            m.frv, m.thv, k, fr2, fric, ff, gf, p_scale, net.inflow, q_nd, la_v, p_la_nd,
            la_consistent, la_average, char_matching, jp, jd1, jd2, jghost, ta, tv, y, H2,
            ghosts,
            memory_from, B, G, Xc, Cold, bitrev, tw, tol_j, tol_m, rec_every, rec,
            m.rec_nodes, err)
        period_times.append(time.perf_counter() - tp)
        if err[0] != kernels.ERR_NONE:
            t_fail = err[2] * k * scales.time
            vessel, period, step = net.names[int(err[1])], int(err[2] // nt + 1), int(err[2])
            raise from_kernel_code(
                int(err[0]),
                f"{kernels.ERROR_CAUSES[int(err[0])]} in vessel {vessel} at "
                f"t = {t_fail:.5f} s (period {period}, step {step}); "
                f"parameters {point.as_dict()}",
                vessel=vessel, time_s=float(t_fail), period=period, step=step)

    t0 = time.perf_counter()
    sse: list[float] = []
    state = (A, Q, H2, Xc, ghosts, jghost)
    extrapolations = 0

    def mpa_pressure() -> np.ndarray:
        return rec[:, mpa_col, 0].copy()

    try:
        run_period(0)
    except StepError as exc:
        if not used_linear:
            raise
        # the linear start may be far off in extreme corners: start again from the steady
        # state (the trees are reused), and say so
        sol = simulate(point, settings=settings.replace(initial_state="steady"),
                       inflow=q_in, la=p_la, allow_outside_prior=allow_outside_prior,
                       network=net, impulse_responses=y, blood=blood, period_s=period_s)
        sol.timings["initial_state"] = f"steady: the linearised periodic start failed ({exc})"
        sol.boundary["set"] = {k: v for k, v in boundary.as_dict().items() if v is not None}
        return sol
    periods = 1
    prev = mpa_pressure()
    snap_prev = [a.copy() for a in state] if settings.period_extrapolation else None
    diff_prev: np.ndarray | None = None
    # after a jump the next period is a settling period: nothing to compare it with
    settling = False
    pre_jump: list[np.ndarray] | None = None  # the state before a jump, and its period's
    pre_jump_pressure = prev  # MPA pressure, to return to if the jump is not viable
    while True:
        if periods >= settings.max_periods:
            raise NoPeriodicConvergenceError(
                f"no periodic convergence of the MPA inlet pressure after {periods} periods "
                f"(t = {periods * period_s:.2f} s): sum of squared changes per period "
                f"{', '.join(f'{s:.3g}' for s in sse)} mmHg^2, tolerance "
                f"{settings.convergence_tol_mmhg2} mmHg^2",
                vessel=net.names[net.inflow], time_s=periods * period_s, period=periods,
                step=periods * nt, sse_history=tuple(sse))
        try:
            run_period(periods * nt)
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
        cur = mpa_pressure()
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
            if np.all(A > 0.0):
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
        run_period(periods * nt)
        periods += 1
    timings["extrapolations"] = extrapolations
    timings["period_times_s"] = period_times
    timings["time_stepping_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    V = net.n_vessels
    out = rec.reshape(SAMPLES_PER_PERIOD, 3, V, 3)
    pressure = out[..., 0].copy()
    flow = out[..., 1] * scales.flow
    area = out[..., 2] * scales.length**2
    t_cycle = np.arange(1, SAMPLES_PER_PERIOD + 1) * period_s / SAMPLES_PER_PERIOD
    timings["output_s"] = time.perf_counter() - t0
    boundary_used = {
        "cardiac_output_l_min": period_mean(q_in) / ML_S_PER_L_MIN,
        "la_mean_pressure_mmhg": period_mean(p_la),
        "set": {k: v for k, v in boundary.as_dict().items() if v is not None},
    }
    return Solution(point, settings, net, t_cycle, pressure, flow, area, m.x_cm, periods,
                    tuple(sse), time.perf_counter() - t_start, timings, q_in, p_la,
                    boundary_used, period_s, blood)
