"""Settings of ``mqr-discover tracks``: what the recording is and how it is analysed.

Every bound here is checked when a settings object is made, before any work: an option out of
its range is one :class:`~reference_model.InputError` line that names the option (the setting
and its command-line flag) and the range that would be valid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from reference_model import MAX_ROLLER_ID, InputError

YAxis = Literal["up", "down", "auto"]
Y_AXES: tuple[str, ...] = ("up", "down", "auto")

#: Fewest frames a particle needs to be analysed.
MIN_FRAMES = 10
#: Default longest run of missing frames inside a particle that is bridged [frames]
#: (trackpy's ``memory``).
MAX_GAP_FRAMES = 5
#: Default: a spot brighter (trackpy's ``mass``) than this × its particle's median holds two
#: rollers — overlapping spots, located between them, where trackpy can also swap the two
#: (on rendered movies a cleanly linked particle's brightest spot was 1.1 × its median, one
#: that took frames of another roller 1.8 ×).
MERGED_MASS = 1.5
#: Accepted frame interval [s]: 1 µs to 1 min.
FRAME_INTERVAL_RANGE_S = (1e-6, 60.0)
#: Accepted pixel size [µm]: 0.1 nm to 1 cm.
PIXEL_SIZE_RANGE_UM = (1e-4, 1e4)
#: Accepted field frequency [Hz] and magnitude [mT].
FREQUENCY_RANGE_HZ = (0.0, 1e3)
FIELD_RANGE_MT = (0.0, 1e3)
#: Largest working memory of one batch (bootstrap replicates, fit starts) [bytes].
MAX_BATCH_BYTES = 1 << 30
#: Largest number of rounds of starts (each draws twice the last) and of continuation stages.
MAX_ROUNDS = 8
MAX_STAGES = 8
#: Fewest frames a fitting window must cover.
MIN_FIT_FRAMES = 8
#: Particles drawn in the figure at most.
MAX_FIGURE_PARTICLES = 12
#: Particles fitted to find the orientation and the phase (``auto``) at most.
MAX_ORIENTATION_PARTICLES = 200


def check_range(value: float, low: float, high: float, name: str, flag: str, unit: str) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and low <= value <= high):
        raise InputError(
            f"{name} ({flag}) must be a number from {low:g} to {high:g} {unit}, got {value!r}"
        )


def check_count(value: int, low: int, high: int, name: str, flag: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise InputError(
            f"{name} ({flag}) must be a whole number from {low} to {high}, got {value!r}"
        )


@dataclass(frozen=True)
class InferSettings:
    """How each particle's initial state is inferred (``--infer``).

    Attributes
    ----------
    fit_window_s : float
        Duration fitted, from the particle's first frame [s] (``--fit-window-s``).
    n_starts : int
        Random starts of the first round (later rounds draw twice as many) (``--starts``).
    n_refine : int
        Best starts refined with least squares, per round.
    max_rounds : int
        Rounds of starts at most.
    n_stages : int
        Continuation stages: windows doubling up to ``fit_window_s``.
    converged_factor : float
        A fit converged if its rms residual <= this x the noise.
    max_seconds : float
        Time budget of one particle's fit [s] (``--fit-budget-s``): past it the fit stops with
        the best state so far, and the particle's ``fit_status`` says so.
    """

    fit_window_s: float = 3.0
    n_starts: int = 256
    n_refine: int = 4
    max_rounds: int = 3
    n_stages: int = 3
    converged_factor: float = 1.5
    max_seconds: float = 60.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.fit_window_s) and 0 < self.fit_window_s <= 1e6):
            raise InputError(
                f"fit_window_s (--fit-window-s) must be positive and at most 1e6 s (and cover "
                f"at least {MIN_FIT_FRAMES} frames), got {self.fit_window_s!r}"
            )
        check_count(self.n_starts, 1, 1 << 40, "n_starts", "--starts")
        check_count(self.n_refine, 1, 64, "n_refine", "n_refine")
        check_count(self.max_rounds, 1, MAX_ROUNDS, "max_rounds", "max_rounds")
        check_count(self.n_stages, 1, MAX_STAGES, "n_stages", "n_stages")
        check_range(self.converged_factor, 1.0, 100.0, "converged_factor", "converged_factor", "")
        check_range(self.max_seconds, 0.0, 1e6, "max_seconds", "--fit-budget-s", "s")

    def largest_batch(self) -> int:
        """Starts evaluated together in the last round."""
        return int(self.n_starts * 2 ** (self.max_rounds - 1))


@dataclass(frozen=True)
class CalibratedOrientation:
    """The y axis and field phase that ``calibrate --tracks`` fitted for one recording.

    Attributes
    ----------
    table_digest : str — SHA-256 of the recording's tracked table (``particle``, ``frame``,
        ``x``, ``y`` as tracked, whatever the row order), as ``tracks`` records it
    y_axis : {"up", "down"} — the table's y axis
    field_phase_deg : float — phase of the field at frame 0 [deg]
    phase_err_deg : float — its standard error [deg] (0 for a phase that was given)
    """

    table_digest: str
    y_axis: str
    field_phase_deg: float
    phase_err_deg: float = 0.0

    def __post_init__(self) -> None:
        if self.y_axis not in ("up", "down"):
            raise InputError(f"a calibrated y axis must be up or down, got {self.y_axis!r}")
        for name in ("field_phase_deg", "phase_err_deg"):
            value = getattr(self, name)
            if not (isinstance(value, float | int) and math.isfinite(value)):
                raise InputError(f"a calibrated {name} must be a finite number, got {value!r}")
        if self.phase_err_deg < 0:
            raise InputError(f"a calibrated phase_err_deg must be >= 0, got {self.phase_err_deg}")


@dataclass(frozen=True)
class TracksSettings:
    """What the recording is and how its tracks are analysed.

    Attributes
    ----------
    frame_interval_s : float
        Time between frames Δt [s] (``--frame-interval-s``).
    pixel_size_um : float
        Size of a pixel [µm] (``--pixel-size-um``).
    frequency_hz : float
        Frequency f of the clockwise rotating field [Hz] (``--frequency-hz``).
    field_mT : float or None
        Field magnitude B0 [mT]; None takes the parameters' value (``--field-mT``).
    field_phase_deg : float or "auto"
        Phase φ of the field at frame 0 of the recording [deg]: B = B0 (cos(ωt + φ),
        −sin(ωt + φ)) with t = frame × Δt, so a particle first seen at frame k starts with the
        field at phase ω k Δt + φ. ``"auto"`` fits φ over the recording's particles (known only
        modulo 180°: the model is unchanged by (m, B) → (−m, −B)).
    y_axis : {"up", "down", "auto"}
        Direction of the table's y axis seen from +z (the electric field, up): ``"down"`` (the
        default) is trackpy's convention, y the image row counted down from the top (negated
        here, so that x, y, z is right-handed); ``"up"`` for a table already right-handed, or
        an image that the optics mirror (some inverted microscopes); ``"auto"`` fits it.
    infer : bool
        Also infer each particle's initial state.
    fit : InferSettings
        How.
    n_bootstrap : int
        Bootstrap replicates of θ̄ (``--bootstrap``).
    confidence : float
        Coverage of the θ̄ interval.
    label_threshold_deg : float
        Straightness threshold on θ̄ [deg].
    min_frames : int
        Particles with fewer frames are skipped.
    max_gap_frames : int
        Longest run of missing frames bridged inside a particle (``--max-gap-frames``); a
        longer gap skips the particle.
    merged_mass : float
        With trackpy's ``mass`` column: a spot brighter than this × its particle's median mass
        is two rollers in one spot (``--merged-mass``); the particle is cut at such spots and
        its longest piece analysed (the column ``n_merged_cut`` counts the positions left out).
    orientation_particles : int
        Particles fitted to determine ``y_axis`` / ``field_phase_deg`` when ``"auto"``.
    figure_particles : tuple of int or None
        Particles drawn; None picks up to three.
    seed : int
        Seeds the bootstrap and the starts.
    n_workers : int or None
        Processes that fit particles at once (None: the cores this process may use); the
        results do not depend on it.
    ratio_covariance : tuple of tuple of float, or None
        Covariance (2, 2) of (ln μ_⊥/μ_r, ln μ̃_t/μ_r) of the parameters used (from
        ``calibrate --tracks``, read by ``--parameters calibration.json``): carried into each
        state's standard errors, as a fitted field phase's error is.
    calibrated : tuple of CalibratedOrientation
        Recordings' orientations fitted by ``calibrate --tracks`` (read by ``--parameters
        calibration.json``). A table whose digest is among them is analysed at its calibrated
        phase (and y axis) where ``field_phase_deg`` (and ``y_axis``) are ``"auto"``, with the
        phase's error carried into each state's errors, and no orientation probes are fitted.
    """

    frame_interval_s: float
    pixel_size_um: float
    frequency_hz: float
    field_mT: float | None = None
    field_phase_deg: float | Literal["auto"] = 0.0
    y_axis: YAxis = "down"
    infer: bool = False
    fit: InferSettings = field(default_factory=InferSettings)
    n_bootstrap: int = 200
    confidence: float = 0.95
    label_threshold_deg: float = 0.01
    min_frames: int = MIN_FRAMES
    max_gap_frames: int = MAX_GAP_FRAMES
    merged_mass: float = MERGED_MASS
    orientation_particles: int = 12
    figure_particles: tuple[int, ...] | None = None
    seed: int = 0
    n_workers: int | None = None
    ratio_covariance: tuple[tuple[float, float], tuple[float, float]] | None = None
    calibrated: tuple[CalibratedOrientation, ...] = ()

    def __post_init__(self) -> None:
        if not all(isinstance(c, CalibratedOrientation) for c in self.calibrated):
            raise InputError("calibrated must be a tuple of CalibratedOrientation")
        if self.ratio_covariance is not None:
            c = self.ratio_covariance
            ok = (
                len(c) == 2
                and all(len(row) == 2 for row in c)
                and all(math.isfinite(v) for row in c for v in row)
                and c[0][0] >= 0
                and c[1][1] >= 0
                and abs(c[0][1] - c[1][0]) <= 1e-9 * math.sqrt(c[0][0] * c[1][1])
                and c[0][1] ** 2 <= c[0][0] * c[1][1] * (1 + 1e-9)
            )
            if not ok:
                raise InputError(
                    f"ratio_covariance must be a finite symmetric positive semi-definite 2 x 2 "
                    f"matrix, got {c!r}"
                )
        if self.n_workers is not None:
            check_count(self.n_workers, 1, 1024, "n_workers", "--threads")
        check_range(
            self.frame_interval_s,
            *FRAME_INTERVAL_RANGE_S,
            "frame_interval_s",
            "--frame-interval-s",
            "s",
        )
        check_range(
            self.pixel_size_um, *PIXEL_SIZE_RANGE_UM, "pixel_size_um", "--pixel-size-um", "um"
        )
        check_range(self.frequency_hz, *FREQUENCY_RANGE_HZ, "frequency_hz", "--frequency-hz", "Hz")
        if self.field_mT is not None:
            check_range(self.field_mT, *FIELD_RANGE_MT, "field_mT", "--field-mT", "mT")
        if self.field_phase_deg != "auto":
            check_range(
                self.field_phase_deg,
                -1e6,
                1e6,
                "field_phase_deg",
                "--field-phase-deg",
                "deg (or 'auto')",
            )
        if self.y_axis not in Y_AXES:
            raise InputError(
                f"y_axis (--y-axis) must be one of up, down, auto, got {self.y_axis!r}"
            )
        check_count(self.n_bootstrap, 0, 1 << 40, "n_bootstrap", "--bootstrap")
        check_range(self.confidence, 0.5, 0.9999, "confidence", "confidence", "")
        check_range(
            self.label_threshold_deg,
            0.0,
            180.0,
            "label_threshold_deg",
            "--label-threshold-deg",
            "deg",
        )
        check_count(self.min_frames, MIN_FRAMES, 1 << 30, "min_frames", "--min-frames")
        check_count(self.max_gap_frames, 0, 1000, "max_gap_frames", "--max-gap-frames")
        check_range(self.merged_mass, 1.1, 1e6, "merged_mass", "--merged-mass", "x the median")
        check_count(
            self.orientation_particles,
            1,
            MAX_ORIENTATION_PARTICLES,
            "orientation_particles",
            "--orientation-particles",
        )
        if self.figure_particles is not None:
            if len(self.figure_particles) > MAX_FIGURE_PARTICLES:
                raise InputError(
                    f"figure_particles (--figure-particles) names {len(self.figure_particles)} "
                    f"particles; at most {MAX_FIGURE_PARTICLES} are drawn"
                )
            for p in self.figure_particles:
                if isinstance(p, bool) or not isinstance(p, int) or abs(p) > MAX_ROLLER_ID:
                    raise InputError(
                        f"figure_particles (--figure-particles) takes whole particle ids within "
                        f"+-2^53, got {p!r}"
                    )
        check_count(self.seed, 0, 2**63 - 1, "seed", "--seed")
        window_frames = self.fit.fit_window_s / self.frame_interval_s + 1
        if self.infer and window_frames < MIN_FIT_FRAMES:
            raise InputError(
                f"fit_window_s (--fit-window-s) {self.fit.fit_window_s:g} s covers "
                f"{window_frames:.3g} frames at {self.frame_interval_s:g} s a frame; give from "
                f"{(MIN_FIT_FRAMES - 1) * self.frame_interval_s:g} s ({MIN_FIT_FRAMES} frames) "
                "to 1e6 s"
            )

    @property
    def phase_is_fitted(self) -> bool:
        """Whether the field phase is fitted (``"auto"``)."""
        return self.field_phase_deg == "auto"

    def fit_frames(self, n_frames: int) -> int:
        """Frames of a track of ``n_frames`` that the fitting window covers."""
        window = math.floor(min(self.fit.fit_window_s / self.frame_interval_s, 1e12) + 1e-9)
        return int(min(n_frames, window + 1))

    def check_memory(self, longest_track: int) -> None:
        """Refuse settings whose batches would not fit in memory, before any work.

        Parameters
        ----------
        longest_track : int
            Frames of the longest track (from its first to its last frame).

        Raises
        ------
        InputError
            Naming the option and the largest value that fits.
        """
        # a bootstrap replicate holds positions, noise and velocities: ~6 float64 per sample
        per_replicate = 6 * 2 * 8 * longest_track
        if self.n_bootstrap * per_replicate > MAX_BATCH_BYTES:
            raise InputError(
                f"n_bootstrap (--bootstrap) {self.n_bootstrap} replicates of a "
                f"{longest_track}-frame track need {self.n_bootstrap * per_replicate / 1e9:.3g} GB "
                f"(at most {MAX_BATCH_BYTES / 1e9:.3g} GB): use at most "
                f"{MAX_BATCH_BYTES // per_replicate}"
            )
        if not self.infer and self.y_axis != "auto" and not self.phase_is_fitted:
            return
        # the last round's starts are simulated together: 11 float64 per frame of the first
        # stage, and the residuals
        frames = max(self.fit_frames(longest_track), MIN_FIT_FRAMES)
        per_start = 16 * 8 * frames
        batch = self.fit.largest_batch()
        if batch * per_start > MAX_BATCH_BYTES:
            largest = MAX_BATCH_BYTES // per_start // 2 ** (self.fit.max_rounds - 1)
            raise InputError(
                f"n_starts (--starts) {self.fit.n_starts}: its last round of {batch} starts over "
                f"{frames} frames needs {batch * per_start / 1e9:.3g} GB (at most "
                f"{MAX_BATCH_BYTES / 1e9:.3g} GB): use at most {max(largest, 1)}"
            )
