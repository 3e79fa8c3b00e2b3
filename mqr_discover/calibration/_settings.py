"""The settings of a calibration: what to fit, within which bounds, and how hard to look."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from reference_model import DEFAULT_MOBILITY, InputError, RollerParameters, SimulationSettings

#: Default bounds of each mobility [1/(N m s)]: 0.25–4 times the common value 5e13.
MOBILITY_BOUNDS = (0.25 * DEFAULT_MOBILITY, 4 * DEFAULT_MOBILITY)
#: Default bounds of the field magnitude B0 when it is fitted [T].
FIELD_BOUNDS_T = (8e-3, 14e-3)


@dataclass(frozen=True)
class CalibrationSettings:
    """What to fit and how hard to look.

    Attributes
    ----------
    mu_r_bounds, mu_perp_bounds, mu_t_bounds : tuple of float
        Bounds of each mobility [1/(N m s)]; equal bounds fix it at that value.
    fit_field : bool
        Also fit the field magnitude B0, within ``field_bounds_T``.
    field_bounds_T : tuple of float
        Bounds of B0 [T].
    base : RollerParameters
        Radius, and the field when it is not fitted.
    log_uniform_moment : bool
        Draw ‖m0‖ log-uniformly instead of uniformly (the moment distribution of the campaign).
    orientation : str
        How the campaign draws the moment's direction (``sphere`` | ``angles``,
        :class:`~reference_model.CampaignDesign`).
    n_per_frequency : int
        Simulated rollers per frequency in the fixed set of the search.
    n_sobol : int
        Points of the global Sobol stage (rounded up to a power of 2).
    n_starts : int
        Local refinements, each from one of the best distinct Sobol points.
    local_evaluations : int
        Evaluations per local refinement.
    profile_points : int
        Profile grid points across each parameter's bounds (plus up to 2 near the best point).
    profile_evaluations : int
        Evaluations per profile point (the other parameters re-optimised).
    slice_points : int
        Points per slice along an eigen-direction.
    fisher_step : float
        Finite-difference step of the Fisher information [natural-log units].
    polish_n_per_frequency : int
        Rollers per frequency of the larger fixed set on which the best point is refined last
        (its estimate is then less fitted to the noise of the search's rollers); 0 skips it.
    polish_evaluations : int
        Evaluations of that refinement.
    check_n_per_frequency : int
        Fresh rollers per frequency in the final check.
    dt_factor : int
        The final check also runs at dt / dt_factor.
    seed : int
        Seed of the search's rollers and of the Sobol scrambling.
    check_seed : int or None
        Seed of the fresh rollers of the check (default ``seed + 1``).
    simulation : SimulationSettings
        Scheme, dt [s], duration [s], label rule.
    n_threads : int or None
        Worker threads (default all cores); results do not depend on it.
    simplex_size : float
        First Nelder–Mead simplex of the search's refinements, as a fraction of the box.
    profile_simplex_size : float
        The same for the re-optimisation at each profile point.
    polish_simplex_size : float
        The same for the polish on the larger set (small: it starts at the best point).
    """

    mu_r_bounds: tuple[float, float] = MOBILITY_BOUNDS
    mu_perp_bounds: tuple[float, float] = MOBILITY_BOUNDS
    mu_t_bounds: tuple[float, float] = MOBILITY_BOUNDS
    fit_field: bool = False
    field_bounds_T: tuple[float, float] = FIELD_BOUNDS_T
    base: RollerParameters = field(default_factory=RollerParameters)
    log_uniform_moment: bool = False
    orientation: str = "sphere"
    n_per_frequency: int = 2000
    n_sobol: int = 64
    n_starts: int = 2
    local_evaluations: int = 50
    profile_points: int = 7
    profile_evaluations: int = 6
    slice_points: int = 7
    fisher_step: float = 0.1
    polish_n_per_frequency: int = 8000
    polish_evaluations: int = 20
    check_n_per_frequency: int = 10_000
    dt_factor: int = 4
    seed: int = 0
    check_seed: int | None = None
    simulation: SimulationSettings = field(default_factory=SimulationSettings)
    n_threads: int | None = None
    simplex_size: float = 0.1
    profile_simplex_size: float = 0.05
    polish_simplex_size: float = 0.03

    def __post_init__(self) -> None:
        for name in ("n_per_frequency", "n_sobol", "n_starts", "check_n_per_frequency"):
            if getattr(self, name) < 1:
                raise InputError(f"{name} must be >= 1")
        if self.polish_n_per_frequency < 0 or self.polish_evaluations < 0:
            raise InputError("polish_n_per_frequency and polish_evaluations must be >= 0")
        if self.local_evaluations < 0 or self.profile_evaluations < 1:
            raise InputError("local_evaluations must be >= 0 and profile_evaluations >= 1")
        if self.profile_points < 3 or self.slice_points < 3:
            raise InputError("profile_points and slice_points must be >= 3")
        if not (math.isfinite(self.fisher_step) and self.fisher_step > 0):
            raise InputError("fisher_step must be positive")
        for name in ("simplex_size", "profile_simplex_size", "polish_simplex_size"):
            if not 0 < getattr(self, name) <= 1:
                raise InputError(f"{name} must be in (0, 1], got {getattr(self, name)!r}")
        if self.dt_factor < 2:
            raise InputError("dt_factor must be >= 2")
        for name in ("mu_r_bounds", "mu_perp_bounds", "mu_t_bounds", "field_bounds_T"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
                raise InputError(f"{name} must satisfy 0 < low <= high, got {lo}, {hi}")
        if self.check_seed is not None and self.check_seed == self.seed:
            raise InputError("check_seed must differ from seed (the check needs fresh rollers)")

    @property
    def fresh_seed(self) -> int:
        """Seed of the final check's rollers."""
        return self.seed + 1 if self.check_seed is None else self.check_seed

    @property
    def bounds(self) -> dict[str, tuple[float, float]]:
        """Bounds of every parameter the calibration may fit (SI); equal bounds fix one."""
        bounds = {
            "mu_r": self.mu_r_bounds,
            "mu_perp": self.mu_perp_bounds,
            "mu_t": self.mu_t_bounds,
        }
        if self.fit_field:
            bounds["field_T"] = self.field_bounds_T
        return bounds
