"""The component container (visforce_runtime container): its spec parsing, and real nodes
exchanging messages inside one process."""

from __future__ import annotations

import re
import signal
import sys

import pytest

from visforce_runtime.container import parse_components, shared_ros_args, split_overrides
from visforce_runtime.testing import Collector, RosTestEnv, wait_for

VISFORCE = [sys.executable, "-m", "visforce_cli.cli"]
TABLE = {"SimNode": ("fake.sim_node", "sim"), "Recorder": ("fake.rec", "recorder")}


def _lookup(pkg: str) -> dict:
    if pkg != "fake":
        raise ImportError(f"No module named '{pkg}'")
    return TABLE


@pytest.mark.unit
def test_components_resolve_with_their_node_names() -> None:
    comps = parse_components(["fake::Recorder", "sim2=fake::SimNode", " fake::SimNode "], _lookup)
    assert [(c.name, c.module, c.class_name, c.renamed) for c in comps] == [
        ("recorder", "fake.rec", "Recorder", False),
        ("sim2", "fake.sim_node", "SimNode", True),
        ("sim", "fake.sim_node", "SimNode", False),
    ]


@pytest.mark.unit
@pytest.mark.parametrize(
    ("specs", "message"),
    [
        (["fake.SimNode"], r"components\[0\] 'fake.SimNode': expected 'pkg::Class'"),
        (["fake::Sim"], r"components\[0\] 'fake::Sim': 'fake' has no component 'Sim' .*SimNode"),
        (["fake::SimNode", "nope::X"], r"components\[1\] 'nope::X': package 'nope' cannot be"),
        (["fake::SimNode", "fake::SimNode"], r"components\[1\] .*second node named 'sim'"),
        (["1x=fake::SimNode"], r"expected 'pkg::Class' or 'name=pkg::Class'"),
        ([], r"components: empty"),
    ],
)
def test_bad_components_name_the_entry(specs: list[str], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        parse_components(specs, _lookup)


@pytest.mark.unit
def test_overrides_go_to_their_component() -> None:
    values = {
        "components": ["x"],
        "use_sim_time": False,
        "start_type_description_service": True,
        "sim.max_duration_s": 12.5,
        "sim.lockstep.wait_for_topics": "/clock=2",
        "recorder.all": True,
        "simm.seed": 3,
        "loose": 1,
    }
    per, unmatched = split_overrides(values, ["sim", "recorder"])
    assert per == {
        "sim": {"max_duration_s": 12.5, "lockstep.wait_for_topics": "/clock=2"},
        "recorder": {"all": True},
    }
    assert unmatched == ["simm.seed", "loose"]


@pytest.mark.unit
def test_shared_arguments_keep_files_topic_remaps_and_the_namespace() -> None:
    argv = ["container", "--foo", "--ros-args", "-r", "__node:=station", "--params-file", "a.yaml"]
    argv += ["-p", "components:=[x]", "-r", "chatter:=/words", "-r", "talker:__ns:=/x"]
    argv += ["--remap", "__ns:=/demo", "--log-level", "debug", "--", "-r", "after:=end"]
    assert shared_ros_args(argv) == [
        "--params-file",
        "a.yaml",
        "-r",
        "chatter:=/words",
        "-r",
        "__ns:=/demo",
    ]


@pytest.mark.node
def test_every_registered_component_is_a_node_class() -> None:
    import importlib

    from rclpy.node import Node

    for pkg in ("visforce_cli", "visforce_sim", "visforce_control", "visforce_vision"):
        table = importlib.import_module(pkg).COMPONENTS
        # named after the class: two stations' sims are both called "sim"
        for comp in parse_components([f"{cls.lower()}={pkg}::{cls}" for cls in table]):
            cls = getattr(importlib.import_module(comp.module), comp.class_name)
            assert issubclass(cls, Node), comp.spec


@pytest.mark.node
@pytest.mark.timeout(60)
@pytest.mark.parametrize("intra", [False, True], ids=["dds", "intra-process"])
def test_container_runs_components_that_talk_over_topics(
    ros: RosTestEnv, tmp_path, intra: bool
) -> None:
    from std_msgs.msg import Int64, String

    params = tmp_path / "p.yaml"
    params.write_text("talker:\n  ros__parameters:\n    message: composed\n")
    probe = ros.node("probe")
    # with intra-process delivery, nobody outside listens to /words: it stays in the process
    words = None if intra else Collector(probe, String, "/words")
    heard = Collector(probe, Int64, "/ear/heard")
    cmd = [*VISFORCE, "run", "visforce_runtime", "container", "--ros-args", "-r", "__node:=box"]
    cmd += ["-p", "components:=['visforce_cli::Talker', 'ear=visforce_cli::Listener']"]
    cmd += ["-p", "talker.rate_hz:=50.0", "-p", "ear.unknown:=1", "-p", "nobody.x:=2"]
    cmd += ["--params-file", str(params), "-r", "chatter:=/words", "-r", "heard:=/ear/heard"]
    cmd += ["-p", f"use_intra_process_comms:={str(intra).lower()}"]
    proc = ros.start(cmd)
    if words is not None:
        msgs = words.wait(5, timeout=30)
        assert len(msgs) >= 5
        assert msgs[0].data.startswith("composed ")  # the params file reached the component
    # the renamed listener heard the talker inside the process, through the remapped topic
    assert wait_for(lambda: len(heard) >= 3, 30)
    names = probe.get_node_names_and_namespaces()
    assert {("box", "/"), ("talker", "/"), ("ear", "/")} <= set(names)
    code = ros.stop(proc, signal.SIGINT, timeout=10.0)
    text = proc.stdout.read()
    assert code == 0, text
    assert "parameter 'nobody.x' names no component" in text
    assert "first message: 'composed " in text  # the listener's, whichever way it came
    how = "; intra-process delivery on" if intra else ""
    assert re.search(rf"running 2 components in one process{how}: talker .*ear ", text), text
    if intra:
        m = re.search(r"intra-process: (\d+) messages delivered inside the process", text)
        assert m and int(m.group(1)) >= 3, text


@pytest.mark.node
@pytest.mark.timeout(60)
def test_container_with_a_bad_component_exits_and_says_which(ros: RosTestEnv) -> None:
    cmd = [*VISFORCE, "run", "visforce_runtime", "container", "--ros-args"]
    cmd += ["-p", "components:=['visforce_cli::Talker', 'visforce_cli::Talkr']"]
    proc = ros.start(cmd)
    out, _ = proc.communicate(timeout=30)
    text = out
    assert proc.returncode == 1, text
    assert "components[1] 'visforce_cli::Talkr': 'visforce_cli' has no component" in text


@pytest.mark.node
@pytest.mark.timeout(120)
def test_ipc_bench_measures_every_layout(ros: RosTestEnv) -> None:
    """The benchmark the container's rationale quotes runs and reports each layout (no
    threshold: speed is read from `make bench`, not asserted)."""
    out = ros.run(
        [*VISFORCE, "run", "visforce_runtime", "ipc_bench", "--seconds", "0.5"]
        + ["--domain-id", str(ros.domain_id)],
        timeout=100,
    )
    assert out.returncode == 0, out.stderr
    rows = re.findall(r"^(.+?): +([\d.]+) us wall, +([\d.]+) us CPU per message", out.stdout, re.M)
    assert [r[0].strip() for r in rows] == [
        "one process, intra-process",
        "one process, EventsExecutor",
        "two processes, EventsExecutor",
        "two processes, SingleThreadedExecutor",
    ], out.stdout
    assert all(float(w) > 0 and float(c) > 0 for _, w, c in rows)
