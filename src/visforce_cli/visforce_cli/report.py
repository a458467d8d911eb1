"""``visforce report``: plot bag fields against time, and run named reports.

    visforce report BAG --plot /jr3/wrench.wrench.force.z --plot /joint_states.position[0]
                        [-o plot.png] [--time stamp|log]
    visforce report BAG --report constrained_task -o runs/x/report [--option key=value ...]
    visforce report --list

``--plot /topic.field.path`` selects a numeric field of a recorded topic (the topic is the
longest recorded name that prefixes the path; index arrays with ``[i]``). Each path gets its
own axes in one PNG, against time in seconds from the start of the bag. The time of a sample
is the message's ``header.stamp`` when it has one (``--time stamp``, the default) or its log
(receive) time (``--time log``). Drawing uses matplotlib's Agg canvas: no display needed.

Reports are functions ``(bag: BagData, out_dir: Path, **options) -> dict``. A package offers
one through the Python entry point group ``visforce.reports`` (the entry point's name is the
report's name: ``constrained_task = visforce_bringup.reports:constrained_task_report`` in its
``setup.py``), or a script registers one with ``@register_report("name")``. The CLI imports no
package by name. :func:`load_series` is the helper reports use to read fields.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import sys
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from visforce_cli import bagio
from visforce_cli.bagio import BagData, BagError
from visforce_cli.common import EXIT_USAGE, fail
from visforce_runtime import msgutil

ReportFunction = Callable[..., dict]
REPORTS: dict[str, ReportFunction] = {}
"""Reports registered with :func:`register_report`."""
ENTRY_POINT_GROUP = "visforce.reports"
PROG = "visforce report"

Series = tuple[np.ndarray, np.ndarray]


class ReportError(BagError):
    """A plot or report cannot be made; the message names the field, topic or report."""


def register_report(name: str) -> Callable[[ReportFunction], ReportFunction]:
    """Decorator: register ``fn(bag, out_dir, **options) -> dict`` as report ``name``."""

    def decorate(fn: ReportFunction) -> ReportFunction:
        REPORTS[name] = fn
        return fn

    return decorate


def discover_reports() -> dict[str, ReportFunction]:
    """Every report: those registered in this process and those of the ``visforce.reports``
    entry point group. An entry point that fails to load is offered as a report that raises
    :class:`ReportError` naming it and the error, so one broken package hides no other."""
    found: dict[str, ReportFunction] = {}
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        try:
            found[ep.name] = ep.load()
        except Exception as exc:  # noqa: BLE001 - any import error of a plug-in

            def broken(*_: Any, _ep: Any = ep, _exc: Exception = exc, **__: Any) -> dict:
                raise ReportError(f"report '{_ep.name}' ({_ep.value}) failed to load: {_exc}")

            broken.__doc__ = f"(failed to load: {exc})"
            found[ep.name] = broken
    found.update(REPORTS)
    return found


def run_report(name: str, bag: BagData, out_dir: Path, **options: Any) -> dict:
    """Run registered report ``name``; writes into ``out_dir`` (created) and returns its dict."""
    reports = discover_reports()
    if name not in reports:
        known = ", ".join(sorted(reports)) or "(none)"
        raise ReportError(f"unknown report '{name}'; registered reports: {known}")
    out_dir.mkdir(parents=True, exist_ok=True)
    return reports[name](bag, out_dir, **options)


# --------------------------------------------------------------------------------------------
# Series
# --------------------------------------------------------------------------------------------


def split_plot_path(bag: BagData, path: str) -> tuple[str, str]:
    """``/topic/name.field.path`` -> (topic, field path): the longest recorded topic that
    prefixes the path. ReportError listing the recorded topics if none does."""
    text = path.strip()
    candidates = [t for t in bag.topics if text.startswith(t + ".") or text.startswith(t + "[")]
    if not candidates:
        if text in bag.topics:
            raise ReportError(f"'{path}': give a field of topic '{text}', e.g. '{text}.data'")
        raise ReportError(
            f"'{path}' names no recorded topic; recorded topics: "
            f"{', '.join(sorted(bag.topics)) or '(none)'}"
        )
    topic = max(candidates, key=len)
    rest = text[len(topic) :].lstrip(".")
    return topic, rest


def _stamp_ns(msg: Any) -> int | None:
    header = getattr(msg, "header", None)
    stamp = getattr(header, "stamp", None)
    if stamp is None or not hasattr(stamp, "nanosec"):
        return None
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def load_series(
    bag: BagData, paths: Sequence[str], time_source: str = "stamp"
) -> dict[str, Series]:
    """Read numeric fields from a bag: ``{path: (t, values)}``, ``t`` in seconds (float64,
    the header stamp if the message has one and ``time_source`` is ``"stamp"``, else the log
    time), in the bag's log-time order. Raises :class:`ReportError` naming a bad path/field."""
    from rclpy.serialization import deserialize_message  # C decoder; no node, no init

    if time_source not in ("stamp", "log"):
        raise ReportError(f"time source '{time_source}' is not 'stamp' or 'log'")
    by_topic: dict[str, list[tuple[str, list]]] = {}
    classes: dict[str, type] = {}
    for path in paths:
        topic, field = split_plot_path(bag, path)
        info = bag.topics[topic]
        try:
            cls = classes.setdefault(topic, msgutil.get_message_class(info.type))
            parts = msgutil.parse_field_path(field)
            leaf = msgutil.validate_field_path(cls, parts)
        except msgutil.MsgUtilError as exc:
            raise ReportError(f"'{path}': {exc}") from None
        if isinstance(leaf, type) or not _numeric_leaf(leaf):
            raise ReportError(
                f"'{path}': field '{field}' of {info.type} is not a number (index arrays with "
                "[i]; pick a leaf such as header.stamp.sec)"
            )
        by_topic.setdefault(topic, []).append((path, parts))
    times: dict[str, list[float]] = {p: [] for p in paths}
    values: dict[str, list[float]] = {p: [] for p in paths}
    for msg in bag.messages(list(by_topic)):
        decoded = deserialize_message(msg.data, classes[msg.topic])
        stamp = _stamp_ns(decoded) if time_source == "stamp" else None
        t = (stamp if stamp is not None else msg.log_time) / 1e9
        for path, parts in by_topic[msg.topic]:
            try:
                value = msgutil.get_field(decoded, parts)
            except msgutil.FieldPathError:
                continue  # e.g. index beyond a shorter sequence in this message
            if isinstance(value, bytes):  # an octet field
                value = value[0]
            times[path].append(t)
            values[path].append(float(value))
    return {
        p: (np.asarray(times[p], dtype=float), np.asarray(values[p], dtype=float)) for p in paths
    }


def _numeric_leaf(t: Any) -> bool:
    import rosidl_parser.definition as idl

    return isinstance(t, idl.BasicType) and t.typename not in ("char", "wchar")


def plot_fields(
    bag: BagData,
    paths: Sequence[str],
    out: Path,
    time_source: str = "stamp",
    title: str | None = None,
) -> dict[str, Series]:
    """Plot each path on its own axes (shared time axis) into PNG ``out``; returns the series
    exactly as plotted (``t`` in seconds since the bag start ``t0``, see :func:`load_series`)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not paths:
        raise ReportError("nothing to plot: give --plot /topic.field at least once")
    series = load_series(bag, paths, time_source)
    starts = [s[0][0] for s in series.values() if len(s[0])]
    t0 = min(starts) if starts else bag.start_ns / 1e9
    fig = Figure(figsize=(9, 2.2 * len(paths) + 0.8), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(paths), 1, sharex=True, squeeze=False)[:, 0]
    plotted: dict[str, Series] = {}
    for ax, path in zip(axes, paths, strict=True):
        t, v = series[path]
        plotted[path] = (t - t0, v)
        ax.plot(t - t0, v, lw=1.0)
        ax.set_ylabel(path, fontsize=8)
        ax.grid(True, alpha=0.3)
        if not len(t):
            ax.text(0.5, 0.5, "no samples", transform=ax.transAxes, ha="center")
    axes[-1].set_xlabel(f"time [s] ({'header.stamp' if time_source == 'stamp' else 'log time'})")
    fig.suptitle(title or str(bag.uri), fontsize=9)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    return plotted


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------


def _parse_options(items: Iterable[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip().isidentifier():
            raise ReportError(f"invalid --option '{item}': expected key=value")
        out[key.strip()] = yaml.safe_load(value) if value.strip() else ""
    return out


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG, description="Plot bag fields against time; run named reports."
    )
    parser.add_argument("bag", nargs="?", help="bag directory or .mcap file")
    parser.add_argument(
        "--plot", action="append", default=[], metavar="/TOPIC.FIELD", help="field to plot"
    )
    parser.add_argument("--report", metavar="NAME", help="run a registered report")
    parser.add_argument("--option", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument(
        "-o", "--output", help="PNG for --plot (default plot.png); dir for --report"
    )
    parser.add_argument("--time", choices=["stamp", "log"], default="stamp")
    parser.add_argument("--list", action="store_true", help="list the registered reports")
    return parser


def main(argv: list[str]) -> int:
    """Entry point of ``visforce report``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.list:
            for name, fn in sorted(discover_reports().items()):
                doc = (fn.__doc__ or "").strip().splitlines()
                print(f"{name}: {doc[0] if doc else ''}")
            return 0
        if not args.bag:
            return fail(PROG, "give a bag", EXIT_USAGE, usage=parser.format_usage())
        if not args.plot and not args.report:
            raise ReportError("give --plot /topic.field (repeatable) or --report NAME")
        bag = bagio.open_bag(args.bag)
        if args.plot:
            out = Path(args.output or "plot.png")
            if args.report:
                out = Path(args.output or ".") / "plot.png"
            series = plot_fields(bag, args.plot, out, args.time)
            counts = ", ".join(f"{p}: {len(s[0])}" for p, s in series.items())
            print(f"wrote {out} ({counts})")
        if args.report:
            out_dir = Path(args.output or f"report_{args.report}")
            result = run_report(args.report, bag, out_dir, **_parse_options(args.option))
            print(json.dumps(result, indent=2, default=str))
        return 0
    except (BagError, msgutil.MsgUtilError) as exc:
        return fail(PROG, exc)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
