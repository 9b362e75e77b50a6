"""Numerical settings: one switch per quirk of the reference implementation (numerics §10, §12).

Two presets bundle them:

``reference``
    Reproduces the published implementation, quirks included, so that its outputs
    (``tests/data``) are matched.
``corrected`` (default)
    Fixes the quirks that are errors (numerics §0): physical tree frequencies (Q1), the
    consistent left-atrial area law (Q2), one momentum-flux factor everywhere (Q3), exact
    vessel lengths (Q4), the paper's Table-1 geometry (Q6), Pries' viscosity constant (Q7),
    true Bessel functions (Q8), convolution memory from the first period (Q9), and the right
    stiffness in post-processing (Q19, Q22).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Literal

PRESETS = ("corrected", "reference")
DEFAULT_PRESET = "corrected"


@dataclass(frozen=True, slots=True)
class Settings:
    """Switches and resolution of one model evaluation.

    Parameters
    ----------
    tree_omega : {'nondimensional', 'physical'}
        Q1. Frequencies at which the structured tree is evaluated: ``2 pi k / 8.5`` used as
        rad/s (reference) or the true harmonics ``2 pi k / 0.85`` rad/s.
    la_area_law : {'legacy_inverse', 'consistent'}
        Q2. Area imposed at the left-atrial outlet: inverse of the legacy law
        ``A0/(1 - P/fr)^2`` (reference) or of the solver's own law ``A0 (1 + P/fr)^2``.
    la_half_step : {'old_sample', 'average'}
        Half-step LA area: from the old-time sample (reference) or the mean of the two.
    matching : {'ghost', 'characteristic'}
        Boundary values at a terminal artery-vein pair (numerics §3.6): the ghost-point LW
        corrector solved with the tree relations at n+1/2 and n+1 (reference), or the
        upwind outgoing characteristic of each vessel with the tree relations at n+1
        (corrected). The ghost-point system loses its root for stiff veins behind compliant
        trees (low K_ST with high K_V in the paper geometry, ~15 % of prior samples); the
        characteristic form is monotone and always solvable, and changes the nominal
        solution by at most 0.006 mmHg RMS.
    ghost_flux_factor : float
        Q3. Momentum-flux factor at junction/matching ghost points: 1.0 (reference) or
        (gamma+2)/(gamma+1) = 1.1 as in the interior.
    grid : {'floor', 'exact_length'}
        Q4. ``N = floor(10 L)`` nodes at h = 0.1 cm (reference) or h = L/N with
        ``N = round(L/h0)`` so that the simulated length is exact.
    geometry : {'code', 'paper'}
        Q6. Vessel table: the reference code's (``reference`` network) or the paper's Table 1.
    viscosity_exp_coeff : float
        Q7. Coefficient of the first exponential of the in-vivo viscosity law: 0.17
        (reference) or Pries' 0.085.
    viscosity_constants : {'float32', 'float64'}
        Precision of the viscosity-law constants (the reference stores them in float32).
    womersley : {'approx', 'bessel'}
        Q8. Womersley factor: blended small/large-argument approximations or Bessel J0/J1.
    first_period_memory : bool
        Q9. Use the convolution history during the first period.
    micro_tree_K : {'K_V', 'K_ST'}
        Q19. Stiffness of the distal trees in post-processing.
    wia_vein_K : {'K_ST', 'K_V'}
        Q22. Stiffness in the venous wave speed of wave-intensity analysis.
    qoi_location : {'mid', 'proximal', 'distal'}
        Location whose series feed the proximal quantities of interest (numerics §5.3).
    initial_state : {'rest', 'steady', 'periodic'}
        State at t = 0: the reference's rest state (A = A0, Q = 10 mL/s everywhere, tree
        history P = 0), the steady (mean-flow) solution of the network with the tree
        history filled with it, which removes the slow filling transient, or that plus the
        periodic solution of the network linearised about it (frequency domain,
        :mod:`model.linear_network`), with the tree history over the last period, which
        removes most of the pulse's start-up transient.
    period_extrapolation : bool
        Accelerate periodic convergence: when two consecutive period-to-period changes of
        the MPA inlet pressure are one geometric mode with ratio lambda
        (:func:`model.solver.single_mode_ratio`), jump the whole state (vessel A, Q, tree
        pressure history) to x + lambda/(1 - lambda) (x - x_prev). The next period is
        compared with the extrapolated MPA pressure p + lambda/(1 - lambda) (p - p_prev)
        by the same criterion; if the jump missed, the test resumes on consecutive periods.
    output_extra_period : bool
        Simulate one more period after the convergence test passes and output it (the
        reference's behaviour, Q10) instead of outputting the period that passed.
    points_per_cm : float
        Grid resolution of the 1D vessels. [1/cm]
    steps_per_period : int
        Time steps per cardiac period.
    convergence_tol_mmhg2 : float
        Periodic convergence: stop when the sum over the 512 samples of the squared change of
        MPA inlet pressure between consecutive periods is below this: 1.0 in the reference
        (Q10), 0.05 in corrected (RMS change 0.01 mmHg), tight enough that the volume drift
        of the output period leaves mean inflow and venous return equal to 0.1 %. [mmHg^2]
    max_periods : int
        Give up (with an error) after this many periods without convergence.
    """

    tree_omega: Literal["nondimensional", "physical"] = "physical"
    la_area_law: Literal["legacy_inverse", "consistent"] = "consistent"
    la_half_step: Literal["old_sample", "average"] = "average"
    matching: Literal["ghost", "characteristic"] = "characteristic"
    ghost_flux_factor: float = 1.1
    grid: Literal["floor", "exact_length"] = "exact_length"
    geometry: Literal["code", "paper"] = "paper"
    viscosity_exp_coeff: float = 0.085
    viscosity_constants: Literal["float32", "float64"] = "float64"
    womersley: Literal["approx", "bessel"] = "bessel"
    first_period_memory: bool = True
    micro_tree_K: Literal["K_V", "K_ST"] = "K_ST"
    wia_vein_K: Literal["K_ST", "K_V"] = "K_V"
    qoi_location: Literal["mid", "proximal", "distal"] = "mid"
    initial_state: Literal["rest", "steady", "periodic"] = "periodic"
    period_extrapolation: bool = True
    output_extra_period: bool = False
    points_per_cm: float = 10.0
    steps_per_period: int = 8192
    convergence_tol_mmhg2: float = 0.05
    max_periods: int = 40

    def __post_init__(self) -> None:
        choices = {
            "tree_omega": ("nondimensional", "physical"),
            "la_area_law": ("legacy_inverse", "consistent"),
            "la_half_step": ("old_sample", "average"),
            "matching": ("ghost", "characteristic"),
            "grid": ("floor", "exact_length"),
            "geometry": ("code", "paper"),
            "viscosity_constants": ("float32", "float64"),
            "womersley": ("approx", "bessel"),
            "micro_tree_K": ("K_V", "K_ST"),
            "wia_vein_K": ("K_ST", "K_V"),
            "qoi_location": ("mid", "proximal", "distal"),
            "initial_state": ("rest", "steady", "periodic"),
        }
        for name, allowed in choices.items():
            value = getattr(self, name)
            if value not in allowed:
                raise ValueError(f"setting {name} = {value!r} must be one of {allowed}")
        if not self.points_per_cm > 0:
            raise ValueError(f"setting points_per_cm = {self.points_per_cm!r} must be positive")
        if self.steps_per_period < 512 or self.steps_per_period % 512:
            raise ValueError(
                f"setting steps_per_period = {self.steps_per_period!r} must be a positive "
                "multiple of 512"
            )
        if not self.convergence_tol_mmhg2 > 0:
            raise ValueError("setting convergence_tol_mmhg2 must be positive")
        if self.max_periods < 2:
            raise ValueError("setting max_periods must be at least 2")

    @property
    def network(self) -> str:
        """Name of the vessel table in ``assets/networks`` used by these settings."""
        return "paper" if self.geometry == "paper" else "reference"

    def as_dict(self) -> dict:
        return asdict(self)

    def replace(self, **changes) -> Settings:
        return replace(self, **changes)


_REFERENCE = Settings(
    tree_omega="nondimensional",
    la_area_law="legacy_inverse",
    la_half_step="old_sample",
    matching="ghost",
    ghost_flux_factor=1.0,
    grid="floor",
    geometry="code",
    viscosity_exp_coeff=0.17,
    viscosity_constants="float32",
    womersley="approx",
    first_period_memory=False,
    micro_tree_K="K_V",
    wia_vein_K="K_ST",
    initial_state="rest",
    convergence_tol_mmhg2=1.0,
    period_extrapolation=False,
    output_extra_period=True,
)
_CORRECTED = Settings()


def preset(name: str = DEFAULT_PRESET, **overrides) -> Settings:
    """Settings of a named preset, optionally with some fields overridden.

    Raises
    ------
    ValueError
        For an unknown preset or setting name.
    """
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    base = _REFERENCE if name == "reference" else _CORRECTED
    known = {f.name for f in fields(Settings)}
    unknown = set(overrides) - known
    if unknown:
        raise ValueError(f"unknown setting(s) {sorted(unknown)}; valid: {sorted(known)}")
    return replace(base, **overrides)


def resolve(settings: Settings | str | None) -> Settings:
    """Accept a Settings object, a preset name or None (the default preset)."""
    if settings is None:
        return preset()
    if isinstance(settings, str):
        return preset(settings)
    if isinstance(settings, Settings):
        return settings
    raise TypeError(f"settings must be a Settings, a preset name or None, not {type(settings)}")
