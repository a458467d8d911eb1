"""Command watchdog of the simulated drives: validate torque commands, apply a safe torque.

Pure logic, no ROS and no clock of its own: the caller passes times (sim or wall, in seconds).

A command (joint names, efforts) is REJECTED when
  - ``name`` does not list exactly the robot's joints in the robot's order,
  - ``effort`` has the wrong length,
  - any effort is NaN or infinite (or not a number).
A rejected command is never applied: the safe torque is, until the next valid command.
When no valid command arrived for longer than ``timeout`` the state is TIMEOUT and the safe
torque is applied too. A caller that reports the states it sends for an answer
(:meth:`Watchdog.state_sent`) times the silence from the first state no command has followed
yet: a caller that was late itself (no state sent) does not count its own delay against the
controller. Safe torque = zero plus damping, tau = -k_d q_dot, saturated at the
joint torque limits (k_d default 2.0 / 0.5 N m s/rad: a time constant of about 0.1 s on each
joint).

States and counters follow visforce_msgs/ConstrainedGroundTruth (WATCHDOG_OK = 0,
WATCHDOG_REJECTED = 1, WATCHDOG_TIMEOUT = 2, rejected_commands, timeouts).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum

import numpy as np


class WatchdogState(IntEnum):
    """Which torque the drives apply."""

    OK = 0  #: the last valid, fresh command
    REJECTED = 1  #: the last command was invalid: safe torque
    TIMEOUT = 2  #: no valid command for longer than the timeout: safe torque


@dataclass(frozen=True)
class WatchdogConfig:
    """Watchdog parameters.

    Attributes:
        joint_names: the robot's joints, in order.
        timeout: [s] a valid command older than this (and no newer one) -> TIMEOUT (> 0).
        damping: [N m s/rad] k_d per joint of the safe torque -k_d q_dot (>= 0).
        tau_limit: [N m] saturation of the safe torque per joint (> 0).
        value_name: the command's value field, as reasons name it ("effort"; a velocity
            drive: "velocity", with damping 0 so that its safe command is zero velocity).
    """

    joint_names: tuple[str, ...] = ("joint1", "joint2")
    timeout: float = 0.005
    damping: tuple[float, ...] = (2.0, 0.5)
    tau_limit: tuple[float, ...] = (7.16, 3.82)
    value_name: str = "effort"

    def validate(self, prefix: str = "watchdog") -> None:
        """Raise ValueError naming the first malformed field."""
        n = len(self.joint_names)
        if n == 0 or not all(isinstance(s, str) and s for s in self.joint_names):
            raise ValueError(
                f"{prefix}.joint_names must be non-empty strings: {self.joint_names!r}"
            )
        if not (math.isfinite(self.timeout) and self.timeout > 0):
            raise ValueError(f"{prefix}.timeout must be finite and > 0 s, got {self.timeout!r}")
        for key, strict in (("damping", False), ("tau_limit", True)):
            v = getattr(self, key)
            if len(v) != n or not all(
                math.isfinite(x) and (x > 0 if strict else x >= 0) for x in v
            ):
                rel = "> 0" if strict else ">= 0"
                raise ValueError(f"{prefix}.{key} must be {n} finite numbers {rel}, got {v!r}")


class Watchdog:
    """Validates commands, tracks freshness and chooses the applied torque.

    Usage per control period, with the watchdog keeping time::

        wd.command(msg.name, msg.effort, now)        # when a command arrives
        tau = wd.torque(now, q_dot)                  # before each physics step

    or with the caller keeping time (e.g. lockstep, where "in time" is decided elsewhere)::

        ok, tau = wd.check(msg.name, msg.effort, q_dot)   # command or safe torque
        wd.timeout()                                      # caller saw a timeout

    Args:
        config: a WatchdogConfig, or just the joint names (then ``damping`` may be given).
        damping: [N m s/rad] k_d per joint, when ``config`` is a list of names.
    """

    OK = WatchdogState.OK
    REJECTED = WatchdogState.REJECTED
    TIMEOUT = WatchdogState.TIMEOUT

    def __init__(
        self,
        config: WatchdogConfig | Sequence[str] | None = None,
        damping: Sequence[float] | None = None,
    ) -> None:
        if config is None:
            config = WatchdogConfig()
        elif not isinstance(config, WatchdogConfig):
            names = tuple(config)
            kw: dict = {"joint_names": names}
            if damping is not None:
                kw["damping"] = tuple(float(x) for x in damping)
            config = WatchdogConfig(**kw)
        elif damping is not None:
            raise ValueError("watchdog: give damping inside the WatchdogConfig")
        self.config = config
        self.config.validate()
        n = len(self.config.joint_names)
        self._names = tuple(self.config.joint_names)
        self._field = self.config.value_name
        self._kd = np.asarray(self.config.damping, float)
        self._lim = np.asarray(self.config.tau_limit, float)
        self._cmd = np.zeros(n)
        self._safe = np.zeros(n)
        self.reset()

    def reset(self, now: float | None = None) -> None:
        """Forget commands and counters. Until a first command, ``torque`` is the safe torque
        and the state is TIMEOUT once ``timeout`` has passed since ``now`` (if given)."""
        self.state = WatchdogState.OK
        self.rejected_commands = 0
        self.timeouts = 0
        self.last_reason = ""
        self._have_cmd = False
        self._last_time = now
        self._asked_since: float | None = None  # first state sent after the last command
        self._tracking = False  # state_sent() was called: time the silence from the states
        self._cmd[:] = 0.0

    def validate(
        self, names: Sequence[str], efforts: Sequence[float]
    ) -> tuple[np.ndarray | None, str]:
        """Check a command without changing state: (efforts, "") or (None, reason)."""
        names = list(names)
        try:  # plain floats: a numpy conversion and per-element checks cost 10x on 2 values
            vals = [float(x) for x in efforts]
        except (TypeError, ValueError):
            return None, f"{self._field}: not a list of numbers: {efforts!r}"
        n = len(self._names)
        if len(names) != n:
            return None, f"name: expected {n} joint names {list(self._names)}, got {names!r}"
        if tuple(names) != self._names:
            if sorted(names) == sorted(self._names):
                return (
                    None,
                    f"name: joints misordered, expected {list(self._names)}, got {names!r}",
                )
            bad = [s for s in names if s not in self._names]
            return None, f"name: unknown joint(s) {bad!r}, expected {list(self._names)}"
        if len(vals) != n:
            return (
                None,
                f"{self._field}: expected {n} values (one per name), got {len(vals)}: {vals!r}",
            )
        for i, v in enumerate(vals):
            if not math.isfinite(v):
                return None, f"{self._field}[{i}] ({self._names[i]}): not finite ({v!r})"
        return np.array(vals), ""

    def command(self, names: Sequence[str], efforts: Sequence[float], now: float) -> bool:
        """Offer a command received at time ``now``. Returns True if accepted.

        A rejected command increments ``rejected_commands``, sets ``last_reason`` and switches
        to the safe torque (state REJECTED) until the next valid command.
        """
        eff, reason = self.validate(names, efforts)
        if eff is None:
            self.rejected_commands += 1
            self.last_reason = reason
            self.state = WatchdogState.REJECTED
            return False
        self._cmd[:] = eff
        self._have_cmd = True
        self._last_time = float(now)
        self._asked_since = None
        self.state = WatchdogState.OK
        self.last_reason = ""
        return True

    def check(
        self, names: Sequence[str], efforts: Sequence[float], q_dot: np.ndarray
    ) -> tuple[bool, np.ndarray]:
        """Validate a command and say what to apply: (True, efforts) or (False, safe torque).

        Like :meth:`command` without time keeping: a rejection counts and sets REJECTED.
        """
        eff, reason = self.validate(names, efforts)
        if eff is None:
            self.rejected_commands += 1
            self.last_reason = reason
            self.state = WatchdogState.REJECTED
            return False, self.safe_torque(q_dot)
        self._cmd[:] = eff
        self._have_cmd = True
        self.state = WatchdogState.OK
        self.last_reason = ""
        return True, eff

    def timeout(self, reason: str = "timeout: no command in time") -> None:
        """Record a timeout seen by the caller: state TIMEOUT, one more in ``timeouts``."""
        self.state = WatchdogState.TIMEOUT
        self.timeouts += 1
        self.last_reason = reason

    @property
    def rejected(self) -> int:
        """Alias of ``rejected_commands``."""
        return self.rejected_commands

    @property
    def reason(self) -> str:
        """Alias of ``last_reason``: why the last command was rejected or timed out."""
        return self.last_reason

    def safe_torque(self, q_dot: np.ndarray) -> np.ndarray:
        """Zero torque plus damping, -k_d q_dot, saturated at tau_limit (new array)."""
        np.multiply(self._kd, q_dot, out=self._safe)
        np.negative(self._safe, out=self._safe)
        np.clip(self._safe, -self._lim, self._lim, out=self._safe)
        return self._safe.copy()

    def state_sent(self, now: float) -> None:
        """A state that a command should answer was sent at ``now``. From the first call on,
        the timeout runs from the first state sent since the last valid command."""
        self._tracking = True
        if self._asked_since is None:
            self._asked_since = float(now)

    def check_timeout(self, now: float) -> WatchdogState:
        """Update the state for time ``now`` (OK -> TIMEOUT counts one timeout)."""
        if self._tracking:  # silence timed from the first unanswered state
            since, what = self._asked_since, "answering the state sent"
        else:  # silence timed from the last valid command
            if self._last_time is None:
                self._last_time = float(now)  # the watch starts at the first look
            since, what = self._last_time, "for"
        if (
            self.state == WatchdogState.OK
            and since is not None
            and now - since > self.config.timeout
        ):
            self.state = WatchdogState.TIMEOUT
            self.timeouts += 1
            ago = " ago" if self._tracking else ""
            self.last_reason = (
                f"timeout: no valid command {what} {now - since:.4f} s{ago} "
                f"(> {self.config.timeout:g} s)"
            )
        return self.state

    def torque(self, now: float, q_dot: np.ndarray) -> np.ndarray:
        """Torque to apply at time ``now``: the valid command, or the safe torque (new array)."""
        state = self.check_timeout(now)
        if state == WatchdogState.OK and self._have_cmd:
            return self._cmd.copy()
        return self.safe_torque(q_dot)
