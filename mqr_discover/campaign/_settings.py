"""Named campaigns of ``mqr-discover generate``: paper, quick and sindy."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from reference_model import (
    MT_PER_T,
    CampaignDesign,
    InputError,
    RollerParameters,
    SimulationSettings,
)
from reference_model._initial import MAX_CAMPAIGN_ROLLERS
from reference_model._parameters import steps_per_sample

#: Most trajectories kept per (field, frequency) block (never more than a campaign's rollers).
MAX_KEEP = MAX_CAMPAIGN_ROLLERS


@dataclass(frozen=True)
class Preset:
    """A campaign: random design, numerical settings and what to keep.

    Attributes
    ----------
    name : str
    description : str
        One line for ``--help``.
    design : CampaignDesign
        Frequencies, field magnitudes, rollers per frequency, initial-condition ranges.
    settings : SimulationSettings
        Scheme, dt [s], duration [s], label sampling.
    keep_per_frequency : int
        Trajectories kept per (field, frequency) block.
    trajectory_interval_s : float or None
        Interval of the kept trajectories [s]; ``None`` is the label interval.
    field_from_parameters : bool
        Whether a field that the model parameters fix (``RollerParameters.field_T``, e.g. from
        a ``calibration.json`` that fitted B0) replaces the design's field. True for designs
        at the paper's single field; False once the fields were given explicitly
        (:meth:`with_overrides`) or when the design varies the field (``sindy``), where a
        parameter field that differs is an error.
    """

    name: str
    description: str
    design: CampaignDesign
    settings: SimulationSettings
    keep_per_frequency: int = 4
    trajectory_interval_s: float | None = None
    field_from_parameters: bool = True

    def __post_init__(self) -> None:
        keep = self.keep_per_frequency
        if isinstance(keep, bool) or not isinstance(keep, int) or not 0 <= keep <= MAX_KEEP:
            raise InputError(
                f"keep_per_frequency (--keep-trajectories) must be a whole number from 0 to "
                f"{MAX_KEEP:.0e}, got {str(keep)[:25]}"
            )
        interval = self.trajectory_interval_s
        if interval is not None:
            if not (math.isfinite(interval) and interval > 0):
                raise InputError(
                    f"the trajectory interval (--trajectory-interval) must be a positive number "
                    f"of seconds, got {interval!r}"
                )
            if keep > 0:  # checked here, not after the whole campaign has run
                record_every = steps_per_sample(interval, self.settings.dt)
                n_steps = (self.settings.n_samples - 1) * self.settings.steps_per_sample
                if n_steps % record_every:
                    raise InputError(
                        f"the duration {self.settings.duration_s:g} s must be a whole multiple "
                        f"of the trajectory interval {interval:g} s (--trajectory-interval)"
                    )

    def trajectory_rows(self) -> int:
        """Rows of one kept trajectory (t = 0 included)."""
        interval = self.trajectory_interval_s or self.settings.sample_interval_s
        record_every = steps_per_sample(interval, self.settings.dt)
        return (self.settings.n_samples - 1) * self.settings.steps_per_sample // record_every + 1

    def for_parameters(self, params: RollerParameters) -> Preset:
        """This preset with the field that ``params`` fixes, if any (see
        ``field_from_parameters``).

        Raises
        ------
        InputError
            ``params`` fixes a field that the explicitly given design fields contradict.
        """
        if params.field_T is None:
            return self
        field = params.field_T * MT_PER_T
        if self.field_from_parameters:
            return dataclasses.replace(
                self, design=dataclasses.replace(self.design, fields_mT=(field,))
            )
        if self.design.fields_mT != (field,):
            fields = ", ".join(f"{b:g}" for b in self.design.fields_mT)
            raise InputError(
                f"the parameters fix the field at {field:g} mT but the design draws at "
                f"{fields} mT: give one or the other"
            )
        return self

    def with_overrides(
        self,
        *,
        frequencies_hz: tuple[float, ...] | None = None,
        fields_mT: tuple[float, ...] | None = None,
        n_per_frequency: int | None = None,
        log_uniform_moment: bool | None = None,
        orientation: str | None = None,
        scheme: str | None = None,
        dt_s: float | None = None,
        duration_s: float | None = None,
        label_threshold_deg: float | None = None,
        prealign_s: float | None = None,
        keep_per_frequency: int | None = None,
        trajectory_interval_s: float | None = None,
    ) -> Preset:
        """A copy with the given fields replaced (``None`` keeps the preset's value).

        Changing the scheme without a dt takes that scheme's default dt.
        """
        design_changes: dict[str, Any] = {
            k: v
            for k, v in {
                "frequencies_hz": frequencies_hz,
                "fields_mT": fields_mT,
                "n_per_frequency": n_per_frequency,
                "log_uniform_moment": log_uniform_moment,
                "orientation": orientation,
            }.items()
            if v is not None
        }
        settings_changes: dict[str, Any] = {}
        if scheme is not None and scheme != self.settings.scheme:
            settings_changes.update(scheme=scheme, dt_s=None)
        if dt_s is not None:
            settings_changes["dt_s"] = dt_s
        if duration_s is not None:
            settings_changes["duration_s"] = duration_s
        if label_threshold_deg is not None:
            settings_changes["label_threshold_deg"] = label_threshold_deg
        if prealign_s is not None:
            settings_changes["prealign_s"] = prealign_s
        return dataclasses.replace(
            self,
            design=dataclasses.replace(self.design, **design_changes),
            settings=dataclasses.replace(self.settings, **settings_changes),
            keep_per_frequency=(
                self.keep_per_frequency if keep_per_frequency is None else keep_per_frequency
            ),
            field_from_parameters=self.field_from_parameters and fields_mT is None,
            trajectory_interval_s=(
                self.trajectory_interval_s
                if trajectory_interval_s is None
                else trajectory_interval_s
            ),
        )


def _sindy_preset() -> Preset:
    """Training design that ``fit-sindy`` expects (see README, "Equation discovery")."""
    return Preset(
        name="sindy",
        description="SINDy training design: trajectories of few rollers over several f and B0",
        design=CampaignDesign(
            frequencies_hz=(0.46, 0.86, 1.5, 2.0, 2.75),
            fields_mT=(6.0, 11.2, 16.0),
            n_per_frequency=8,
        ),
        settings=SimulationSettings(duration_s=2.0),
        keep_per_frequency=8,
        trajectory_interval_s=0.005,
        field_from_parameters=False,
    )


PRESETS: dict[str, Preset] = {
    "paper": Preset(
        name="paper",
        description="the paper's campaign: 10 frequencies x 10,000 rollers, 10 s",
        design=CampaignDesign(),
        settings=SimulationSettings(),
    ),
    "quick": Preset(
        name="quick",
        description="a small campaign for demos and tests: 3 frequencies x 400 rollers, 10 s",
        design=CampaignDesign(frequencies_hz=(0.46, 1.5, 2.0), n_per_frequency=400),
        settings=SimulationSettings(),
    ),
    "sindy": _sindy_preset(),
}
