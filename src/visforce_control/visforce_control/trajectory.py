"""The trajectory designer's core: a validated task and its C²-smooth image/force trajectory.

Dean-Leon et al., section X-B: the tool tip moves along an image-based trajectory, first in
free motion onto the surface at v = 136 px, then along the surface while pressing on it with a
specified normal-force profile. A *task* is a list of segments; each segment moves the desired
image position x_sd in a straight line from where the previous segment ended to its ``to``
point, and (constrained segments only) ramps the desired force lambda_d between two values,
both with the quintic minimum-jerk blend

    s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5,   tau = (t - t_k) / T_k in [0, 1],

whose first and second derivatives vanish at both ends: x_sd, x_sd_dot, x_sd_ddot, lambda_d
and lambda_d_dot are continuous at every junction (C²), and the jerk is bounded. After the
last segment the trajectory holds its end (same phase, zero velocity).

The task YAML format is documented in ``config/tasks/paper_constrained.yaml``; in short::

    task:
      name: paper_constrained
      surface: {v_px: 136.0, tolerance_px: 0.5, overshoot_max_px: 3.0}
      start: current            # or [u, v]
      segments:
        - {name: approach, type: free, duration_s: 3.0, to: [230.0, 137.0]}
        - {name: push_out, type: constrained, duration_s: 3.0, to: [299.0, 136.0],
           force_N: [0.0, 5.0]}

Validation (:meth:`Task.from_dict`) rejects, with a :class:`TaskError` naming the field path
and the value: unknown keys, wrong types, non-finite numbers, durations <= 0, points outside
the image, points or paths out of the arm's reach or near the elbow singularity (checked on
the base-frame path through the nominal camera model, eq. (7)), points inside the surface,
constrained segments off the surface line, negative or excessive forces, and force profiles
that jump at a junction.

Robot geometry: 2R planar arm, base frame, links l1, l2; for a tool tip at base-frame radius r
the elbow angle satisfies cos q2 = (r^2 - l1^2 - l2^2) / (2 l1 l2), so reach and singularity
are both conditions on r along the path.

Nothing here imports rclpy; :meth:`Trajectory.sample` uses plain floats (a few µs a call).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import yaml

from visforce_models.camera import CameraParams, unproject
from visforce_runtime.spec import P, specified

# Phases, identical to visforce_msgs/VisualForceTrajectory's PHASE_* constants.
PHASE_IDLE = 0
PHASE_FREE = 1
PHASE_APPROACH = 2
PHASE_CONSTRAINED = 3

#: segment ``type`` -> phase published while the segment runs
SEGMENT_TYPES: dict[str, int] = {
    "free": PHASE_FREE,
    "approach": PHASE_APPROACH,
    "constrained": PHASE_CONSTRAINED,
}

_TOP_KEYS = ("task",)
_TASK_KEYS = ("name", "surface", "start", "segments")
_SURFACE_KEYS = ("v_px", "tolerance_px", "overshoot_max_px")
_SEGMENT_KEYS = ("name", "type", "duration_s", "to", "force_N")
_FORCE_CONTINUITY_N = 1e-9


class TaskError(ValueError):
    """A task was rejected. ``field`` is the offending field path (e.g. ``task.segments[2].to``)
    and the message names it and its value."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(f"{field}: {message}")


#: One row per limit of :class:`Limits`; the designer node declares them as ``limits.<name>``
#: (``Limits.params("limits.")``).
# fmt: off
LIMITS_SPEC = (
    P("l1", 0.4, "nominal link 1 length of the 2R arm, for the reach check", 0.01, 10.0,
      unit="m"),
    P("l2", 0.3, "nominal link 2 length of the 2R arm, for the reach check", 0.01, 10.0,
      unit="m"),
    P("reach_margin_m", 0.005, "margin inside the reachable annulus: every point's base-frame "
      "radius must lie in [|l1 - l2| + margin, l1 + l2 - margin]", 0.0, 1.0, unit="m"),
    P("min_abs_sin_q2", 0.05, "smallest |sin q2| of the elbow allowed along a path (the "
      "elbow singularity)", 0.0, 0.99),
    P("force_max_N", 15.0, "largest desired force a task may ask for (> 0)", 0.0, 1000.0,
      unit="N"),
    P("max_duration_s", 3600.0, "longest segment a task may have (> 0)", 0.0, 1e6, unit="s"),
    P("path_step_px", 0.5, "spacing of the points at which each path is checked for reach and "
      "singularity (> 0)", 0.0, 100.0, unit="px"),
)
# fmt: on


@specified(LIMITS_SPEC)
class Limits:
    """What a task is checked against: robot, camera and force limits (nominal values), one
    field per row of :data:`LIMITS_SPEC`, and ``camera``: the eq. (7) parameters and image size
    (nominal, section X; not a parameter)."""

    camera: CameraParams = field(default_factory=CameraParams)

    def validate(self) -> None:
        """Raise ValueError naming the first bad limit (as ``limits.<name>``)."""
        self.check_ranges("limits.")
        for key in ("l1", "l2", "force_max_N", "max_duration_s", "path_step_px"):
            v = getattr(self, key)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"limits.{key} must be finite and > 0, got {v!r}")
        if not (math.isfinite(self.reach_margin_m) and self.reach_margin_m >= 0):
            raise ValueError(f"limits.reach_margin_m must be >= 0, got {self.reach_margin_m!r}")
        if not (0.0 <= self.min_abs_sin_q2 < 1.0):
            raise ValueError(f"limits.min_abs_sin_q2 must be in [0, 1), got {self.min_abs_sin_q2}")
        lo, hi = self.radius_range
        if lo >= hi:
            raise ValueError(
                f"limits: reach_margin_m {self.reach_margin_m} leaves no workspace "
                f"for l1 = {self.l1}, l2 = {self.l2}"
            )
        self.camera.validate("limits.camera")

    @property
    def radius_range(self) -> tuple[float, float]:
        """[m] allowed base-frame radius of the tool tip, [|l1-l2| + margin, l1+l2 - margin]."""
        return (
            abs(self.l1 - self.l2) + self.reach_margin_m,
            self.l1 + self.l2 - self.reach_margin_m,
        )

    def sin_q2(self, r: float) -> float:
        """|sin q2| of the elbow for a tool tip at base-frame radius ``r`` (0 if unreachable)."""
        c = (r * r - self.l1 * self.l1 - self.l2 * self.l2) / (2.0 * self.l1 * self.l2)
        return math.sqrt(1.0 - c * c) if abs(c) < 1.0 else 0.0


@dataclass(frozen=True)
class Surface:
    """The constraint surface as an image line v = v_px; free space is v < v_px.

    Attributes:
        v_px: [px] image row of the surface (136 in the paper).
        tolerance_px: [px] how far from the line a constrained segment's points may be.
        overshoot_max_px: [px] how far beyond the line (v > v_px) a point may be asked for,
            so that a free/approach segment can end surely in contact.
    """

    v_px: float
    tolerance_px: float = 0.5
    overshoot_max_px: float = 3.0


@dataclass(frozen=True)
class Segment:
    """One segment: move to ``to`` in ``duration_s``, ramping the force over ``force_N``."""

    name: str
    type: str
    duration_s: float
    to: tuple[float, float]
    force_N: tuple[float, float] = (0.0, 0.0)

    @property
    def phase(self) -> int:
        """The VisualForceTrajectory phase of this segment."""
        return SEGMENT_TYPES[self.type]


class Sample(NamedTuple):
    """The desired trajectory at one instant (px, px/s, px/s², N, N/s)."""

    phase: int
    x_sd: tuple[float, float]
    x_sd_dot: tuple[float, float]
    x_sd_ddot: tuple[float, float]
    lambda_d: float
    lambda_d_dot: float
    segment: int = -1  # index of the running segment; -1 for an idle sample


def idle_sample(point: Sequence[float] | None = None) -> Sample:
    """A PHASE_IDLE sample holding ``point`` (or (0, 0) when unknown), zero force."""
    u, v = (0.0, 0.0) if point is None else (float(point[0]), float(point[1]))
    return Sample(PHASE_IDLE, (u, v), (0.0, 0.0), (0.0, 0.0), 0.0, 0.0, -1)


def sample_of(m: Any) -> Sample:
    """A :class:`Sample` from anything with its fields (a VisualForceTrajectory message)."""
    return Sample(
        int(m.phase),
        tuple(m.x_sd),
        tuple(m.x_sd_dot),
        tuple(m.x_sd_ddot),
        float(m.lambda_d),
        float(m.lambda_d_dot),
    )


MAX_HOLD_S = 0.05  # extrapolate() never reaches further than this past a sample


def extrapolate(sample: Sample, dt: float) -> Sample:
    """The sample ``dt`` seconds later by a second-order hold (x_sd, x_sd_dot from x_sd_ddot;
    lambda_d from lambda_d_dot), for a consumer sampling faster than the designer publishes.
    ``dt`` is clamped to [0, MAX_HOLD_S]; an idle sample is returned as it is."""
    if sample.phase == PHASE_IDLE or dt <= 0.0:
        return sample
    dt = min(dt, MAX_HOLD_S)
    (u, v), (du, dv), (ddu, ddv) = sample.x_sd, sample.x_sd_dot, sample.x_sd_ddot
    h = 0.5 * dt * dt
    return sample._replace(
        x_sd=(u + du * dt + ddu * h, v + dv * dt + ddv * h),
        x_sd_dot=(du + ddu * dt, dv + ddv * dt),
        lambda_d=max(0.0, sample.lambda_d + sample.lambda_d_dot * dt),
    )


def blend(tau: float) -> tuple[float, float, float]:
    """Quintic minimum-jerk blend: (s, ds/dtau, d²s/dtau²) at tau in [0, 1] (clamped)."""
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0, 0.0
    t2 = tau * tau
    s = t2 * tau * (10.0 + tau * (-15.0 + 6.0 * tau))
    ds = t2 * (30.0 + tau * (-60.0 + 30.0 * tau))
    dds = tau * (60.0 + tau * (-180.0 + 120.0 * tau))
    return s, ds, dds


# ---- parsing helpers -------------------------------------------------------------------------
def _fmt(x: Any) -> str:
    if isinstance(x, tuple):
        return "(" + ", ".join(_fmt(v) for v in x) + ")"
    if isinstance(x, float):
        return repr(round(x, 6))
    return repr(x)


def _mapping(path: str, value: Any, allowed: Sequence[str], required: Sequence[str]) -> dict:
    if not isinstance(value, Mapping):
        raise TaskError(path, f"expected a mapping with keys {', '.join(allowed)}, got {value!r}")
    for key in value:
        if key not in allowed:
            raise TaskError(path, f"unknown key {key!r} (allowed: {', '.join(allowed)})")
    for key in required:
        if key not in value:
            raise TaskError(f"{path}.{key}", "is required")
    return dict(value)


def _number(path: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TaskError(path, f"expected a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise TaskError(path, f"must be finite, got {value!r}")
    return x


def _pair(path: str, value: Any) -> tuple[float, float]:
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise TaskError(path, f"expected a list of 2 numbers, got {value!r}")
    return (_number(f"{path}[0]", value[0]), _number(f"{path}[1]", value[1]))


def _string(path: str, value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise TaskError(path, f"expected a non-empty string, got {value!r}")
    return value


@dataclass(frozen=True)
class Task:
    """A validated task. Build it with :meth:`from_yaml` or :meth:`from_dict`.

    Attributes:
        name: task name (published in every sample).
        segments: the segments, in order.
        start: [px] explicit start point, or None for ``start: current`` (the tool tip's
            position when the task starts; see :meth:`bind`).
        surface: the constraint surface, or None for a task without contact.
        limits: what the task was validated against.
    """

    name: str
    segments: tuple[Segment, ...]
    start: tuple[float, float] | None
    surface: Surface | None
    limits: Limits

    @property
    def duration_s(self) -> float:
        """[s] total duration of the segments."""
        return sum(s.duration_s for s in self.segments)

    @property
    def starts_at_current(self) -> bool:
        """True for ``start: current``: :meth:`bind` needs the tool tip's position."""
        return self.start is None

    @classmethod
    def from_yaml(cls, text: str, limits: Limits | None = None) -> Task:
        """Parse and validate a task document (see the module docstring); raise TaskError."""
        if not isinstance(text, str):
            raise TaskError("yaml", f"expected text, got {type(text).__name__}")
        try:
            doc = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
            problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
            raise TaskError("yaml", f"not valid YAML{where}: {problem}") from None
        if doc is None:
            raise TaskError("yaml", "the document is empty; expected a mapping with key 'task'")
        return cls.from_dict(doc, limits)

    @classmethod
    def from_dict(cls, doc: Any, limits: Limits | None = None) -> Task:
        """Validate a parsed task document ``{"task": {...}}``; raise TaskError naming the
        offending field path and value."""
        limits = Limits() if limits is None else limits
        limits.validate()
        top = _mapping("(document)", doc, _TOP_KEYS, _TOP_KEYS)
        t = _mapping("task", top["task"], _TASK_KEYS, ("name", "segments"))
        name = _string("task.name", t["name"])

        surface = None
        if t.get("surface") is not None:
            s = _mapping("task.surface", t["surface"], _SURFACE_KEYS, ("v_px",))
            v_px = _number("task.surface.v_px", s["v_px"])
            if not (0.0 <= v_px <= limits.camera.height - 1):
                raise TaskError(
                    "task.surface.v_px",
                    f"{_fmt(v_px)} is outside the image rows " f"[0, {limits.camera.height - 1}]",
                )
            tol = _number("task.surface.tolerance_px", s.get("tolerance_px", 0.5))
            over = _number("task.surface.overshoot_max_px", s.get("overshoot_max_px", 3.0))
            for key, val in (("tolerance_px", tol), ("overshoot_max_px", over)):
                if not (0.0 <= val <= 50.0):
                    raise TaskError(f"task.surface.{key}", f"{_fmt(val)} is outside [0, 50] px")
            surface = Surface(v_px, tol, over)

        start_raw = t.get("start", "current")
        if start_raw == "current":
            start = None
        elif isinstance(start_raw, list | tuple):
            start = _pair("task.start", start_raw)
        else:
            raise TaskError("task.start", f"expected 'current' or [u, v], got {start_raw!r}")

        raw_segments = t["segments"]
        if not isinstance(raw_segments, list) or not raw_segments:
            raise TaskError("task.segments", f"expected a non-empty list, got {raw_segments!r}")
        if len(raw_segments) > 1000:
            raise TaskError("task.segments", f"{len(raw_segments)} segments is more than 1000")
        segments = []
        for i, raw in enumerate(raw_segments):
            path = f"task.segments[{i}]"
            d = _mapping(path, raw, _SEGMENT_KEYS, ("type", "duration_s", "to"))
            seg_name = _string(f"{path}.name", d["name"]) if "name" in d else f"segment{i}"
            typ = d["type"]
            if typ not in SEGMENT_TYPES:
                raise TaskError(
                    f"{path}.type", f"{typ!r} is not one of {', '.join(SEGMENT_TYPES)}"
                )
            if typ in ("approach", "constrained") and surface is None:
                raise TaskError(f"{path}.type", f"{typ!r} needs task.surface")
            dur = _number(f"{path}.duration_s", d["duration_s"])
            if not (0.0 < dur <= limits.max_duration_s):
                raise TaskError(
                    f"{path}.duration_s",
                    f"{_fmt(dur)} s must be > 0 and <= " f"{_fmt(limits.max_duration_s)} s",
                )
            to = _pair(f"{path}.to", d["to"])
            if typ == "constrained":
                if "force_N" not in d:
                    raise TaskError(f"{path}.force_N", "is required for a constrained segment")
                force = _pair(f"{path}.force_N", d["force_N"])
                for j, f in enumerate(force):
                    if not (0.0 <= f <= limits.force_max_N):
                        raise TaskError(
                            f"{path}.force_N[{j}]",
                            f"{_fmt(f)} N is outside [0, {_fmt(limits.force_max_N)}] N",
                        )
            else:
                if "force_N" in d:
                    raise TaskError(
                        f"{path}.force_N", f"only constrained segments exert a force ({typ!r})"
                    )
                force = (0.0, 0.0)
            segments.append(Segment(seg_name, typ, dur, to, force))

        task = cls(name, tuple(segments), start, surface, limits)
        if start is not None:
            task._check_point("task.start", start)
        prev_force = 0.0
        for i, seg in enumerate(task.segments):
            path = f"task.segments[{i}]"
            task._check_point(f"{path}.to", seg.to)
            if seg.type == "constrained":
                task._check_on_surface(f"{path}.to", seg.to, task.surface.tolerance_px)
            if abs(seg.force_N[0] - prev_force) > _FORCE_CONTINUITY_N:
                before = f"the end of task.segments[{i - 1}]" if i else "the start"
                if seg.type == "constrained":
                    raise TaskError(
                        f"{path}.force_N[0]",
                        f"{_fmt(seg.force_N[0])} N does not continue the force at {before} "
                        f"({_fmt(prev_force)} N); the force profile must be continuous",
                    )
                raise TaskError(
                    f"{path}.type",
                    f"a {seg.type} segment has no force, but {before} asks for "
                    f"{_fmt(prev_force)} N; end the constrained segment at 0 N first",
                )
            prev_force = seg.force_N[1]
        for i in range(1, len(task.segments)):
            task._check_segment(i, task.segments[i - 1].to)
        if start is not None:
            task._check_segment(0, start)
        return task

    # -- geometric checks --------------------------------------------------------------------
    def _check_point(self, path: str, p: tuple[float, float]) -> None:
        cam = self.limits.camera
        u, v = p
        if not (0.0 <= u <= cam.width - 1 and 0.0 <= v <= cam.height - 1):
            raise TaskError(
                path,
                f"{_fmt(p)} is outside the {cam.width}x{cam.height} image "
                f"(u in [0, {cam.width - 1}], v in [0, {cam.height - 1}])",
            )
        if self.surface is not None and v > self.surface.v_px + self.surface.overshoot_max_px:
            raise TaskError(
                path,
                f"{_fmt(p)} is inside the surface: v must be <= v_px + overshoot_max_px = "
                f"{_fmt(self.surface.v_px + self.surface.overshoot_max_px)} px",
            )
        self._check_reach(path, p)

    def _check_on_surface(self, path: str, p: tuple[float, float], allowed: float) -> None:
        off = p[1] - self.surface.v_px
        if off < -self.surface.tolerance_px or off > allowed:
            raise TaskError(
                path,
                f"{_fmt(p)} is not on the surface line v = {_fmt(self.surface.v_px)} px "
                f"(off by {_fmt(off)} px, allowed [{_fmt(-self.surface.tolerance_px)}, "
                f"{_fmt(allowed)}] px): constrained segments must lie on the surface",
            )

    def _check_reach(
        self,
        path: str,
        p: tuple[float, float],
        what: str | None = None,
        xb: tuple[float, float] | None = None,
    ) -> None:
        """Reach and singularity of image point ``p`` (base-frame point ``xb`` if known);
        ``what`` describes the path it is on."""
        lim = self.limits
        if xb is None:
            b = unproject(lim.camera, np.array(p, float))
            xb = (float(b[0]), float(b[1]))
        r = math.hypot(xb[0], xb[1])
        lo, hi = lim.radius_range
        subject, at = (_fmt(p), "") if what is None else (what, f" at {_fmt(p)} px")
        if not (lo <= r <= hi):
            raise TaskError(
                path,
                f"{subject} is out of reach{at}: base-frame radius {r:.4f} m is outside "
                f"[{lo:.4f}, {hi:.4f}] m (l1 = {lim.l1}, l2 = {lim.l2}, margin "
                f"{lim.reach_margin_m} m)",
            )
        sq = lim.sin_q2(r)
        if sq <= lim.min_abs_sin_q2:
            raise TaskError(
                path,
                f"{subject} is too close to the elbow singularity{at}: |sin q2| = "
                f"{sq:.4f} <= {lim.min_abs_sin_q2}",
            )

    def _check_segment(self, i: int, p0: tuple[float, float]) -> None:
        """The path of segment ``i`` from ``p0``: surface rules and reach along the way."""
        seg = self.segments[i]
        path = f"task.segments[{i}]"
        if seg.type == "constrained":
            prev = self.segments[i - 1] if i > 0 else None
            allowed = (
                self.surface.overshoot_max_px
                if prev is not None and prev.type != "constrained"
                else self.surface.tolerance_px
            )
            what = f"the end of task.segments[{i - 1}]" if prev is not None else "the start"
            off = p0[1] - self.surface.v_px
            if off < -self.surface.tolerance_px or off > allowed:
                raise TaskError(
                    path,
                    f"a constrained segment must start on the surface v = "
                    f"{_fmt(self.surface.v_px)} px, but it starts at {_fmt(p0)} ({what}, off "
                    f"by {_fmt(off)} px, allowed [{_fmt(-self.surface.tolerance_px)}, "
                    f"{_fmt(allowed)}] px)",
                )
        du, dv = seg.to[0] - p0[0], seg.to[1] - p0[1]
        length = math.hypot(du, dv)
        n = max(2, int(math.ceil(length / self.limits.path_step_px)) + 1)
        taus = [k / (n - 1) for k in range(n)]
        # the point of the (base-frame, hence image) line closest to the robot base
        b0 = unproject(self.limits.camera, np.array(p0, float))
        b1 = unproject(self.limits.camera, np.array(seg.to, float))
        d = b1 - b0
        dd = float(d @ d)
        if dd > 0:
            taus.append(min(1.0, max(0.0, -float(b0 @ d) / dd)))
        label = f"the path from {_fmt(p0)} to {_fmt(seg.to)}"
        for tau in taus:  # eq. (7) is affine: the image line is a base-frame line
            p = (p0[0] + du * tau, p0[1] + dv * tau)
            xb = (float(b0[0] + d[0] * tau), float(b0[1] + d[1] * tau))
            self._check_reach(path, p, label, xb)

    def bind(self, start: Sequence[float] | None = None) -> Trajectory:
        """The trajectory of this task from ``start`` (required for ``start: current``,
        ignored otherwise). Raises TaskError (field ``start``) if the first segment cannot be
        run from there."""
        if self.start is not None:
            return Trajectory(self, self.start)
        if start is None:
            raise TaskError("start", "the task starts at the current position, which is unknown")
        p0 = (float(start[0]), float(start[1]))
        try:
            self._check_point("start", p0)
            self._check_segment(0, p0)
        except TaskError as exc:
            raise TaskError("start", f"cannot start from the current position: {exc}") from None
        return Trajectory(self, p0)


class Trajectory:
    """The C²-smooth trajectory of a task from a known start point. Build with
    :meth:`Task.bind`. :meth:`sample` is pure: the same ``t`` always gives the same sample."""

    def __init__(self, task: Task, start: tuple[float, float]) -> None:
        self.task = task
        self.start = (float(start[0]), float(start[1]))
        self._t0: list[float] = []
        # per segment: (t0, T, u0, du, v0, dv, f0, df, phase)
        self._seg: list[tuple[float, ...]] = []
        t = 0.0
        p = self.start
        for seg in task.segments:
            self._t0.append(t)
            self._seg.append(
                (
                    t,
                    seg.duration_s,
                    p[0],
                    seg.to[0] - p[0],
                    p[1],
                    seg.to[1] - p[1],
                    seg.force_N[0],
                    seg.force_N[1] - seg.force_N[0],
                    seg.phase,
                )
            )
            t += seg.duration_s
            p = seg.to
        self.duration_s = t
        last = task.segments[-1]
        n = len(task.segments) - 1
        self._end = Sample(last.phase, last.to, (0.0, 0.0), (0.0, 0.0), last.force_N[1], 0.0, n)
        first = task.segments[0]
        self._begin = Sample(
            first.phase, self.start, (0.0, 0.0), (0.0, 0.0), first.force_N[0], 0.0, 0
        )

    @property
    def end_point(self) -> tuple[float, float]:
        """[px] where the trajectory ends (and holds)."""
        return self._end.x_sd

    def segment_index(self, t: float) -> int:
        """Index of the segment running at task time ``t`` (clamped to the first/last)."""
        if t <= 0.0:
            return 0
        if t >= self.duration_s:
            return len(self._seg) - 1
        return bisect.bisect_right(self._t0, t) - 1

    def sample(self, t: float) -> Sample:
        """The desired sample at task time ``t`` [s]: before 0 the start, after the end the
        end point held (same phase, zero velocity and force rate)."""
        if not t < self.duration_s:
            if t != t:
                raise ValueError(f"Trajectory.sample: t must be a number, got {t!r}")
            return self._end
        if t <= 0.0:
            return self._begin
        k = bisect.bisect_right(self._t0, t) - 1
        t0, T, u0, du, v0, dv, f0, df, phase = self._seg[k]
        s, ds, dds = blend((t - t0) / T)
        ds /= T
        dds /= T * T
        return Sample(
            phase,
            (u0 + du * s, v0 + dv * s),
            (du * ds, dv * ds),
            (du * dds, dv * dds),
            f0 + df * s,
            df * ds,
            k,
        )
