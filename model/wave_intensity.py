r"""Wave-intensity analysis (WIA) of the proximal pressure and flow series (numerics §7.3).

Pure array functions. Time is always the **last** axis; leading axes (draws, locations,
vessels) are carried through. Inputs are the subsampled QoI series of :mod:`model.qoi`:
pressure in mmHg (converted here, as the reference post-processing does), flow in mL/s and
area in cm^2.

Two conventions are the caller's job, not this module's:

* **Venous sign (Q5).** Solver flows in the veins are negative (their x axis runs from the left
  atrium into the tree). Negate them first, e.g. with :func:`model.qoi.physiological_flow`, so
  that "forward" means towards the heart in the veins as in the arteries.
* **Stiffness (Q22).** The wave speed needs the wall stiffness of each vessel: K_A for the
  arteries; for the veins the ``reference`` preset uses K_ST (the reference post-processing
  passes parameter 2, a bug) and the ``corrected`` preset K_V. :func:`wia_stiffness` builds the
  per-vessel array from ``Settings.wia_vein_K``.

Notes
-----
Water-hammer separation of a measured change ``(dp, du)`` into forward (+) and backward (-)
parts, with the characteristic impedance ``Z = rho c``:

.. math::

    dp_\pm = \tfrac12 (dp \pm Z\,du), \qquad du_\pm = \tfrac12 (du \pm dp/Z),

so that ``dp = dp+ + dp-``, ``du = du+ + du-`` and ``du± = ±dp±/Z``. The separated intensities
``dI± = dp± du± = ±dp±^2/Z`` are non-negative forward and non-positive backward, and they
add up to the net intensity: ``dp+ du+ + dp- du- = dp du`` (the ``dp^2/Z`` and ``Z du^2``
terms cancel between the two products).

References
----------
K. H. Parker and C. J. H. Jones, "Forward and backward running waves in the arteries: analysis
using the method of characteristics", J. Biomech. Eng. 112(3), 322-326 (1990).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from .params import ModelParameters
from .settings import Settings, resolve
from .units import DYN_PER_MMHG

#: Span of the moving-average smoother in the reference WIA (MATLAB ``smooth(x, 20)``, which
#: uses 19 because an even span is reduced by one).
WIA_SMOOTH_SPAN: int = 20

#: Terms of numpy's pairwise summation block: the compiled smoother reproduces sums of up
#: to this many terms (its end windows have at most ``span - 2``).
PAIRWISE_BLOCK: int = 128

#: W/m^2 per g/s^3: converts a CGS intensity dp*du [dyn/cm^2 * cm/s] to SI.
W_PER_M2_PER_CGS: float = 1.0e-3


def matlab_smooth(x: ArrayLike, span: int = 5, axis: int = -1) -> NDArray[np.float64]:
    """Centred moving average, compatible with MATLAB's ``smooth(y, span)`` ('moving').

    Parameters
    ----------
    x : array_like
        Series, time on ``axis``; any other axes are smoothed independently.
    span : int
        Window length in samples. It is first clipped to the series length and then, if even,
        reduced by one, so the window is always odd: ``2 h + 1`` samples.
    axis : int
        Axis to smooth along.

    Returns
    -------
    ndarray
        Smoothed series, same shape as ``x``.

    Raises
    ------
    ValueError
        If ``span`` is not a positive integer.

    Notes
    -----
    At 0-based position ``i`` of a series of length ``n`` the average runs over the
    ``2 k + 1`` samples ``i - k .. i + k`` with ``k = min(h, i, n - 1 - i)``: the window shrinks
    symmetrically at both ends (the first and last samples are left unchanged). Unlike
    MATLAB, NaNs are not skipped; they propagate.

    Examples
    --------
    >>> matlab_smooth([1.0, 2.0, 6.0, 4.0, 5.0], span=4).tolist()  # span 4 -> 3
    [1.0, 3.0, 4.0, 5.0, 5.0]
    """
    if int(span) != span or span < 1:
        raise ValueError(f"span = {span!r} must be a positive integer")
    y = np.moveaxis(np.asarray(x, dtype=float), axis, -1)
    n = y.shape[-1]
    width = min(int(span), n)
    width -= 1 - width % 2  # force it odd
    h = (width - 1) // 2
    if h <= 0:
        return np.moveaxis(y.copy(), -1, axis)
    out = np.empty_like(y)
    # the window sums as shifted slices added left to right, without numpy's per-window
    # reduction loop (3 times faster on the record's (3, 27, 512) series): for windows of up
    # to 8 samples the same additions in the same order as summing each window, bit for
    # bit; numpy sums longer windows pairwise, which differs in the last bits
    m = n - 2 * h
    acc = y[..., :m].copy()
    for k in range(1, width):
        acc += y[..., k : k + m]
    out[..., h : n - h] = acc / width
    for k in range(h):  # shrinking windows at the two ends
        w = 2 * k + 1
        out[..., k] = y[..., :w].sum(axis=-1) / w
        out[..., n - 1 - k] = y[..., n - w :].sum(axis=-1) / w
    return np.moveaxis(out, -1, axis)


@njit(cache=True, error_model="numpy")
def _pairwise_sum(y, start, count):
    # numpy's pairwise sum of y[start:start + count] (count <= 128): sequential below 8
    # terms, else eight partial sums combined as a tree and the remainder added in order
    # (what ``ndarray.sum`` computes over a contiguous axis, bit for bit)
    if count < 8:
        res = 0.0
        for i in range(count):
            res += y[start + i]
        return res
    r0 = y[start]
    r1 = y[start + 1]
    r2 = y[start + 2]
    r3 = y[start + 3]
    r4 = y[start + 4]
    r5 = y[start + 5]
    r6 = y[start + 6]
    r7 = y[start + 7]
    i = 8
    while i < count - count % 8:
        r0 += y[start + i]
        r1 += y[start + i + 1]
        r2 += y[start + i + 2]
        r3 += y[start + i + 3]
        r4 += y[start + i + 4]
        r5 += y[start + i + 5]
        r6 += y[start + i + 6]
        r7 += y[start + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < count:
        res += y[start + i]
        i += 1
    return res


def _compiled_width(smooth_span, n: int) -> int:
    """The odd window matlab_smooth takes on two stacked periods of n samples, where
    :func:`_smooth_periodic` reproduces it (a smoothing window, end windows within numpy's
    pairwise block); 0 otherwise (an invalid span, or no smoothing: numpy's path)."""
    if not (isinstance(smooth_span, (int, np.integer)) and smooth_span >= 1):
        return 0
    width = min(int(smooth_span), 2 * n)
    width -= 1 - width % 2
    return width if 1 < width and width - 2 <= PAIRWISE_BLOCK else 0


@njit(cache=True, error_model="numpy")
def _smooth_periodic(x, width, out):
    """:func:`matlab_smooth` of two stacked copies of each row of x (rows, n), its second
    half kept (``out``, rows x n): the sums in the order matlab_smooth adds them, so the
    result is the same to the bit (``width`` odd, ``(width - 1)/2 < n``)."""
    rows, n = x.shape
    h = (width - 1) // 2
    full = n - h  # outputs 0..full-1 have the whole window
    y2 = np.empty(2 * n)
    acc = np.empty(full)
    for r in range(rows):
        y = x[r]
        for i in range(n):
            y2[i] = y[i]
            y2[n + i] = y[i]
        # output i is the stacked series' sample n + i: its window starts at n + i - h;
        # the window sums run left to right, one added sample at a time for all outputs
        # (through slices, indexed by the loop counter alone: the loops vectorise)
        first = y2[n - h:n - h + full]
        for i in range(full):
            acc[i] = first[i]
        for t in range(1, width):
            seg = y2[n - h + t:n - h + t + full]
            for i in range(full):
                acc[i] += seg[i]
        for i in range(full):
            out[r, i] = acc[i] / width
        for i in range(full, n):  # the shrinking windows at the end of the stacked series
            k = n - 1 - i
            out[r, i] = _pairwise_sum(y2, n + i - k, 2 * k + 1) / (2 * k + 1)


def wave_speed(
    area_cm2: ArrayLike, reference_radius_cm: ArrayLike, K: ArrayLike, rho: float = 1.055
) -> NDArray[np.float64]:
    r"""Pulse-wave speed of the solver's pressure-area law at area ``A``.

    Parameters
    ----------
    area_cm2 : array_like
        Lumen area. [cm^2]
    reference_radius_cm : array_like
        Reference (unstressed) radius ``r0``, ``A0 = pi r0^2``; broadcast against
        ``area_cm2``. [cm]
    K : array_like
        Wall stiffness ``Eh/r0``; broadcast against ``area_cm2``. [dyn/cm^2]
    rho : float
        Blood density. [g/cm^3]

    Returns
    -------
    ndarray
        Wave speed. [cm/s]

    Notes
    -----
    For the law ``p = (4/3) K (sqrt(A/A0) - 1)`` of the 1D solver (numerics §2.2),
    ``c^2 = (A/rho) dp/dA`` gives

    .. math:: c = \sqrt{\tfrac{2}{3} \frac{K}{\rho} \sqrt{A/A_0}}.

    Examples
    --------
    >>> round(float(wave_speed(np.pi, 1.0, 7.0e5)), 3)  # A = A0: sqrt(2 K / (3 rho))
    665.085
    """
    A = np.asarray(area_cm2, dtype=float)
    A0 = np.pi * np.asarray(reference_radius_cm, dtype=float) ** 2
    K = np.asarray(K, dtype=float)
    return np.sqrt((2.0 / 3.0) * K * np.sqrt(A / A0) / rho)


@dataclass(frozen=True, slots=True)
class WaveIntensity:
    """Separated waves of one (or a stack of) pressure-flow series; arrays are ``(..., n-1)``.

    Interval ``j`` runs from sample ``j`` to ``j + 1`` of the smoothed series.

    Attributes
    ----------
    fcw, fdw : ndarray
        Forward compression (dp+ > 0) and decompression (dp+ <= 0) intensities, zero outside
        their class; both >= 0. [W/m^2 per interval^2, see Notes of :func:`wave_intensity`]
    bcw, bdw : ndarray
        Backward compression (dp- > 0) and decompression (dp- <= 0) intensities; both <= 0.
    dp_plus, dp_minus : ndarray
        Separated pressure changes. [dyn/cm^2]
    du_plus, du_minus : ndarray
        Separated velocity changes. [cm/s]
    wave_speed : ndarray
        Wave speed at the left end of each interval. [cm/s]
    pressure : ndarray, (..., n)
        Smoothed pressure. [dyn/cm^2]
    velocity : ndarray, (..., n)
        Smoothed-flow over smoothed-area velocity. [cm/s]
    area : ndarray, (..., n)
        Smoothed area. [cm^2]
    dt : float
        Time step used, ``t[1] - t[0]``. [s]
    """

    fcw: NDArray[np.float64]
    fdw: NDArray[np.float64]
    bcw: NDArray[np.float64]
    bdw: NDArray[np.float64]
    dp_plus: NDArray[np.float64]
    dp_minus: NDArray[np.float64]
    du_plus: NDArray[np.float64]
    du_minus: NDArray[np.float64]
    wave_speed: NDArray[np.float64]
    pressure: NDArray[np.float64]
    velocity: NDArray[np.float64]
    area: NDArray[np.float64]
    dt: float

    @property
    def forward(self) -> NDArray[np.float64]:
        """Forward intensity WI+ = FCW + FDW (>= 0)."""
        return self.fcw + self.fdw

    @property
    def backward(self) -> NDArray[np.float64]:
        """Backward intensity WI- = BCW + BDW (<= 0)."""
        return self.bcw + self.bdw

    def as_dict(self) -> dict[str, NDArray[np.float64] | float]:
        """The fields as a plain mapping (e.g. for writing to file)."""
        return {name: getattr(self, name) for name in self.__slots__}


def wave_intensity(
    t_s: ArrayLike,
    p_mmhg: ArrayLike,
    q_ml_s: ArrayLike,
    area_cm2: ArrayLike,
    reference_radius_cm: ArrayLike,
    K: ArrayLike,
    rho: float = 1.055,
    smooth_span: int = WIA_SMOOTH_SPAN,
    periodic_stack: bool = True,
) -> WaveIntensity:
    """Forward/backward compression/decompression wave intensities (numerics §7.3).

    Parameters
    ----------
    t_s : array_like, (n,)
        Sample times; only ``dt = t[1] - t[0]`` is used (the reference labels the 128 QoI
        samples ``linspace(0, 0.85, 128)``, see :func:`model.qoi.qoi_times`). [s]
    p_mmhg : array_like, (..., n)
        Pressure over one period. [mmHg]
    q_ml_s : array_like, (..., n)
        Flow over one period, veins already negated (Q5). [mL/s]
    area_cm2 : array_like, (..., n)
        Lumen area over one period. [cm^2]
    reference_radius_cm : array_like, (...)
        Reference radius of each series (the network's code radii, numerics §9); scalar or
        broadcastable to the leading shape ``(...)`` (it has no time axis). [cm]
    K : array_like, (...)
        Wall stiffness of each series (see :func:`wia_stiffness`); scalar or broadcastable to
        the leading shape. [dyn/cm^2]
    rho : float
        Blood density. [g/cm^3]
    smooth_span : int
        Span of the :func:`matlab_smooth` moving average (20, used as 19); 1 disables it.
    periodic_stack : bool
        Smooth two stacked copies of each period and keep the second, so that the start of
        the period is smoothed with the end of the previous one (the reference's choice);
        False smooths the single period, with shrinking windows at both ends.

    Returns
    -------
    WaveIntensity
        ``fcw, fdw, bcw, bdw`` and the separated changes, each ``(..., n-1)``.

    Raises
    ------
    ValueError
        On mismatched lengths, fewer than two samples, non-increasing ``t``, or non-positive
        area, radius or stiffness.

    Notes
    -----
    The steps, on ``p``, ``q`` and ``A`` separately:

    1. stack two copies (length ``2 n``), smooth with ``smooth_span``, keep samples
       ``n .. 2n-1``;
    2. ``p <- 1333.22 p`` [dyn/cm^2], ``u = q/A`` [cm/s], ``dt = t[1] - t[0]``;
    3. forward differences ``dp_j = p_{j+1} - p_j``, ``du_j = u_{j+1} - u_j``;
    4. ``c_j`` from :func:`wave_speed` at the smoothed ``A_j`` (left end), ``Z_j = rho c_j``;
    5. ``dp± = (dp ± Z du)/2``, ``du± = (du ± dp/Z)/2``;
    6. ``WI± = 0.001 dp± du± / dt^2``;
    7. FCW = WI+ where dp+ > 0, FDW = WI+ where dp+ <= 0, BCW = WI- where dp- > 0,
       BDW = WI- where dp- <= 0, zero elsewhere.

    Step 6 is evaluated as ``WI± = ±0.001 dp±^2 / (Z dt^2)``, which equals ``dp± du±``
    identically (``du± = ±dp±/Z``) and keeps ``WI+ >= 0``, ``WI- <= 0`` exact under
    rounding, where a product of two nearly cancelled differences could take either sign.

    The factor 0.001 converts ``dp du`` from g/s^3 to W/m^2; dividing by ``dt^2`` (the
    reference's convention, as in "intensity per interval squared") gives W m^-2 s^-2,
    conventionally labelled W/m^2. With the reference's ``dt = 0.85/127`` s these magnitudes
    are 1.6 % below those of the true spacing (Q11).

    Examples
    --------
    A pure forward wave (``p = rho c u`` at constant area) has no backward intensity:

    >>> t = np.linspace(0.0, 0.85, 128)
    >>> c = float(wave_speed(np.pi, 1.0, 7.0e5))
    >>> u = 20.0 * np.sin(2 * np.pi * t / 0.85) ** 2
    >>> wia = wave_intensity(t, 10 + 1.055 * c * u / 1333.22, np.pi * u, np.pi, 1.0, 7.0e5)
    >>> bool(np.abs(wia.backward).max() < 1e-9 * wia.forward.max())
    True
    """
    t = np.asarray(t_s, dtype=float)
    p, q, A = np.broadcast_arrays(
        np.asarray(p_mmhg, dtype=float),
        np.asarray(q_ml_s, dtype=float),
        np.asarray(area_cm2, dtype=float),
    )
    if p.ndim == 0:
        raise ValueError("p, q and A must have a time axis (the last)")
    n = p.shape[-1]
    if t.shape != (n,):
        raise ValueError(f"t has shape {t.shape}; expected ({n},) to match the last axis")
    if n < 2:
        raise ValueError("wave intensity needs at least two samples")
    dt = float(t[1] - t[0])
    if not dt > 0:
        raise ValueError(f"t must increase (t[1] - t[0] = {dt!r})")
    r_ref = np.asarray(reference_radius_cm, dtype=float)[..., np.newaxis]
    K = np.asarray(K, dtype=float)[..., np.newaxis]
    for name, value in (("area", A), ("reference radius", r_ref), ("stiffness K", K)):
        if np.any(value <= 0):
            raise ValueError(f"{name} must be positive")

    def smoothed(x: NDArray[np.float64]) -> NDArray[np.float64]:
        width = _compiled_width(smooth_span, n)
        if periodic_stack and width:
            rows = np.ascontiguousarray(x.reshape(-1, n))
            out = np.empty_like(rows)
            _smooth_periodic(rows, width, out)
            return out.reshape(x.shape)
        if periodic_stack:
            return matlab_smooth(np.concatenate([x, x], axis=-1), smooth_span)[..., n:]
        return matlab_smooth(x, smooth_span)

    p = smoothed(p) * DYN_PER_MMHG
    A = smoothed(A)
    u = smoothed(q) / A
    dp = np.diff(p, axis=-1)
    du = np.diff(u, axis=-1)
    c = wave_speed(A[..., :-1], r_ref, K, rho)
    Z = rho * c
    dp_plus = 0.5 * (dp + Z * du)
    dp_minus = 0.5 * (dp - Z * du)
    du_plus = 0.5 * (du + dp / Z)
    du_minus = 0.5 * (du - dp / Z)
    scale = W_PER_M2_PER_CGS / dt**2
    wi_plus = scale * dp_plus**2 / Z
    wi_minus = -scale * dp_minus**2 / Z
    zero = np.zeros_like(wi_plus)
    return WaveIntensity(
        # Written so that a NaN lands in both classes instead of vanishing from both.
        fcw=np.where(dp_plus <= 0, zero, wi_plus),
        fdw=np.where(dp_plus > 0, zero, wi_plus),
        bcw=np.where(dp_minus <= 0, zero, wi_minus),
        bdw=np.where(dp_minus > 0, zero, wi_minus),
        dp_plus=dp_plus,
        dp_minus=dp_minus,
        du_plus=du_plus,
        du_minus=du_minus,
        wave_speed=c,
        pressure=p,
        velocity=u,
        area=A,
        dt=dt,
    )


@njit(cache=True, error_model="numpy", nogil=True)
def _classes_kernel(p, q, A, r_ref, K, rho, scale, width, out):
    """The four wave classes of each row of the series (rows, n), with the arithmetic of
    :func:`wave_intensity` in its order (so the same bits): ``out`` (4, rows, n - 1) holds
    FCW, FDW, BCW, BDW; ``r_ref`` and ``K`` one value a row."""
    rows, n = p.shape
    ps = np.empty((rows, n))
    As = np.empty((rows, n))
    qs = np.empty((rows, n))
    _smooth_periodic(p, width, ps)
    _smooth_periodic(A, width, As)
    _smooth_periodic(q, width, qs)
    for r in range(rows):
        a0 = np.pi * (r_ref[r] * r_ref[r])
        k23 = (2.0 / 3.0) * K[r]
        for j in range(n - 1):
            p0 = ps[r, j] * DYN_PER_MMHG
            p1 = ps[r, j + 1] * DYN_PER_MMHG
            dp = p1 - p0
            du = qs[r, j + 1] / As[r, j + 1] - qs[r, j] / As[r, j]
            c = np.sqrt(k23 * np.sqrt(As[r, j] / a0) / rho)
            z = rho * c
            plus = 0.5 * (dp + z * du)
            minus = 0.5 * (dp - z * du)
            wi_plus = scale * (plus * plus) / z
            wi_minus = -scale * (minus * minus) / z
            out[0, r, j] = 0.0 if plus <= 0 else wi_plus
            out[1, r, j] = 0.0 if plus > 0 else wi_plus
            out[2, r, j] = 0.0 if minus <= 0 else wi_minus
            out[3, r, j] = 0.0 if minus > 0 else wi_minus


def wave_classes(t_s: ArrayLike, p_mmhg: ArrayLike, q_ml_s: ArrayLike, area_cm2: ArrayLike,
                 reference_radius_cm: ArrayLike, K: ArrayLike, rho: float = 1.055,
                 smooth_span: int = WIA_SMOOTH_SPAN) -> tuple[NDArray[np.float64], ...]:
    """FCW, FDW, BCW and BDW of :func:`wave_intensity` (periodic smoothing), each
    ``(..., n - 1)``, in one compiled pass: the same values, bit for bit, without the other
    fields. Arguments as for :func:`wave_intensity`; ``reference_radius_cm`` and ``K``
    broadcast to the series' leading shape. [W/m^2, as wave_intensity]"""
    p, q, A = np.broadcast_arrays(np.asarray(p_mmhg, dtype=float),
                                  np.asarray(q_ml_s, dtype=float),
                                  np.asarray(area_cm2, dtype=float))
    t = np.asarray(t_s, dtype=float)
    n = p.shape[-1] if p.ndim else 0
    width = _compiled_width(smooth_span, n)

    def through_wave_intensity():  # its checks, messages and other paths
        wia = wave_intensity(t_s, p_mmhg, q_ml_s, area_cm2, reference_radius_cm, K, rho,
                             smooth_span)
        return wia.fcw, wia.fdw, wia.bcw, wia.bdw

    if p.ndim == 0 or n < 2 or t.shape != (n,) or not width:
        return through_wave_intensity()
    dt = float(t[1] - t[0])
    lead = p.shape[:-1]
    r_ref = np.broadcast_to(np.asarray(reference_radius_cm, dtype=float), lead).reshape(-1)
    k = np.broadcast_to(np.asarray(K, dtype=float), lead).reshape(-1)
    if not dt > 0 or np.any(A <= 0) or np.any(r_ref <= 0) or np.any(k <= 0):
        return through_wave_intensity()  # raises with wave_intensity's message
    rows = int(np.prod(lead))
    out = np.empty((4, rows, n - 1))
    _classes_kernel(np.ascontiguousarray(p.reshape(rows, n)),
                    np.ascontiguousarray(q.reshape(rows, n)),
                    np.ascontiguousarray(A.reshape(rows, n)), np.ascontiguousarray(r_ref),
                    np.ascontiguousarray(k), float(rho), W_PER_M2_PER_CGS / dt**2, width, out)
    return tuple(out[i].reshape(*lead, n - 1) for i in range(4))


def wia_stiffness(
    params: ModelParameters | Mapping[str, ArrayLike],
    is_vein: ArrayLike,
    settings: Settings | str | None = None,
) -> NDArray[np.float64]:
    """Wall stiffness of each vessel for the WIA wave speed.

    Parameters
    ----------
    params : ModelParameters or mapping
        Model parameters; only ``K_A``, ``K_ST`` and ``K_V`` are read. Mapping values may be
        arrays of shape ``(D,)`` (one per draw). [dyn/cm^2]
    is_vein : array_like of bool, (V,)
        True for the veins (``Network.is_vein``).
    settings : Settings, preset name or None
        ``settings.wia_vein_K`` picks the venous stiffness: ``'K_ST'`` (the ``reference``
        preset, reproducing bug Q22) or ``'K_V'`` (``corrected``). None means the default
        preset.

    Returns
    -------
    ndarray, (V,) or (D, V)
        K_A for the arteries, K_ST or K_V for the veins. [dyn/cm^2]

    Examples
    --------
    >>> from model.params import validate
    >>> wia_stiffness(validate(), [False, True], "reference").tolist()
    [700000.0, 200000.0]
    >>> wia_stiffness(validate(), [False, True], "corrected").tolist()
    [700000.0, 600000.0]
    """
    s = resolve(settings)

    def get(name: str) -> NDArray[np.float64]:
        value = getattr(params, name) if isinstance(params, ModelParameters) else params[name]
        return np.asarray(value, dtype=float)[..., np.newaxis]

    k_vein = get(s.wia_vein_K)
    return np.where(np.asarray(is_vein, dtype=bool), k_vein, get("K_A"))
