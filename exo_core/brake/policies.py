"""The brake policies a node or the closed loop can run, behind one interface.

``contact`` (:mod:`exo_core.brake.machine`) reads the foot loads only: the baseline. ``predictive``
(:mod:`exo_core.brake.predictive`) adds the knee and hip encoders and the planner's step timing. Both are
pure ``step(state, inputs, config)`` functions; :class:`Policy` holds the kind and its config::

    policy = Policy.contact(BrakeConfig(debounce=0.002))
    policy = Policy.for_devices(PolicyKind.PREDICTIVE, sensors, brakes, thigh=0.45, shin=0.55)
    state = policy.initial(0.0)
    state, commands, events = policy.step(state, Inputs(now, samples, joints, plan))

A node takes the choice from :class:`PolicyConfig` (its parameters ``policy`` and ``predictive.*``; the
contact thresholds and timeouts stay the :class:`~exo_core.brake.machine.BrakeConfig`'s)::

    policy = PolicyConfig(policy=PolicyKind.PREDICTIVE).build(BrakeConfig(debounce=0.002))
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, replace
from enum import Enum
from typing import Any

from exo_core.brake import machine as bk
from exo_core.brake import predictive as pr
from exo_core.brake.machine import BrakeConfig
from exo_core.common.config import param
from exo_core.devices.profiles import BrakeProfile, SensorProfile


class PolicyKind(Enum):
    """Which brake logic."""

    CONTACT = "contact"  # foot loads, hysteresis and debounce (the baseline)
    PREDICTIVE = "predictive"  # foot loads + knee/hip encoders + step timing (stance-control practice)


#: s: the terminal-swing lock comes this much earlier than the brakes' worst case needs (one encoder
#: period and a half of margin at 1 kHz, against the touchdown's variation from step to step)
LOCK_MARGIN = 0.002


@dataclass(frozen=True)
class Policy:
    """A brake policy and its config."""

    kind: PolicyKind
    config: bk.BrakeConfig | pr.PredictiveConfig

    @classmethod
    def contact(cls, config: bk.BrakeConfig | None = None) -> Policy:
        """The contact logic with ``config`` (default: its own defaults)."""
        return cls(PolicyKind.CONTACT, config or bk.BrakeConfig())

    @classmethod
    def for_devices(cls, kind: PolicyKind, sensors: SensorProfile, brakes: BrakeProfile, thigh: float,
                    shin: float, contact: bk.BrakeConfig | None = None) -> Policy:
        """The policy ``kind`` tuned for these devices: a contact debounce of two insole samples; for
        ``predictive`` also the brakes' worst-case engagement, the release delay, a terminal-swing lock
        early enough for the worst engagement and release jitter, and the encoder geometry (m)."""
        base = contact or bk.BrakeConfig()
        base = replace(base, debounce=2.0 / sensors.insole.rate)
        if kind is PolicyKind.CONTACT:
            return cls(kind, base)
        lead = 0.0
        if brakes.engage_delay > 0.0:
            lead = brakes.max_engage + (brakes.max_release - brakes.release_delay) + LOCK_MARGIN
        return cls(kind, pr.PredictiveConfig(contact=base, engage_time=brakes.max_engage,
                                              release_time=brakes.release_delay, lock_lead=lead,
                                              thigh_length=thigh, shin_length=shin))

    @property
    def uses_joints(self) -> bool:
        """True when the policy reads the encoders and the step plan."""
        return self.kind is PolicyKind.PREDICTIVE

    @property
    def contact_config(self) -> BrakeConfig:
        """The contact logic's thresholds, debounce and timeouts (the predictive policy's ``contact``)."""
        return self.config.contact if isinstance(self.config, pr.PredictiveConfig) else self.config

    def with_contact(self, contact: BrakeConfig) -> Policy:
        """The same policy with the contact logic's config ``contact``."""
        if isinstance(self.config, pr.PredictiveConfig):
            return replace(self, config=replace(self.config, contact=contact))
        return replace(self, config=contact)

    @property
    def watchdog_period(self) -> float:
        """s: with no reading for this long, a node steps the policy on its own (half the stale timeout,
        so a silent sensor is seen within 1.5 timeouts)."""
        return 0.5 * self.contact_config.stale_timeout

    def check(self) -> None:
        """Raise :class:`~exo_core.common.errors.ParameterError` when the config is not valid."""
        if isinstance(self.config, pr.PredictiveConfig):
            pr.check_config(self.config)
        else:
            bk.check_config(self.config)

    def initial(self, now: float | None = None) -> bk.BrakeState:
        """The state after a (re)start at clock time ``now``."""
        return pr.initial_state(now) if self.kind is PolicyKind.PREDICTIVE else bk.initial_state(now)

    def step(self, state: bk.BrakeState, inputs: bk.Inputs) -> tuple[bk.BrakeState, bk.Commands,
                                                                     tuple[bk.Event, ...]]:
        """One step of the policy."""
        if isinstance(self.config, pr.PredictiveConfig):
            return pr.step(state, inputs, self.config)
        return bk.step(state, inputs, self.config)


def _as_in_predictive(name: str) -> Any:
    """A field with the default and spec of ``PredictiveConfig.<name>``."""
    f = next(f for f in dataclasses.fields(pr.PredictiveConfig) if f.name == name)
    return field(default=f.default, metadata=f.metadata)


@dataclass(frozen=True)
class PredictiveSettings:
    """The predictive policy's settings beyond the contact logic's (:class:`~exo_core.brake.predictive.
    PredictiveConfig` without ``contact``)."""

    engage_time: float = _as_in_predictive("engage_time")
    release_time: float = _as_in_predictive("release_time")
    lock_lead: float = _as_in_predictive("lock_lead")
    lock_angle: float = _as_in_predictive("lock_angle")
    min_swing_fraction: float = _as_in_predictive("min_swing_fraction")
    span_tolerance: float = _as_in_predictive("span_tolerance")
    transition_window: float = _as_in_predictive("transition_window")
    thigh_length: float = _as_in_predictive("thigh_length")
    shin_length: float = _as_in_predictive("shin_length")


@dataclass(frozen=True)
class PolicyConfig:
    """Which policy a brake node runs (parameters ``policy`` and ``predictive.*``)."""

    policy: PolicyKind = param(PolicyKind.CONTACT, "the brake policy: contact (foot loads only) or "
                               "predictive (foot loads, knee and hip encoders on encoders, "
                               "the planner's step from reference)")
    predictive: PredictiveSettings = param(PredictiveSettings(), "the predictive policy's settings")

    @classmethod
    def of(cls, policy: Policy) -> PolicyConfig:
        """The table that :meth:`build` turns back into ``policy`` (with its contact config)."""
        if isinstance(policy.config, pr.PredictiveConfig):
            own = {f.name: getattr(policy.config, f.name) for f in dataclasses.fields(PredictiveSettings)}
            return cls(policy.kind, PredictiveSettings(**own))
        return cls(policy.kind)

    def build(self, contact: BrakeConfig) -> Policy:
        """The policy chosen, with the contact logic's ``contact`` config."""
        if self.policy is PolicyKind.CONTACT:
            return Policy.contact(contact)
        own = dataclasses.asdict(self.predictive)
        return Policy(self.policy, pr.PredictiveConfig(contact=contact, **own))
