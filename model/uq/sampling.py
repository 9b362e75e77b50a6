"""Sampling designs over the Table-2 priors or user bounds (numerics §8.1-8.2).

Three designs over a box of independent uniform inputs:

``sobol`` (default)
    Scrambled Sobol' points (Owen scrambling with a digital shift, ``scipy.stats.qmc``).
``lhs``
    Latin hypercube (one point per stratum of each input, ``scipy.stats.qmc``).
``random``
    Plain i.i.d. uniform Monte Carlo, the reference's design (numerics §8.2).

Every function that draws takes ``seed``: an int, a ``SeedSequence``, a ``Generator`` or None,
turned into a Generator by the one helper :func:`rng_from_seed` (``seed is not None`` is
tested, so seed 0 is a seed; SALib's ``if seed:`` treats it as none).

Training and validation points are drawn from two independent child streams of one
``SeedSequence`` (:func:`training_validation_design`): changing the number of validation
points never moves a training point, and the validation set, plain i.i.d. uniform whatever the
training design, gives an unbiased Monte-Carlo estimate of the surrogate's error under the
prior (numerics §8.6: 1900 training + 100 validation runs).

References
----------
I. M. Sobol', "On the distribution of points in a cube and the approximate evaluation of
integrals", USSR Comput. Math. Math. Phys. 7(4), 86-112 (1967).
https://doi.org/10.1016/0041-5553(67)90144-9

A. B. Owen, "Scrambling Sobol' and Niederreiter-Xing points", J. Complexity 14(4), 466-489
(1998). https://doi.org/10.1006/jcom.1998.0487

M. D. McKay, R. J. Beckman, W. J. Conover, "A comparison of three methods for selecting values
of input variables in the analysis of output from a computer code", Technometrics 21(2),
239-245 (1979). https://doi.org/10.2307/1268522
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .. import params as _params

__all__ = [
    "DESIGNS",
    "Design",
    "check_bounds",
    "parse_bounds",
    "rng_from_seed",
    "sample",
    "scale_unit",
    "training_validation_design",
    "unit_design",
]

#: Design names, default first.
DESIGNS: tuple[str, ...] = ("sobol", "lhs", "random")

SeedLike = int | np.random.SeedSequence | np.random.Generator | None


def rng_from_seed(seed: SeedLike = None) -> np.random.Generator:
    """The one place that turns a seed into a ``numpy.random.Generator``.

    Parameters
    ----------
    seed : int, SeedSequence, Generator or None
        A Generator is returned as is; None gives fresh OS entropy; anything else seeds
        ``numpy.random.default_rng``. ``seed = 0`` is a seed like any other.

    Returns
    -------
    numpy.random.Generator

    Raises
    ------
    TypeError
        For a seed of another type (a float, a bool, a string).

    Examples
    --------
    >>> bool(rng_from_seed(0).random() == rng_from_seed(0).random())
    True
    """
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is not None and (isinstance(seed, bool) or
                             not isinstance(seed, int | np.integer | np.random.SeedSequence)):
        raise TypeError(f"seed must be an int, SeedSequence, Generator or None, not {seed!r}")
    return np.random.default_rng(seed)


def unit_design(n: int, d: int, design: str = "sobol", seed: SeedLike = None
                ) -> NDArray[np.float64]:
    """``n`` points of a design on the unit cube ``[0, 1)^d``.

    Parameters
    ----------
    n : int
        Number of points (> 0).
    d : int
        Dimension (> 0).
    design : {'sobol', 'lhs', 'random'}
        See the module docstring.
    seed : int, SeedSequence, Generator or None
        See :func:`rng_from_seed`.

    Returns
    -------
    ndarray, (n, d)

    Raises
    ------
    ValueError
        For an unknown design or non-positive ``n`` or ``d``.

    Notes
    -----
    Sobol' nets are balanced only for ``n`` a power of two. For other ``n`` (the study's 1900)
    the design is the first ``n`` points of the scrambled ``2^ceil(log2 n)``-point sequence,
    the same points ``Sobol.random(n)`` gives, without its balance warning.

    Examples
    --------
    >>> u = unit_design(8, 2, "lhs", seed=1)
    >>> sorted(np.floor(u[:, 0] * 8).astype(int).tolist())  # one point per stratum
    [0, 1, 2, 3, 4, 5, 6, 7]
    """
    if design not in DESIGNS:
        raise ValueError(f"unknown design {design!r}; choose one of {', '.join(DESIGNS)}")
    for name, value in (("n", n), ("d", d)):
        if isinstance(value, bool) or int(value) != value or value < 1:
            raise ValueError(f"{name} = {value!r} must be a positive integer")
    n, d = int(n), int(d)
    rng = rng_from_seed(seed)
    if design != "random":
        from scipy.stats import qmc  # imported here: scipy.stats takes ~0.5 s to import

    if design == "sobol":
        engine = qmc.Sobol(d, scramble=True, rng=rng)
        return engine.random_base2(max(0, math.ceil(math.log2(n))))[:n]
    if design == "lhs":
        return qmc.LatinHypercube(d, rng=rng).random(n)
    return rng.random((n, d))


def check_bounds(
    bounds: Mapping[str, tuple[float, float]] | None = None,
    *,
    allow_outside_prior: bool = False,
    min_root_radius: float | None = 0.293,
) -> dict[str, tuple[float, float]]:
    """Complete and check sampling bounds: the Table-2 prior with some inputs overridden.

    Parameters
    ----------
    bounds : mapping name -> (lower, upper), optional
        Bounds of some of the eight parameters (units of :data:`model.params.PARAMETERS`);
        the others keep their prior.
    allow_outside_prior : bool
        By default user bounds must lie inside the prior (the surrogate is defined on it and
        the model was validated there). True accepts any bounds whose both ends pass
        :func:`model.params.check_physical` (positive stiffnesses and ratios, 0 < alpha,
        beta < 1, r_min below the smallest tree root radius).
    min_root_radius : float or None
        Smallest structured-tree root radius of the network, the limit for ``r_min``. [cm]

    Returns
    -------
    dict name -> (lower, upper)
        All eight parameters, in :data:`model.params.NAMES` order, then any boundary inputs
        given (:data:`model.boundary.BOUNDARY_NAMES`: cardiac output and mean left-atrial
        pressure become uncertain inputs of the design).

    Raises
    ------
    ParameterError
        Naming the parameter: unknown name, non-numeric, non-finite, empty (lower == upper) or
        inverted (lower > upper) interval, outside the prior or physically impossible.

    Examples
    --------
    >>> check_bounds({"alpha": (0.85, 0.9)})["alpha"]
    (0.85, 0.9)
    """
    from .. import boundary as _boundary

    out = _params.bounds()
    extra: dict[str, tuple[float, float]] = {}
    for name, pair in (bounds or {}).items():
        # a boundary input becomes one more uncertain input of the design
        is_boundary = name in _boundary.BOUNDARY_SPECS
        if not is_boundary and name not in _params.SPECS:
            raise _params.ParameterError(
                f"unknown parameter {name!r} in bounds; valid names: "
                f"{', '.join((*_params.NAMES, *_boundary.BOUNDARY_NAMES))}")
        try:
            lo, hi = (float(v) for v in pair)
        except (TypeError, ValueError):
            raise _params.ParameterError(
                f"bounds of {name} = {pair!r} must be two numbers (lower, upper)") from None
        for end, value in (("lower", lo), ("upper", hi)):
            try:
                if is_boundary:  # its prior is checked here too
                    _boundary.validate_boundary({name: value},
                                                allow_outside_prior=allow_outside_prior)
                else:
                    _params.check_physical(name, value, min_root_radius)
            except _params.ParameterError as exc:
                raise _params.ParameterError(f"{end} bound of {name}: {exc}") from None
        if not lo < hi:
            kind = "empty" if lo == hi else "inverted"
            raise _params.ParameterError(
                f"bounds of {name} = [{lo:g}, {hi:g}] are {kind}: lower must be below upper")
        if is_boundary:
            extra[name] = (lo, hi)
            continue
        spec = _params.SPECS[name]
        if not allow_outside_prior and not (spec.lower <= lo and hi <= spec.upper):
            raise _params.ParameterError(
                f"bounds of {name} = [{lo:g}, {hi:g}] leave its prior range "
                f"[{spec.lower:g}, {spec.upper:g}] (pass allow_outside_prior=True / "
                "--allow-outside-prior to explore outside it)")
        out[name] = (lo, hi)
    out.update((k, extra[k]) for k in _boundary.BOUNDARY_NAMES if k in extra)
    return out


def parse_bounds(items: Sequence[str]) -> dict[str, tuple[float, float]]:
    """Parse ``NAME=LO:HI`` strings from a command line (not yet checked: see
    :func:`check_bounds`).

    Raises
    ------
    ParameterError
        For a malformed item, an unknown name, a repeated name or a non-number.

    Examples
    --------
    >>> parse_bounds(["alpha=0.85:0.9", "r_min=1e-3:5e-3"])
    {'alpha': (0.85, 0.9), 'r_min': (0.001, 0.005)}
    """
    out: dict[str, tuple[float, float]] = {}
    for item in items:
        name, eq, text = item.partition("=")
        name = name.strip()
        lo_text, colon, hi_text = text.partition(":")
        if not eq or not colon:
            raise _params.ParameterError(
                f"expected NAME=LO:HI, got {item!r}; names: {', '.join(_params.NAMES)}")
        from ..boundary import BOUNDARY_NAMES

        if name not in _params.SPECS and name not in BOUNDARY_NAMES:
            raise _params.ParameterError(
                f"unknown parameter {name!r} in bounds; valid names: "
                f"{', '.join((*_params.NAMES, *BOUNDARY_NAMES))}")
        if name in out:
            raise _params.ParameterError(f"bounds of {name} given twice")
        try:
            out[name] = (float(lo_text), float(hi_text))
        except ValueError:
            raise _params.ParameterError(
                f"bounds of {name} = {text!r} must be two numbers LO:HI") from None
    return out


def scale_unit(u: NDArray[np.float64], bounds: Mapping[str, tuple[float, float]]
               ) -> NDArray[np.float64]:
    """Map unit-cube points to the box: ``theta = lower + u (upper - lower)`` (numerics §8.2).

    Parameters
    ----------
    u : ndarray, (n, d)
        Points in ``[0, 1)^d``; columns in the order of ``bounds``.
    bounds : mapping name -> (lower, upper)

    Returns
    -------
    ndarray, (n, d)
    """
    lo = np.array([b[0] for b in bounds.values()], dtype=float)
    hi = np.array([b[1] for b in bounds.values()], dtype=float)
    u = np.asarray(u, dtype=float)
    if u.ndim != 2 or u.shape[1] != lo.size:
        raise ValueError(f"u has shape {u.shape}; expected (n, {lo.size})")
    return lo + u * (hi - lo)


def sample(
    n: int,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    design: str = "sobol",
    seed: SeedLike = None,
) -> NDArray[np.float64]:
    """``n`` points of a design over ``bounds`` (default: the Table-2 prior).

    Parameters
    ----------
    n : int
        Number of points.
    bounds : mapping name -> (lower, upper), optional
        Box to sample, columns in its order (checked and completed by :func:`check_bounds`
        when given; default :func:`model.params.bounds`).
    design : {'sobol', 'lhs', 'random'}
    seed : int, SeedSequence, Generator or None

    Returns
    -------
    ndarray, (n, 8)
        Parameter values in :data:`model.params.NAMES` order. [units of PARAMETERS]

    Examples
    --------
    >>> X = sample(4, {"alpha": (0.85, 0.9)}, seed=0)
    >>> X.shape, bool(np.all((X[:, 3] >= 0.85) & (X[:, 3] < 0.9)))
    ((4, 8), True)
    """
    box = check_bounds(bounds)
    return scale_unit(unit_design(n, len(box), design, seed), box)


@dataclass(frozen=True, slots=True)
class Design:
    """A training design plus an independent validation set.

    Attributes
    ----------
    X : ndarray, (n_training + n_validation, d)
        Training rows first, then validation rows. [units of PARAMETERS]
    names : tuple of str
        Column names.
    bounds : dict name -> (lower, upper)
    design : str
        Training design name; validation rows are always ``'random'``.
    seed : int
        Entropy of the root ``SeedSequence`` (drawn from the OS when no seed was given), so
        the design can be regenerated.
    n_training, n_validation : int
    """

    X: NDArray[np.float64]
    names: tuple[str, ...]
    bounds: dict[str, tuple[float, float]]
    design: str
    seed: int
    n_training: int
    n_validation: int

    @property
    def training(self) -> NDArray[np.float64]:
        """The training rows."""
        return self.X[: self.n_training]

    @property
    def validation(self) -> NDArray[np.float64]:
        """The validation rows."""
        return self.X[self.n_training:]


def training_validation_design(
    n_training: int,
    n_validation: int = 0,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    design: str = "sobol",
    seed: int | None = 0,
) -> Design:
    """Training points of ``design`` plus validation points from an independent stream.

    Parameters
    ----------
    n_training : int
        Training points (> 0).
    n_validation : int
        Validation points (>= 0), plain i.i.d. uniform.
    bounds : mapping name -> (lower, upper), optional
        Already-checked bounds of all parameters (see :func:`check_bounds`); default the prior.
    design : {'sobol', 'lhs', 'random'}
        Training design.
    seed : int or None
        Root seed; None draws fresh entropy (recorded in the result).

    Returns
    -------
    Design

    Notes
    -----
    ``SeedSequence(seed).spawn(2)`` gives the two streams: child 0 drives the training design,
    child 1 the validation points. The children are statistically independent, and each is
    unaffected by the size of the other set.

    Examples
    --------
    >>> a = training_validation_design(16, 4, seed=0)
    >>> b = training_validation_design(16, 8, seed=0)
    >>> bool(np.array_equal(a.training, b.training)), bool(np.array_equal(a.validation,
    ...                                                                   b.validation[:4]))
    (True, True)
    """
    if isinstance(n_validation, bool) or int(n_validation) != n_validation or n_validation < 0:
        raise ValueError(f"n_validation = {n_validation!r} must be a non-negative integer")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer)):
        raise TypeError(f"seed must be an int or None, not {seed!r}")
    box = dict(bounds) if bounds is not None else _params.bounds()
    root = np.random.SeedSequence(seed)
    train_ss, valid_ss = root.spawn(2)
    X_train = scale_unit(unit_design(n_training, len(box), design, train_ss), box)
    parts = [X_train]
    if n_validation:
        parts.append(scale_unit(unit_design(int(n_validation), len(box), "random", valid_ss),
                                box))
    return Design(np.concatenate(parts), tuple(box), box, design, int(root.entropy),
                  int(n_training), int(n_validation))
