"""Sweep specs: what `visforce sweep` draws, over which episode, and how a study searches.

A spec is one YAML file (``config/sweeps/*.yaml``), every key checked and a bad one named::

    sweep:
      name: paper1_mc                # the output directory's default name and the study's
      task: constrained              # constrained (paper 1, visforce_bringup.episode) |
                                     # servo (paper 2, visforce_bringup.sipvs_episode)
      draws: 100                     # Monte Carlo draws (--draws overrides)
      seed: 0                        # draw i's parameters come from default_rng([seed, i])
      noise_seed_start: 1            # draw i runs with noise seed noise_seed_start + i
      fixed:                         # values every run takes (namespaced names, below)
        episode.duration_s: 12.5
      parameters:                    # drawn anew for every draw
        estimate.l1: {uniform: [-0.1, 0.1]}
        sim.payload_kg: {uniform: [0.0, 0.5]}
        sim.lugre.Fc: {normal: [1.0, 0.1], relative: true, clip: [0.5, 1.5]}
        sim.jr3.force_noise_std: {choice: [0.02, 0.05, 0.1]}
      cases:                         # instead of `parameters`: explicit draws, each with its
        - {seed: 1, params: {controller.estimate_signs: [1, -1, 1, 1, -1, 1]}}   # noise seed
      grid:                          # optional: every combination runs every draw
        controller.K_d: [[5.3, 0.77], [4.0, 0.5]]
      study:                         # `visforce sweep --study`: an Optuna search (TPE)
        trials: 12
        draws_per_trial: 4           # each trial runs draws 0 .. n-1 (the same for every trial)
        aggregate: mean              # mean | worst over a trial's draws
        objectives: [force_rms_error_N, image_rms_error_px]   # each minimised
        sampler_seed: 0
        space:
          controller.alpha: {float: [5.0, 40.0], log: true}
          controller.K_d[0]: {float: [2.0, 8.0]}

Names are ``namespace.key``; ``key[i]`` sets element i of a vector parameter.
* constrained: ``sim.*`` any :class:`~visforce_sim.station.StationConfig` key (dotted:
  ``sim.lugre.Fc``, ``sim.jr3.force_bias_max``, ``sim.wall_v_px``, ``sim.payload_kg``);
  ``controller.*`` any :class:`~visforce_control.constrained_control.ControllerConfig`
  key, over ``config/controller.yaml``; ``estimate.<p>`` the controller estimate's relative
  error of p in l1, l2, alpha_s, h, theta, beta_s (a spec giving any sets all six, the others
  0; it becomes ``estimate_error`` = the largest |error| and ``estimate_signs`` = each error
  over it); ``episode.*`` a field of :class:`~visforce_bringup.episode.EpisodeConfig`
  (``pixel_noise_px``, ``vision_delay_s``, ``duration_s`` ...).
* servo: ``station.*`` any :class:`~visforce_sim.eyeinhand.EyeInHandConfig` key (dotted:
  ``station.target.position[2]``: the plate's height, so the depths); ``servo.*`` any
  :class:`~visforce_control.servo.session.ServoConfig` key (``servo.d_star0``: the initial
  depth estimate); ``episode.*`` a field of
  :class:`~visforce_bringup.sipvs_episode.EihEpisodeConfig` (``task``, ``pixel_noise_px``,
  ``focal_error``: the calibration's relative focal-length error ...).

Distributions: ``uniform: [lo, hi]``, ``normal: [mean, std]`` (optional ``clip: [lo, hi]``),
``choice: [v, ...]``; ``relative: true`` multiplies the nominal value (every element of a
vector by the one draw). A plain value in ``fixed`` (or a case's ``params``) is taken as it is.

Everything here is plain Python: no engine, no episode, no rclpy. Draws depend only on
(seed, index), never on how many draws there are or where they run.
"""

from __future__ import annotations

import hashlib
import itertools
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

TASKS = ("constrained", "servo")
NAMESPACES = {
    "constrained": ("sim", "controller", "estimate", "episode"),
    "servo": ("station", "servo", "episode"),
}
ESTIMATE_KEYS = ("l1", "l2", "alpha_s", "h", "theta", "beta_s")
_NAME = re.compile(r"^([a-z]+)\.([A-Za-z_][A-Za-z0-9_.]*?)(?:\[(\d+)\])?$")
MAX_DRAWS = 1_000_000


class SpecError(ValueError):
    """A malformed sweep spec; the message names the key."""


@dataclass(frozen=True)
class Name:
    """A parsed ``namespace.key[index]``."""

    namespace: str
    key: str
    index: int | None = None

    @classmethod
    def parse(cls, text: str, task: str, where: str) -> Name:
        m = _NAME.match(str(text))
        if not m:
            raise SpecError(f"{where}: {text!r} is not namespace.key or namespace.key[i]")
        ns, key, idx = m.group(1), m.group(2), m.group(3)
        if ns not in NAMESPACES[task]:
            raise SpecError(
                f"{where}: {text!r}: namespace {ns!r} is not one of {', '.join(NAMESPACES[task])}"
                f" (task {task})"
            )
        if ns == "estimate" and (key not in ESTIMATE_KEYS or idx is not None):
            raise SpecError(
                f"{where}: {text!r}: estimate.<p> with p in {', '.join(ESTIMATE_KEYS)}"
            )
        return cls(ns, key, None if idx is None else int(idx))

    def __str__(self) -> str:
        return f"{self.namespace}.{self.key}" + ("" if self.index is None else f"[{self.index}]")


@dataclass(frozen=True)
class Dist:
    """One parameter's distribution."""

    kind: str  # uniform | normal | choice
    args: tuple
    relative: bool = False
    clip: tuple[float, float] | None = None

    @classmethod
    def parse(cls, d: Any, where: str) -> Dist:
        if not isinstance(d, Mapping):
            raise SpecError(f"{where}: expected a mapping like {{uniform: [lo, hi]}}, got {d!r}")
        kinds = [k for k in ("uniform", "normal", "choice") if k in d]
        extra = set(d) - {"uniform", "normal", "choice", "relative", "clip"}
        if extra:
            raise SpecError(f"{where}: unknown key {sorted(extra)[0]!r}")
        if len(kinds) != 1:
            raise SpecError(f"{where}: give exactly one of uniform, normal, choice")
        kind, args = kinds[0], d[kinds[0]]
        if not isinstance(args, list | tuple) or not args:
            raise SpecError(f"{where}.{kind}: expected a list")
        if kind in ("uniform", "normal"):
            if len(args) != 2 or not all(_is_num(a) for a in args):
                raise SpecError(f"{where}.{kind}: expected two numbers, got {args!r}")
            a, b = float(args[0]), float(args[1])
            if kind == "uniform" and not a <= b:
                raise SpecError(f"{where}.uniform: lo > hi ({a} > {b})")
            if kind == "normal" and not b >= 0:
                raise SpecError(f"{where}.normal: std must be >= 0, got {b}")
            args = (a, b)
        clip = d.get("clip")
        if clip is not None:
            if not (isinstance(clip, list | tuple) and len(clip) == 2 and all(map(_is_num, clip))):
                raise SpecError(f"{where}.clip: expected [lo, hi]")
            if not float(clip[0]) <= float(clip[1]):
                raise SpecError(f"{where}.clip: lo > hi")
            clip = (float(clip[0]), float(clip[1]))
        rel = d.get("relative", False)
        if not isinstance(rel, bool):
            raise SpecError(f"{where}.relative: expected true or false")
        return cls(kind, tuple(args), rel, clip)

    def draw(self, rng: np.random.Generator) -> Any:
        """One value (a float for uniform/normal; a choice as written)."""
        if self.kind == "uniform":
            v = float(rng.uniform(self.args[0], self.args[1]))
        elif self.kind == "normal":
            v = float(rng.normal(self.args[0], self.args[1]))
        else:
            v = self.args[int(rng.integers(len(self.args)))]
        if self.clip is not None and _is_num(v):
            v = min(max(float(v), self.clip[0]), self.clip[1])
        return v


@dataclass(frozen=True)
class Space:
    """One dimension of a study's search space."""

    kind: str  # float | int | categorical
    args: tuple
    log: bool = False

    @classmethod
    def parse(cls, d: Any, where: str) -> Space:
        if not isinstance(d, Mapping):
            raise SpecError(
                f"{where}: expected {{float: [lo, hi]}}, {{int: ...}} or {{choice: ...}}"
            )
        extra = set(d) - {"float", "int", "choice", "log"}
        if extra:
            raise SpecError(f"{where}: unknown key {sorted(extra)[0]!r}")
        kinds = [k for k in ("float", "int", "choice") if k in d]
        if len(kinds) != 1:
            raise SpecError(f"{where}: give exactly one of float, int, choice")
        kind, args = kinds[0], d[kinds[0]]
        if not isinstance(args, list | tuple) or not args:
            raise SpecError(f"{where}.{kind}: expected a list")
        log = d.get("log", False)
        if kind in ("float", "int"):
            if len(args) != 2 or not all(map(_is_num, args)) or not args[0] < args[1]:
                raise SpecError(f"{where}.{kind}: expected [lo, hi] with lo < hi, got {args!r}")
            if log and not args[0] > 0:
                raise SpecError(f"{where}: log needs lo > 0")
        return cls("categorical" if kind == "choice" else kind, tuple(args), bool(log))


@dataclass(frozen=True)
class Study:
    trials: int
    draws_per_trial: int
    aggregate: str
    objectives: tuple[str, ...]
    sampler_seed: int
    space: dict[str, Space]


@dataclass(frozen=True)
class Case:
    """One run of a sweep: an id, its noise seed and its namespaced parameter values."""

    case_id: str
    draw: int  # the draw's index (0-based)
    seed: int  # the episode's noise seed
    params: dict[str, Any]
    grid_point: int | None = None
    trial: int | None = None


@dataclass(frozen=True)
class SweepSpec:
    name: str
    task: str
    draws: int
    seed: int = 0
    noise_seed_start: int = 1
    fixed: dict[str, Any] = field(default_factory=dict)
    parameters: dict[str, Dist] = field(default_factory=dict)
    cases: tuple[tuple[int, dict[str, Any]], ...] = ()
    grid: dict[str, tuple] = field(default_factory=dict)
    study: Study | None = None
    source: str = ""  # the YAML text it was read from (hashed for resume)

    # -- reading -------------------------------------------------------------------------
    @classmethod
    def from_yaml(cls, text: str, where: str = "spec") -> SweepSpec:
        import yaml

        try:
            doc = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise SpecError(f"{where}: not YAML ({exc})") from None
        if not isinstance(doc, Mapping) or set(doc) != {"sweep"}:
            raise SpecError(f"{where}: the top level must be the single key 'sweep'")
        s = doc["sweep"]
        if not isinstance(s, Mapping):
            raise SpecError(f"{where}: sweep must be a mapping")
        known = {"name", "task", "draws", "seed", "noise_seed_start", "fixed", "parameters",
                 "cases", "grid", "study"}  # fmt: skip
        extra = set(s) - known
        if extra:
            raise SpecError(f"sweep.{sorted(extra)[0]}: unknown key")
        name = s.get("name")
        if not isinstance(name, str) or not re.match(r"^[A-Za-z0-9_.-]+$", name):
            raise SpecError("sweep.name: required, letters, digits, _ . - only")
        task = s.get("task")
        if task not in TASKS:
            raise SpecError(f"sweep.task: one of {', '.join(TASKS)}, got {task!r}")
        seed = _int(s.get("seed", 0), "sweep.seed", 0, 2**31 - 1)
        nss = _int(s.get("noise_seed_start", 1), "sweep.noise_seed_start", 0, 2**31 - 1)
        fixed = {}
        for k, v in _mapping(s.get("fixed", {}), "sweep.fixed").items():
            fixed[str(Name.parse(k, task, "sweep.fixed"))] = _plain(v, f"sweep.fixed.{k}")
        params = {}
        for k, v in _mapping(s.get("parameters", {}), "sweep.parameters").items():
            n = str(Name.parse(k, task, "sweep.parameters"))
            params[n] = Dist.parse(v, f"sweep.parameters.{k}")
        cases: list[tuple[int, dict[str, Any]]] = []
        raw_cases = s.get("cases", [])
        if not isinstance(raw_cases, list):
            raise SpecError("sweep.cases: expected a list")
        for i, c in enumerate(raw_cases):
            w = f"sweep.cases[{i}]"
            if not isinstance(c, Mapping) or set(c) - {"seed", "params"} or "seed" not in c:
                raise SpecError(f"{w}: expected {{seed: N, params: {{...}}}}")
            cp = {}
            for k, v in _mapping(c.get("params", {}), f"{w}.params").items():
                cp[str(Name.parse(k, task, f"{w}.params"))] = _plain(v, f"{w}.params.{k}")
            cases.append((_int(c["seed"], f"{w}.seed", 0, 2**31 - 1), cp))
        if cases and params:
            raise SpecError("sweep: give either parameters (random draws) or cases, not both")
        default_draws = len(cases) if cases else 1
        draws = _int(s.get("draws", default_draws), "sweep.draws", 1, MAX_DRAWS)
        if cases and draws > len(cases):
            raise SpecError(f"sweep.draws: {draws} > the {len(cases)} cases given")
        grid = {}
        for k, v in _mapping(s.get("grid", {}), "sweep.grid").items():
            n = str(Name.parse(k, task, "sweep.grid"))
            if not isinstance(v, list) or not v:
                raise SpecError(f"sweep.grid.{k}: expected a non-empty list of values")
            grid[n] = tuple(_plain(x, f"sweep.grid.{k}") for x in v)
        study = None
        if "study" in s:
            study = _study(s["study"], task)
        spec = cls(name, task, draws, seed, nss, fixed, params, tuple(cases), grid, study, text)
        overlap = (set(fixed) & set(params)) | (set(grid) & (set(fixed) | set(params)))
        if study is not None:
            overlap |= set(study.space) & (set(fixed) | set(params) | set(grid))
        if overlap:
            raise SpecError(f"sweep: {sorted(overlap)[0]} is given in two sections")
        return spec

    @classmethod
    def load(cls, path: str | Path) -> SweepSpec:
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as exc:
            raise SpecError(f"{p}: {exc.strerror or exc}") from None
        return cls.from_yaml(text, str(p))

    @property
    def digest(self) -> str:
        """What resuming checks: the spec's text (a different spec never mixes into a table)."""
        return hashlib.sha256(self.source.encode()).hexdigest()[:16]

    # -- cases ---------------------------------------------------------------------------
    def draw(self, i: int) -> Case:
        """Draw ``i`` (0-based): its parameters from ``default_rng([seed, i])``, in the spec's
        order, so a draw never depends on the number of draws or on where it runs."""
        if self.cases:
            seed, params = self.cases[i]
            return Case(f"d{i:04d}", i, seed, {**self.fixed, **params})
        rng = np.random.default_rng([self.seed, i])
        values = {name: d.draw(rng) for name, d in self.parameters.items()}
        relative = {n for n, d in self.parameters.items() if d.relative}
        return Case(
            f"d{i:04d}",
            i,
            self.noise_seed_start + i,
            {**self.fixed, **values, **{f"{n}#relative": True for n in relative}},
        )

    def grid_points(self) -> list[dict[str, Any]]:
        if not self.grid:
            return [{}]
        keys = list(self.grid)
        return [
            dict(zip(keys, combo, strict=True)) for combo in itertools.product(*self.grid.values())
        ]

    def monte_carlo(self, draws: int | None = None) -> list[Case]:
        """Every (grid point, draw) case of the Monte Carlo, grid-major."""
        n = self.draws if draws is None else draws
        if self.cases and n > len(self.cases):
            raise SpecError(f"--draws {n}: the spec lists {len(self.cases)} cases")
        out = []
        points = self.grid_points()
        for g, point in enumerate(points):
            for i in range(n):
                c = self.draw(i)
                if self.grid:
                    c = Case(f"g{g:03d}-{c.case_id}", c.draw, c.seed, {**c.params, **point}, g)
                out.append(c)
        return out

    def trial_cases(self, trial: int, values: Mapping[str, Any]) -> list[Case]:
        """A study trial's batch: draws 0 .. draws_per_trial-1 with the trial's values."""
        assert self.study is not None
        out = []
        for i in range(self.study.draws_per_trial):
            c = self.draw(i)
            out.append(
                Case(
                    f"t{trial:04d}-{c.case_id}",
                    c.draw,
                    c.seed,
                    {**c.params, **values},
                    None,
                    trial,
                )
            )
        return out


def split_params(params: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """{"sim.lugre.Fc#relative": True, "sim.lugre.Fc": 1.1, "controller.K_d[0]": 3} ->
    {"sim": {"lugre.Fc": (1.1, relative)}, ...}: namespaced values grouped, each as
    (value, index, relative)."""
    out: dict[str, dict[str, Any]] = {}
    for name, value in params.items():
        if name.endswith("#relative"):
            continue
        m = _NAME.match(name)
        assert m, name
        ns, key, idx = m.group(1), m.group(2), m.group(3)
        rel = bool(params.get(f"{name}#relative", False))
        out.setdefault(ns, {})[key if idx is None else f"{key}[{idx}]"] = (
            value,
            None if idx is None else int(idx),
            rel,
        )
    return out


def apply_values(base: Mapping[str, Any], items: Mapping[str, tuple], where: str) -> dict:
    """``base`` (a flat dotted mapping of nominal values) with ``items`` of :func:`split_params`
    applied: plain values replace, ``relative`` ones multiply the nominal, ``key[i]`` sets one
    element. Raises SpecError naming a key the base does not have."""
    out = {k: (list(v) if isinstance(v, tuple | list) else v) for k, v in base.items()}
    for name, (value, idx, rel) in items.items():
        key = name.split("[", 1)[0]
        if key not in out:
            raise SpecError(f"{where}.{key}: not a parameter here")
        nominal = out[key]
        if idx is not None:
            if not isinstance(nominal, list) or idx >= len(nominal):
                raise SpecError(f"{where}.{name}: {key} is not a vector with element {idx}")
            nominal[idx] = nominal[idx] * float(value) if rel else value
        elif rel:
            if isinstance(nominal, list):
                out[key] = [float(x) * float(value) for x in nominal]
            else:
                out[key] = float(nominal) * float(value)
        else:
            out[key] = value
    return out


def estimate_from_errors(errors: Mapping[str, float]) -> tuple[float, tuple[float, ...]]:
    """Relative errors of l1, l2, alpha_s, h, theta, beta_s (missing = 0) as the controller's
    ``estimate_error`` (the largest |error|) and ``estimate_signs`` (each over it)."""
    e = [float(errors.get(k, 0.0)) for k in ESTIMATE_KEYS]
    big = max(abs(x) for x in e)
    if big == 0.0:
        return 0.0, (1.0,) * 6
    return big, tuple(x / big for x in e)


def jsonable(v: Any) -> Any:
    """Numpy scalars and arrays as plain Python, for the table and the journal."""
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, tuple):
        return [jsonable(x) for x in v]
    if isinstance(v, list):
        return [jsonable(x) for x in v]
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    return v


def _study(d: Any, task: str) -> Study:
    d = _mapping(d, "sweep.study")
    extra = set(d) - {"trials", "draws_per_trial", "aggregate", "objectives", "sampler_seed",
                      "space"}  # fmt: skip
    if extra:
        raise SpecError(f"sweep.study.{sorted(extra)[0]}: unknown key")
    trials = _int(d.get("trials", 10), "sweep.study.trials", 1, 100_000)
    dpt = _int(d.get("draws_per_trial", 1), "sweep.study.draws_per_trial", 1, 10_000)
    agg = d.get("aggregate", "mean")
    if agg not in ("mean", "worst"):
        raise SpecError("sweep.study.aggregate: mean or worst")
    objs = d.get("objectives")
    if not isinstance(objs, list) or not objs or not all(isinstance(o, str) for o in objs):
        raise SpecError("sweep.study.objectives: a non-empty list of metric names")
    seed = _int(d.get("sampler_seed", 0), "sweep.study.sampler_seed", 0, 2**31 - 1)
    space = {}
    for k, v in _mapping(d.get("space", {}), "sweep.study.space").items():
        space[str(Name.parse(k, task, "sweep.study.space"))] = Space.parse(
            v, f"sweep.study.space.{k}"
        )
    if not space:
        raise SpecError("sweep.study.space: at least one dimension")
    return Study(trials, dpt, agg, tuple(objs), seed, space)


def _mapping(v: Any, where: str) -> Mapping:
    if v is None:
        return {}
    if not isinstance(v, Mapping):
        raise SpecError(f"{where}: expected a mapping")
    return v


def _is_num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(float(v))


def _int(v: Any, where: str, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise SpecError(f"{where}: expected an integer in [{lo}, {hi}], got {v!r}")
    return int(v)


def _plain(v: Any, where: str) -> Any:
    """A value as YAML gave it (numbers finite, lists of plain values)."""
    if isinstance(v, float) and not math.isfinite(v):
        raise SpecError(f"{where}: not finite")
    if isinstance(v, list):
        return [_plain(x, where) for x in v]
    if isinstance(v, Mapping):
        raise SpecError(f"{where}: a mapping is not a value (use dotted names)")
    return v
