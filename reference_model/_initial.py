"""Initial conditions of a batch of rollers, and the paper's random campaign."""

from __future__ import annotations

import collections
import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._errors import InputError
from ._parameters import DEFAULT_FIELD_T, RollerParameters
from ._schema import MT_PER_T

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


#: Largest |psi| accepted [deg]: float64 holds such an angle to 1e-10 deg, far finer than
#: anything it changes (1e300 deg has no direction left at all).
MAX_ANGLE_DEG = 1e6


@dataclass(frozen=True, eq=False)
class InitialConditions:
    """Initial state of N independent rollers, in the units of the file contract (``reference_model._schema``).

    These values are canonical: files store them as they are and the simulation converts them to
    SI, so a batch written to ``rollers.parquet`` and read back simulates bit for bit the same.

    Attributes
    ----------
    roller_id : ndarray of int64, shape (N,)
        Identifiers, kept through simulation and files.
    frequency_hz : ndarray, shape (N,)
        Rotation frequency f of the clockwise field [Hz]; 0 is a static field along +x.
    field_mT : ndarray, shape (N,)
        Field magnitude B0 [mT].
    m0_Am2 : ndarray, shape (N, 3)
        Initial permanent magnetic moment [A m²].
    v0_um_s : ndarray, shape (N,)
        Initial speed of the electric (Quincke) velocity ‖v_e‖ [µm/s], conserved.
    psi_deg : ndarray, shape (N,)
        Initial direction of v_e, counter-clockwise from +x [deg].
    """

    roller_id: IntArray
    frequency_hz: FloatArray
    field_mT: FloatArray
    m0_Am2: FloatArray
    v0_um_s: FloatArray
    psi_deg: FloatArray

    def __post_init__(self) -> None:
        n = len(self.roller_id)
        for name in ("frequency_hz", "field_mT", "v0_um_s", "psi_deg"):
            if getattr(self, name).shape != (n,):
                raise InputError(f"{name} must have shape ({n},), got {getattr(self, name).shape}")
        if self.m0_Am2.shape != (n, 3):
            raise InputError(f"m0_Am2 must have shape ({n}, 3), got {self.m0_Am2.shape}")
        for name in ("frequency_hz", "field_mT", "m0_Am2", "v0_um_s", "psi_deg"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise InputError(f"{name} has non-finite values")
        if np.any(self.frequency_hz < 0):
            raise InputError("frequency_hz must be >= 0 (the field turns clockwise)")
        if np.any(self.field_mT < 0):
            raise InputError("field_mT must be >= 0")
        if np.any(self.v0_um_s <= 0):
            raise InputError("v0_um_s must be > 0 (it sets the direction of the polarization)")
        if np.any(np.abs(self.psi_deg) > MAX_ANGLE_DEG):
            worst = self.psi_deg[np.argmax(np.abs(self.psi_deg))]
            raise InputError(
                f"psi_deg must be within ±{MAX_ANGLE_DEG:.0e} deg, got {worst:g} (beyond, "
                "float64 cannot tell the direction: 1e17 deg is known to within 16 deg)"
            )
        if len(np.unique(self.roller_id)) != n:
            raise InputError("roller_id values must be unique")

    @classmethod
    def from_arrays(
        cls,
        *,
        frequency_hz: ArrayLike,
        m0_Am2: ArrayLike,
        v0_um_s: ArrayLike,
        psi_deg: ArrayLike,
        field_mT: ArrayLike | None = None,
        roller_id: ArrayLike | None = None,
        params: RollerParameters | None = None,
    ) -> InitialConditions:
        """Build validated initial conditions, broadcasting scalars.

        ``field_mT`` defaults to ``params.field_T`` if set, else the paper's 11.2 mT;
        ``roller_id`` to 0, 1, …, N-1.
        """
        m0 = np.atleast_2d(np.asarray(m0_Am2, dtype=np.float64))
        n = m0.shape[0]

        def column(values: ArrayLike) -> FloatArray:
            return np.ascontiguousarray(np.broadcast_to(np.asarray(values, np.float64), (n,)))

        if field_mT is None:
            field_mT = (params or RollerParameters()).default_field_mT
        ids = np.arange(n, dtype=np.int64) if roller_id is None else roller_id
        return cls(
            roller_id=np.asarray(ids, dtype=np.int64).reshape(n),
            frequency_hz=column(frequency_hz),
            field_mT=column(field_mT),
            m0_Am2=np.ascontiguousarray(m0),
            v0_um_s=column(v0_um_s),
            psi_deg=column(psi_deg),
        )

    def __len__(self) -> int:
        return len(self.roller_id)

    def take(self, index: ArrayLike | slice) -> InitialConditions:
        """The rollers at positions ``index`` (a slice, an integer or a boolean array)."""
        if not isinstance(index, slice):
            index = np.asarray(index)
        return InitialConditions(
            roller_id=self.roller_id[index],
            frequency_hz=self.frequency_hz[index],
            field_mT=self.field_mT[index],
            m0_Am2=self.m0_Am2[index],
            v0_um_s=self.v0_um_s[index],
            psi_deg=self.psi_deg[index],
        )

    def perturbed(self, relative: float, seed: int | np.random.SeedSequence) -> InitialConditions:
        """A copy with each initial value changed by a relative amount of order ``relative``.

        m0 components and v0 are multiplied by (1 + relative ε), ψ moves by relative ε × 360°,
        with ε standard normal; frequency and field are kept. For label-robustness checks.
        """
        rng = np.random.default_rng(seed)
        n = len(self)
        return dataclasses.replace(
            self,
            m0_Am2=self.m0_Am2 * (1.0 + relative * rng.standard_normal((n, 3))),
            v0_um_s=self.v0_um_s * (1.0 + relative * rng.standard_normal(n)),
            psi_deg=self.psi_deg + 360.0 * relative * rng.standard_normal(n),
        )

    @staticmethod
    def concatenate(parts: Sequence[InitialConditions]) -> InitialConditions:
        """Join batches in order."""
        return InitialConditions(
            roller_id=np.concatenate([p.roller_id for p in parts]),
            frequency_hz=np.concatenate([p.frequency_hz for p in parts]),
            field_mT=np.concatenate([p.field_mT for p in parts]),
            m0_Am2=np.concatenate([p.m0_Am2 for p in parts]),
            v0_um_s=np.concatenate([p.v0_um_s for p in parts]),
            psi_deg=np.concatenate([p.psi_deg for p in parts]),
        )


#: How a campaign draws the moment's direction (``CampaignDesign.orientation``): ``sphere``,
#: uniform on the sphere (sin elevation uniform in [-1, 1]); ``angles``, azimuth and elevation
#: angle each uniform (elevation in [-90°, 90°]), which puts more moments near the poles.
ORIENTATIONS = ("sphere", "angles")

#: Most rollers in one campaign: 10^9 rollers take hours and their table about 100 GB.
MAX_CAMPAIGN_ROLLERS = 10**9


@dataclass(frozen=True)
class CampaignDesign:
    """Distribution of the random initial conditions of a campaign (paper, Section IV).

    Attributes
    ----------
    frequencies_hz : tuple of float
        Field frequencies [Hz]; ``n_per_frequency`` rollers each.
    n_per_frequency : int
        Rollers per frequency and per field magnitude.
    fields_mT : tuple of float
        Field magnitudes B0 [T]; every frequency is run at each (one value in the paper).
    speed_range_um_s : tuple of float
        v0 is uniform in this range [m/s] (paper: 20–200 µm/s).
    moment_range_Am2 : tuple of float
        ‖m0‖ is uniform (or log-uniform) in this range [A m²] (paper: 3e-13–3e-11).
    log_uniform_moment : bool
        Draw ‖m0‖ log-uniformly instead of uniformly.
    orientation : str
        How the moment's direction is drawn (``ORIENTATIONS``): ``sphere`` (default),
        uniform on the sphere; ``angles``, azimuth and elevation uniform in angle. The paper
        says "a random orientation" and does not say which.

    The azimuth is uniform in both, and ψ uniform in [0°, 360°).
    """

    frequencies_hz: tuple[float, ...] = (0.2, 0.26, 0.46, 0.6, 0.86, 1.0, 1.5, 2.0, 2.5, 2.75)
    n_per_frequency: int = 10_000
    fields_mT: tuple[float, ...] = (DEFAULT_FIELD_T * MT_PER_T,)
    speed_range_um_s: tuple[float, float] = (20.0, 200.0)
    moment_range_Am2: tuple[float, float] = (3e-13, 3e-11)
    log_uniform_moment: bool = False
    orientation: str = "sphere"

    def __post_init__(self) -> None:
        if not self.frequencies_hz or any(f < 0 for f in self.frequencies_hz):
            raise InputError("frequencies_hz must be a non-empty list of values >= 0")
        if not self.fields_mT or any(b < 0 for b in self.fields_mT):
            raise InputError("fields_mT must be a non-empty list of values >= 0")
        for name, values, more in (
            ("frequencies_hz", self.frequencies_hz, "n_per_frequency"),
            ("fields_mT", self.fields_mT, "n_per_frequency"),
        ):
            twice = sorted(v for v, n in collections.Counter(values).items() if n > 1)
            if twice:  # one block drawn twice: its counts would be listed twice
                raise InputError(
                    f"{name} lists {', '.join(f'{v:g}' for v in twice)} more than once: give "
                    f"each value once (for more rollers per block, raise {more})"
                )
        if self.n_per_frequency < 1:
            raise InputError("n_per_frequency must be >= 1")
        if self.n_rollers > MAX_CAMPAIGN_ROLLERS:
            raise InputError(
                f"the campaign has {self.n_rollers:.3g} rollers, more than the "
                f"{MAX_CAMPAIGN_ROLLERS:.0e} one run can simulate; split it over seeds"
            )
        lo, hi = self.speed_range_um_s
        if not 0 < lo <= hi:
            raise InputError("speed_range_um_s must satisfy 0 < low <= high")
        lo, hi = self.moment_range_Am2
        if not 0 < lo <= hi:
            raise InputError("moment_range_Am2 must satisfy 0 < low <= high")
        if self.orientation not in ORIENTATIONS:
            raise InputError(
                f"orientation must be one of {', '.join(ORIENTATIONS)}, not {self.orientation!r}"
            )

    @property
    def n_rollers(self) -> int:
        """Total number of rollers."""
        return len(self.frequencies_hz) * len(self.fields_mT) * self.n_per_frequency

    @property
    def blocks(self) -> list[tuple[float, float]]:
        """The (field [mT], frequency [Hz]) blocks, in roller-id order."""
        return [(b, f) for b in self.fields_mT for f in self.frequencies_hz]

    def sample_block(
        self, seed: int, k: int, start: int = 0, stop: int | None = None
    ) -> InitialConditions:
        """Draw block ``k`` of :attr:`blocks` (roller ids k n … (k+1) n - 1), or its rollers
        ``start`` … ``stop - 1``.

        The block draws from the k-th child of ``SeedSequence(seed)``, one row of uniforms per
        roller: its rollers depend only on the seed and k, and its first rollers do not change
        when ``n_per_frequency`` grows. A part of a block skips the earlier rows of the stream
        (``advance``), so drawing a block in parts gives the same rollers as drawing it whole,
        with memory bounded by the part.
        """
        field, freq = self.blocks[k]
        n = self.n_per_frequency
        stop = n if stop is None else stop
        if not 0 <= start <= stop <= n:
            raise InputError(f"rollers {start}:{stop} are not within the block of {n}")
        bits = np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(k,)))
        bits.advance(5 * start)  # one 64-bit draw per uniform
        u = np.random.Generator(bits).random((stop - start, 5))
        lo, hi = self.speed_range_um_s
        v0 = lo + (hi - lo) * u[:, 0]
        psi = 360.0 * u[:, 1]
        lo, hi = self.moment_range_Am2
        if self.log_uniform_moment:
            norm = np.exp(np.log(lo) + (np.log(hi) - np.log(lo)) * u[:, 2])
        else:
            norm = lo + (hi - lo) * u[:, 2]
        if self.orientation == "angles":  # elevation uniform in [-90°, 90°]
            elevation = np.pi * (u[:, 3] - 0.5)
            cos_theta, sin_theta = np.sin(elevation), np.cos(elevation)
        else:  # uniform on the sphere: z uniform in [-1, 1]
            cos_theta = 2.0 * u[:, 3] - 1.0
            sin_theta = np.sqrt(1.0 - cos_theta**2)
        azimuth = 2.0 * np.pi * u[:, 4]
        m0 = norm[:, None] * np.column_stack(
            (sin_theta * np.cos(azimuth), sin_theta * np.sin(azimuth), cos_theta)
        )
        return InitialConditions.from_arrays(
            frequency_hz=freq,
            field_mT=field,
            m0_Am2=m0,
            v0_um_s=v0,
            psi_deg=psi,
            roller_id=np.arange(k * n + start, k * n + stop, dtype=np.int64),
        )

    def sample(self, seed: int = 0) -> InitialConditions:
        """Draw the whole campaign (all :attr:`blocks`, see :meth:`sample_block`).

        Roller ids run 0 … N-1 in block order; nothing depends on how the simulation is later
        chunked or threaded.
        """
        return InitialConditions.concatenate(
            [self.sample_block(seed, k) for k in range(len(self.blocks))]
        )
