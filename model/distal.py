"""Pressures and flows inside the structured trees along the alpha and beta pathways (numerics §6).

Given one period of the pressure at the distal end of a terminal artery and of its paired
vein, the pressures and flows of every node on the two extreme pathways of the tree (the
alpha pathway, nodes ``(j, 0)``, and the beta pathway, nodes ``(0, j)``) follow from the
node and segment admittances of :mod:`model.structured_tree`, harmonic by harmonic:

1. at node nu, ``Q_A = Y11 P_A + Y12 P_V`` and ``Q_V = Y21 P_A + Y22 P_V`` from the node's
   grand admittance (flows into the subtree at its arterial and venous ports);
2. the pressure at the distal end of its arterial segment (inlet of both children) is
   ``(Q_A - YA11 P_A)/YA12``, and at the capillary-side end of its venous segment (outlet of
   both children) ``(Q_V - YV22 P_V)/YV21``;
3. move to the next node of the pathway with these two pressures.

From the time series follow the per-node quantities of interest of the paper's micro
analysis: mean pressure and flow, cyclic stretch and mean wall shear stress, and their
50-point profiles from the arterial root through the capillaries to the venous root.

References
----------
.. [1] M. J. Colebank, N. C. Chesler, "Efficient uncertainty quantification in a multiscale
   model of pulmonary arterial and venous hemodynamics", Biomech. Model. Mechanobiol.
   (2024). doi:10.1007/s10237-024-01875-x
.. [2] M. S. Olufsen, "Structured tree outflow condition for blood flow in larger systemic
   arteries", Am. J. Physiol. 276 (1999) H257-H268. doi:10.1152/ajpheart.1999.276.1.H257
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from .params import ModelParameters, ParameterError
from .settings import Settings, resolve
from .structured_tree import (
    DEFAULT_BLOOD,
    NodeAdmittances,
    node_admittances,
    settings_viscosity,
)
from .units import DYN_PER_MMHG, PERIOD_S, Blood
from .workspace import Workspace

#: Points of the normalised pathway profiles (numerics §6.5).
PROFILE_POINTS: int = 50

QUANTITIES = ("pressure", "flow", "cs", "wss")


def micro_stiffness(params: ModelParameters, settings: Settings) -> float:
    """Wall stiffness of the distal trees in post-processing (Q19). [dyn/cm^2]

    ``settings.micro_tree_K == 'K_V'`` (reference): the reference's micro driver passes the
    proximal-vein stiffness K_V for both trees and for the radius law; ``'K_ST'``
    (corrected): the structured-tree stiffness the 1D model itself uses.
    """
    return float(params.K_V if settings.micro_tree_K == "K_V" else params.K_ST)


def area_law(settings: Settings) -> str:
    """Pressure-area law of the cyclic-stretch and WSS radius (numerics §6.4).

    ``'legacy'`` when ``settings.la_area_law == 'legacy_inverse'`` (reference preset):
    ``A = A0/(1 - p/((4/3) K))^2``, the law the reference's post-processing script uses
    (the inverse of ``p = (4/3) K (1 - sqrt(A0/A))``, the same legacy law as Q2).
    ``'linear'`` otherwise (corrected preset): the 1D solver's own law
    ``p = (4/3) K (sqrt(A/A0) - 1)``, i.e. ``A = A0 (1 + p/((4/3) K))^2``. The switch is
    shared with Q2 because both quirks are the same inverted p-A law.
    """
    return "legacy" if settings.la_area_law == "legacy_inverse" else "linear"


def normalised_profile(values: ArrayLike, n_points: int = PROFILE_POINTS) -> NDArray:
    """Resample per-node values on ``n_points`` equally spaced points of ``xi = j/J``.

    Parameters
    ----------
    values : array_like, (J + 1,)
        One value per pathway node, root first (J >= 1).
    n_points : int
        Points of the profile.

    Returns
    -------
    ndarray, (n_points,)
        Linear interpolation of ``values`` against the normalised node index.

    Examples
    --------
    >>> normalised_profile([0.0, 1.0, 4.0], 5).tolist()
    [0.0, 0.5, 1.0, 2.5, 4.0]
    """
    v = np.asarray(values, dtype=float)
    if v.ndim != 1 or v.size < 2:
        raise ValueError("a profile needs at least two nodes")
    return np.interp(_unit_grid(n_points), _unit_grid(v.size), v)


@functools.lru_cache(maxsize=256)
def _unit_grid(n: int) -> NDArray[np.float64]:
    """``linspace(0, 1, n)``, made once per ``n`` (read-only)."""
    g = np.linspace(0.0, 1.0, n)
    g.flags.writeable = False
    return g


@dataclass(frozen=True, slots=True)
class Pathway:
    """Time series and per-node quantities along one pathway, root first.

    Attributes
    ----------
    name : {'alpha', 'beta'}
    n, m : ndarray of int, (J + 1,)
        Powers of alpha and beta of the nodes; the last node is the first below r_min.
    radius : ndarray, (J + 1,)
        Reference radius of the node's arterial and venous segments. [cm]
    p_art_mmhg, p_ven_mmhg : ndarray, (J + 1, N)
        Pressure at the inlet of the node's arterial segment and at the outlet of its venous
        segment. [mmHg]
    q_art, q_ven : ndarray, (J + 1, N)
        Flow into the node's subtree at its arterial inlet and at its venous port (so
        ``q_ven`` is negative for flow towards the heart). [mL/s]
    mean_p_art_mmhg, mean_p_ven_mmhg : ndarray, (J + 1,)
        Time means of the pressures. [mmHg]
    mean_q_art, mean_q_ven : ndarray, (J + 1,)
        Time means of ``q_art`` and of the physiological venous flow ``-q_ven``. [mL/s]
    cs_art_pct, cs_ven_pct : ndarray, (J + 1,)
        Cyclic stretch ``100 (max r - min r)/min r``. [%]
    wss_art, wss_ven : ndarray, (J + 1,)
        Mean wall shear stress ``4 mu(r0) Qbar/(pi rbar^3)``. [dyn/cm^2]
    """

    name: str
    n: np.ndarray
    m: np.ndarray
    radius: np.ndarray
    p_art_mmhg: np.ndarray
    p_ven_mmhg: np.ndarray
    q_art: np.ndarray
    q_ven: np.ndarray
    mean_p_art_mmhg: np.ndarray
    mean_p_ven_mmhg: np.ndarray
    mean_q_art: np.ndarray
    mean_q_ven: np.ndarray
    cs_art_pct: np.ndarray
    cs_ven_pct: np.ndarray
    wss_art: np.ndarray
    wss_ven: np.ndarray

    @property
    def n_nodes(self) -> int:
        return int(self.n.size)

    def node_values(self, quantity: str) -> tuple[np.ndarray, np.ndarray]:
        """(arterial, venous) per-node values of 'pressure', 'flow', 'cs' or 'wss'."""
        table = {
            "pressure": (self.mean_p_art_mmhg, self.mean_p_ven_mmhg),
            "flow": (self.mean_q_art, self.mean_q_ven),
            "cs": (self.cs_art_pct, self.cs_ven_pct),
            "wss": (self.wss_art, self.wss_ven),
        }
        if quantity not in table:
            raise ValueError(f"quantity {quantity!r} must be one of {', '.join(QUANTITIES)}")
        return table[quantity]

    def profile(self, quantity: str, n_points: int = PROFILE_POINTS) -> np.ndarray:
        """Normalised profile root -> capillaries -> venous root (numerics §6.5).

        Parameters
        ----------
        quantity : {'pressure', 'flow', 'cs', 'wss'}
        n_points : int
            Points per side.

        Returns
        -------
        ndarray, (2 n_points,)
            The arterial profile (index 0 = arterial root) followed by the reversed venous
            profile (last index = venous root). [mmHg, mL/s, %, dyn/cm^2]
        """
        art, ven = self.node_values(quantity)
        return np.concatenate([normalised_profile(art, n_points),
                               normalised_profile(ven, n_points)[::-1]])


@dataclass(frozen=True, slots=True)
class DistalResult:
    """Both pathways of one tree.

    Attributes
    ----------
    alpha, beta : Pathway
    omega_rad_s : ndarray, (N/2 + 1,)
        Angular frequencies at which the tree was evaluated (Q1). [rad/s]
    stiffness : float
        Wall stiffness of the trees and of the radius law (Q19). [dyn/cm^2]
    area_law : {'legacy', 'linear'}
        Pressure-area law of the radius (see :func:`area_law`).
    """

    alpha: Pathway
    beta: Pathway
    omega_rad_s: np.ndarray
    stiffness: float
    area_law: str

    def table_rows(self, tree: str) -> list[tuple]:
        """Rows ``(tree, side, pathway, node, radius_cm, mean_pressure_mmHg,
        mean_flow_ml_s, wss_dyn_cm2, cs_percent)`` of ``distal.csv``; node 0 is the root."""
        rows = []
        for side in ("arterial", "venous"):
            for pw in (self.alpha, self.beta):
                art = side == "arterial"
                p = pw.mean_p_art_mmhg if art else pw.mean_p_ven_mmhg
                q = pw.mean_q_art if art else pw.mean_q_ven
                w = pw.wss_art if art else pw.wss_ven
                c = pw.cs_art_pct if art else pw.cs_ven_pct
                for j in range(pw.n_nodes):
                    rows.append((tree, side, pw.name, j, float(pw.radius[j]), float(p[j]),
                                 float(q[j]), float(w[j]), float(c[j])))
        return rows

    def pathway(self, name: str) -> Pathway:
        if name not in ("alpha", "beta"):
            raise ValueError(f"pathway {name!r} must be 'alpha' or 'beta'")
        return self.alpha if name == "alpha" else self.beta


def _series(p: ArrayLike, name: str) -> np.ndarray:
    arr = np.asarray(p, dtype=float)
    if arr.ndim != 1 or arr.size < 4 or arr.size % 2:
        raise ValueError(f"{name} must be a 1-d series of an even number (>= 4) of samples "
                         "over one period")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains non-finite values")
    return arr


@njit(cache=True, error_model="numpy", nogil=True)
def _march_kernel(node, seg, pos, pa_hat, pv_hat, spectra, first):
    """March the pressure spectra down a pathway (numerics §6.2): at each node (``pos``,
    root first) the flows into its subtree from its admittance, and the pressures at its
    daughters' inlets from its own segments. ``node`` (K, F, 3) and ``seg`` (K, F, 4) are
    the packed admittances of :class:`~model.structured_tree.NodeAdmittances`. Fills
    ``spectra[:, first + step]`` with (p_art, p_ven, q_art, q_ven) at that node."""
    nf = pa_hat.size
    p_a = pa_hat.copy()
    p_v = pv_hat.copy()
    for step in range(pos.size):
        i = pos[step]
        for j in range(nf):
            y11 = node[i, j, 0]
            y12 = node[i, j, 1]
            pa = p_a[j]
            pv = p_v[j]
            q_a = y11 * pa + y12 * pv
            q_v = y12 * pa + node[i, j, 2] * pv
            spectra[0, first + step, j] = pa
            spectra[1, first + step, j] = pv
            spectra[2, first + step, j] = q_a
            spectra[3, first + step, j] = q_v
            # divided by YA12 and YV12 as conj(Y)/|Y|^2: one real division each (the
            # general complex division guards against overflow that admittances in CGS
            # units are far from)
            a = seg[i, j, 1]
            v = seg[i, j, 3]
            p_a[j] = (q_a - seg[i, j, 0] * pa) * a.conjugate() / (a.real * a.real + a.imag * a.imag)
            p_v[j] = (q_v - seg[i, j, 2] * pv) * v.conjugate() / (v.real * v.real + v.imag * v.imag)


def _march_tree(tree: NodeAdmittances, pa_hat: np.ndarray, pv_hat: np.ndarray
                ) -> tuple[np.ndarray, list[np.ndarray]]:
    """Spectra (4, J_alpha + J_beta, F) of both pathways of one tree, and the pathways'
    node indices (alpha, beta)."""
    paths = [tree.nodes.pathway(name) for name in ("alpha", "beta")]
    spectra = np.empty((4, paths[0].size + paths[1].size, pa_hat.size), dtype=complex)
    _march_kernel(tree.packed_node, tree.packed_segments, tree.position(paths[0]), pa_hat,
                  pv_hat, spectra, 0)
    _march_kernel(tree.packed_node, tree.packed_segments, tree.position(paths[1]), pa_hat,
                  pv_hat, spectra, paths[0].size)
    return spectra, paths


@njit(cache=True, error_model="numpy", nogil=True)
def _stats_kernel(p_series, q_spec, r0, mu0, k43, legacy, stats):
    """Per-node values from the pressure series (2, J, N) of (p_art, p_ven) in dyn/cm^2 and
    the flow spectra (2, J, N/2 + 1) of (q_art, q_ven) in mL/s (the series being
    ``N irfft(q_spec)``): ``stats[side]``, side 0 arterial (p_art, q_art) and 1 venous
    (p_ven, -q_ven), holds (cyclic stretch [%], WSS [dyn/cm^2], mean pressure [dyn/cm^2],
    mean flow [mL/s]) per node. The radius is ``r0 |1 + p/k43|`` (linear law) or
    ``r0 / |1 - p/k43|`` (legacy law). The flows enter through their mean (the DC term)
    and their first and last samples (the trapezoidal mean), summed from the spectrum.
    Returns False, with ``stats`` incomplete, where the legacy law is singular
    (p >= k43)."""
    n = p_series.shape[2]
    nf = q_spec.shape[2]
    # e^{-2 pi i k/N}: the last sample is sum_k X_k e^{2 pi i k (N - 1)/N}
    cos_k = np.empty(nf)
    sin_k = np.empty(nf)
    for k in range(nf):
        cos_k[k] = np.cos(2.0 * np.pi * k / n)
        sin_k[k] = np.sin(2.0 * np.pi * k / n)
    nyquist = n % 2 == 0
    for side in range(2):
        sign = 1.0 if side == 0 else -1.0
        for i in range(p_series.shape[1]):
            r_max = -np.inf
            r_min = np.inf
            r_sum = 0.0
            p_sum = 0.0
            for t in range(n):
                p = p_series[side, i, t]
                ratio = p / k43
                if legacy:
                    if ratio >= 1.0:
                        return False
                    r = r0[i] * abs(1.0 / (1.0 - ratio))
                else:
                    r = r0[i] * abs(1.0 + ratio)
                r_max = max(r_max, r)
                r_min = min(r_min, r)
                r_sum += r
                p_sum += p
            x0 = q_spec[side, i, 0].real
            first = 0.0
            last = 0.0
            top = nf - 1 if nyquist else nf
            for k in range(1, top):
                xr = q_spec[side, i, k].real
                xi = q_spec[side, i, k].imag
                first += xr
                last += xr * cos_k[k] + xi * sin_k[k]
            first = x0 + 2.0 * first
            last = x0 + 2.0 * last
            if nyquist:
                first += q_spec[side, i, nf - 1].real
                last -= q_spec[side, i, nf - 1].real
            q_mean = sign * x0
            q_trapz = sign * (n * x0 - 0.5 * (first + last)) / (n - 1)
            r_mean = r_sum / n
            stats[side, 0, i] = 100.0 * (r_max - r_min) / r_min
            stats[side, 1, i] = 4.0 * mu0[i] * q_trapz / (np.pi * r_mean ** 3)
            stats[side, 2, i] = p_sum / n
            stats[side, 3, i] = q_mean
    return True


def _node_series(spectra: np.ndarray, r0: np.ndarray, mu0: np.ndarray, k: float, law: str,
                 n: int) -> dict[str, np.ndarray]:
    """Time series and per-node quantities of marched nodes: spectra (4, J, F) -> series
    (J, n) and per-node values (J,)."""
    series = n * np.fft.irfft(spectra, n=n, axis=-1)
    stats = np.empty((2, 4, r0.size))
    if not _stats_kernel(series[:2], spectra[2:], r0, mu0, 4.0 / 3.0 * k, law == "legacy",
                         stats):
        raise ValueError("pressure reaches (4/3) K: the legacy area law is singular")
    return {"p_art_mmhg": series[0] / DYN_PER_MMHG, "p_ven_mmhg": series[1] / DYN_PER_MMHG,
            "q_art": series[2], "q_ven": series[3],
            "cs_art_pct": stats[0, 0], "cs_ven_pct": stats[1, 0],
            "wss_art": stats[0, 1], "wss_ven": stats[1, 1],
            "mean_p_art_mmhg": stats[0, 2] / DYN_PER_MMHG,
            "mean_p_ven_mmhg": stats[1, 2] / DYN_PER_MMHG,
            "mean_q_art": stats[0, 3], "mean_q_ven": stats[1, 3]}


def _check_finite(values: dict[str, np.ndarray], root_radius: float,
                  params: ModelParameters) -> None:
    if not all(np.all(np.isfinite(values[f])) for f in ("p_art_mmhg", "p_ven_mmhg", "q_art",
                                                         "q_ven")):
        raise ParameterError(
            f"non-finite pathway pressures or flows for root radius {root_radius:g} cm and "
            f"parameters {params.as_dict()}")


def march_pathways(
    p_art_mmhg: ArrayLike,
    p_ven_mmhg: ArrayLike,
    root_radius: float,
    params: ModelParameters,
    settings: Settings | str | None = None,
    *,
    blood: Blood = DEFAULT_BLOOD,
    period_s: float = PERIOD_S,
    tree: NodeAdmittances | None = None,
) -> DistalResult:
    """Pressures, flows, cyclic stretch and WSS along the alpha and beta pathways.

    Parameters
    ----------
    p_art_mmhg : array_like, (N,)
        One period of the pressure at the distal end of the terminal artery, equally spaced
        (N = 512 in the reference), N even. [mmHg]
    p_ven_mmhg : array_like, (N,)
        The paired vein's distal pressure at the same times. [mmHg]
    root_radius : float
        Radius of the terminal artery (root of both trees, Q20). [cm]
    params : ModelParameters
        Tree parameters; the stiffness is chosen by ``settings.micro_tree_K`` (Q19).
    settings : Settings, preset name or None
        Also chooses the tree frequencies (``tree_omega``, Q1: harmonic j at 2 pi j/8.5 or
        2 pi j/0.85 rad/s), the viscosity law, the Womersley factor and the radius law
        (:func:`area_law`).
    blood : Blood
    period_s : float
        The cardiac period the pressures span (sets the harmonics' frequencies). [s]
    tree : NodeAdmittances, optional
        The tree's pathway admittances at the N/2 + 1 harmonics, when already evaluated
        (:func:`model.structured_tree.node_admittances` with ``store='pathways'``, the
        stiffness of :func:`micro_stiffness` and ``n_samples = N``); computed otherwise.

    Returns
    -------
    DistalResult

    Raises
    ------
    ParameterError
        For impossible parameters (see :func:`model.structured_tree.grand_admittance`).
    ValueError
        For malformed pressure series.

    Notes
    -----
    Transforms: :math:`\\hat P_j = \\frac1N \\sum_n p_n e^{-2\\pi i jn/N}` (dyn/cm^2), and
    back :math:`x_n = N\\,\\mathrm{irfft}(\\hat X)_n`. Admittances are dimensional, so
    flows come out in mL/s. The cyclic stretch and WSS use the radius
    :math:`r(t) = r_0 \\sqrt{A(t)/A_0}` of the node's reference radius :math:`r_0`, with
    :math:`\\bar Q` the trapezoidal mean over the N samples (``trapz(Q)/(N - 1)``) and the
    viscosity law at :math:`r_0` (numerics §6.4).

    Examples
    --------
    >>> import numpy as np
    >>> from model import preset, validate
    >>> t = np.arange(512) / 512
    >>> res = march_pathways(20 + 5 * np.sin(2 * np.pi * t), np.full(512, 8.0), 0.5,
    ...                      validate({}), preset("reference"))
    >>> res.alpha.n_nodes, res.beta.n_nodes
    (23, 12)
    """
    settings = resolve(settings)
    pa = _series(p_art_mmhg, "p_art_mmhg")
    pv = _series(p_ven_mmhg, "p_ven_mmhg")
    if pa.size != pv.size:
        raise ValueError(f"p_art_mmhg ({pa.size}) and p_ven_mmhg ({pv.size}) differ in length")
    n = pa.size
    k = micro_stiffness(params, settings)
    law = area_law(settings)
    if tree is None:
        tree = node_admittances(root_radius, params, settings, stiffness=k, n_samples=n,
                                blood=blood, store="pathways", period_s=period_s)
    elif tree.omega.size != n // 2 + 1:
        raise ValueError(f"tree admittances at {tree.omega.size} harmonics for a series of "
                         f"{n} samples (needs {n // 2 + 1})")
    pa_hat = np.fft.rfft(pa * DYN_PER_MMHG) / n
    pv_hat = np.fft.rfft(pv * DYN_PER_MMHG) / n
    spectra, paths = _march_tree(tree, pa_hat, pv_hat)
    idx_all = np.concatenate(paths)
    radius = tree.nodes.radius[idx_all]
    values = _node_series(spectra, radius, settings_viscosity(radius, settings, blood), k,
                          law, n)
    _check_finite(values, float(root_radius), params)
    out = {}
    first = 0
    for name, idx in zip(("alpha", "beta"), paths, strict=True):
        part = slice(first, first + idx.size)
        first += idx.size
        out[name] = Pathway(name=name, n=tree.nodes.n[idx].copy(), m=tree.nodes.m[idx].copy(),
                            radius=radius[part], **{f: v[part] for f, v in values.items()})
    return DistalResult(out["alpha"], out["beta"], tree.omega, k, law)


@njit(cache=True, error_model="numpy")
def _unit_point(i, n):
    # linspace(0, 1, n)[i] as numpy forms it: i * (1/(n - 1)), the last point exactly 1
    return 1.0 if i == n - 1 else i * (1.0 / (n - 1))


@njit(cache=True, error_model="numpy", nogil=True)
def _profiles_kernel(stats, offsets, n_points, out):
    """The normalised profiles (numerics §6.5) of many pathways at once: ``stats`` (2, 4, J)
    per-node values of all pathways one after the other (``offsets``: pathway p holds nodes
    offsets[p]..offsets[p + 1] - 1, root first); ``out[p, side, quantity]`` (n_points,) is
    their linear interpolation on the normalised node index, as :func:`normalised_profile`
    (``np.interp``) computes it, bit for bit."""
    for p in range(offsets.size - 1):
        a = offsets[p]
        size = offsets[p + 1] - a
        for s in range(2):
            for q in range(4):
                j = 0
                for k in range(n_points):
                    x = _unit_point(k, n_points)
                    # the grid interval [xp_j, xp_j+1) holding x (x ascends: j only grows)
                    while j < size - 1 and _unit_point(j + 1, size) <= x:
                        j += 1
                    x0 = _unit_point(j, size)
                    if j == size - 1 or x0 == x:
                        out[p, s, q, k] = stats[s, q, a + j]
                    else:
                        y0 = stats[s, q, a + j]
                        slope = (stats[s, q, a + j + 1] - y0) / (_unit_point(j + 1, size) - x0)
                        out[p, s, q, k] = slope * (x - x0) + y0


#: The quantities of :func:`march_profiles`, in its output order.
PROFILE_QUANTITIES = ("pressure", "flow", "wss", "cs")


def march_profiles(p_distal_mmhg: np.ndarray, pairs: list[tuple[int, int, float]],
                   params: ModelParameters, settings: Settings | str | None = None, *,
                   blood: Blood = DEFAULT_BLOOD, period_s: float = PERIOD_S,
                   trees: list[NodeAdmittances | None] | None = None,
                   n_points: int = PROFILE_POINTS,
                   workspace: Workspace | None = None) -> NDArray[np.float64]:
    """The normalised pathway profiles of several trees at once (what
    :meth:`Pathway.profile` gives tree by tree through :func:`march_pathways`, bit for bit).

    Parameters
    ----------
    p_distal_mmhg : ndarray, (N, V)
        One period of the distal (x = L) pressure of every vessel, N even. [mmHg]
    pairs : list of (artery, vein, root radius)
        The trees: their terminal artery's and paired vein's columns of ``p_distal_mmhg``
        and the root radius. [cm]
    params, settings, blood, period_s
        As for :func:`march_pathways`.
    trees : list of NodeAdmittances or None, optional
        Each tree's pathway admittances at the N/2 + 1 harmonics where already evaluated
        (as ``tree`` of :func:`march_pathways`); None entries are evaluated here. A tree
        evaluated at the N/2 harmonics below the Nyquist one marches pressures without
        it (its pressures and flows there are zero: for series that have none, such as
        the linear model's, the same to rounding, for one harmonic less to evaluate).
    n_points : int
        Points of each profile.
    workspace : Workspace, optional
        Scratch for the pathways' spectra and pressure series, reused from one call to
        the next (one per thread); the results are the same without it.

    Returns
    -------
    ndarray, (len(pairs), 2, 2, 4, n_points)
        Axes: tree, pathway (alpha, beta), side (arterial root -> capillaries, venous
        capillaries -> root), quantity (:data:`PROFILE_QUANTITIES`: mean pressure [mmHg],
        mean flow [mL/s], mean WSS [dyn/cm^2], cyclic stretch [%]), point.
    """
    settings = resolve(settings)
    p = np.asarray(p_distal_mmhg, dtype=float)
    n = p.shape[0]
    cols = np.array([[a, v] for a, v, _ in pairs], dtype=np.int64).reshape(-1)
    _series(p[:, 0], "p_distal_mmhg")
    if not np.all(np.isfinite(p[:, cols])):
        raise ValueError("p_distal_mmhg contains non-finite values")
    k = micro_stiffness(params, settings)
    law = area_law(settings)
    # the spectra of the pressures, one transform per series as march_pathways takes them
    hat = np.fft.rfft(np.ascontiguousarray(p.T[cols]) * DYN_PER_MMHG, axis=-1) / n
    nf = n // 2 + 1
    marched = []
    for t, (_, _, root) in enumerate(pairs):
        tree = None if trees is None else trees[t]
        if tree is None:
            tree = node_admittances(root, params, settings, stiffness=k, n_samples=n,
                                    blood=blood, store="pathways", period_s=period_s)
        elif tree.omega.size not in (nf, nf - 1):
            raise ValueError(f"tree admittances at {tree.omega.size} harmonics for a series "
                             f"of {n} samples (needs {nf}, or {nf - 1})")
        paths = [tree.nodes.pathway(name) for name in ("alpha", "beta")]
        marched.append((tree, paths))
    sizes = [pth.size for _, paths in marched for pth in paths]
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    work = Workspace() if workspace is None else workspace
    radius = np.empty(int(offsets[-1]))
    for t, (tree, paths) in enumerate(marched):
        for w, pth in enumerate(paths):
            first = int(offsets[2 * t + w])
            radius[first:first + pth.size] = tree.nodes.radius[pth]
    mu = settings_viscosity(radius, settings, blood)
    stats = np.empty((2, 4, radius.size))
    # tree by tree, in scratch for one tree's pathways, which stays in the cache from the
    # march to the statistics (all trees at once, megabytes, went out to memory and back)
    width = max((sizes[2 * t] + sizes[2 * t + 1] for t in range(len(marched))), default=0)
    spectra_all = work.array("march_spectra", (4 * width * nf,), complex)
    series_all = work.array("march_series", (2 * width * n,))
    for t, (tree, paths) in enumerate(marched):
        a, b = int(offsets[2 * t]), int(offsets[2 * t + 2])
        spectra = spectra_all[:4 * (b - a) * nf].reshape(4, b - a, nf)
        h = tree.omega.size  # nf, or nf - 1: the Nyquist harmonic left out, as zeros
        for w, pth in enumerate(paths):
            first = int(offsets[2 * t + w]) - a
            _march_kernel(tree.packed_node, tree.packed_segments, tree.position(pth),
                          hat[2 * t, :h], hat[2 * t + 1, :h], spectra, first)
        spectra[:, :, h:] = 0.0
        # the pressures' time series (the cyclic stretch needs their extremes); the flows
        # enter through their spectra
        series = np.fft.irfft(spectra[:2], n=n, axis=-1,
                              out=series_all[:2 * (b - a) * n].reshape(2, b - a, n))
        series *= n
        if not (np.isfinite(series.sum()) and np.isfinite(spectra.sum())):
            raise ParameterError(
                f"non-finite pathway pressures or flows for root radius {pairs[t][2]:g} cm "
                f"and parameters {params.as_dict()}")
        one = np.empty((2, 4, b - a))
        if not _stats_kernel(series, spectra[2:], radius[a:b], mu[a:b], 4.0 / 3.0 * k,
                             law == "legacy", one):
            raise ValueError("pressure reaches (4/3) K: the legacy area law is singular")
        stats[:, :, a:b] = one
    # (cs, wss, mean p [dyn/cm^2], mean q) -> PROFILE_QUANTITIES, pressure in mmHg
    values = np.ascontiguousarray(np.stack(
        [stats[:, 2] / DYN_PER_MMHG, stats[:, 3], stats[:, 1], stats[:, 0]], axis=1))
    prof = np.empty((offsets.size - 1, 2, 4, n_points))
    _profiles_kernel(values, offsets, n_points, prof)
    # (tree, pathway, side, quantity, point), the venous side from the capillaries to the root
    out = prof.reshape(len(pairs), 2, 2, 4, n_points)
    out[:, :, 1] = out[:, :, 1, :, ::-1].copy()
    return out
