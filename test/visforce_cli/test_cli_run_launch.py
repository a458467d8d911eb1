"""`visforce run` and `visforce launch`: the ament index, the YAML launch reader, and both
commands driving the real talker/listener demo nodes."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

from visforce_cli import executables, launch, launch_yaml, run
from visforce_cli.launch_yaml import LaunchError, load, render_param_value
from visforce_runtime.testing import Collector, RosTestEnv, wait_for

ROOT = Path(__file__).resolve().parents[2]
LAUNCH_FILE = ROOT / "config" / "launch" / "talker_listener.launch.yaml"
VISFORCE = [sys.executable, "-m", "visforce_cli.cli"]
STARTED = re.compile(r"\[launch\] started (\S+) pid=(\d+)")


# ---- helpers ----------------------------------------------------------------------------


class Lines:
    """Collects a child's merged stdout/stderr lines on a thread."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.lines: list[str] = []
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._read, args=(proc,), daemon=True)
        self._thread.start()

    def _read(self, proc: subprocess.Popen) -> None:
        for line in proc.stdout:
            with self._lock:
                self.lines.append(line.rstrip("\n"))

    def text(self) -> str:
        with self._lock:
            return "\n".join(self.lines)

    def wait(self, pattern: str, timeout: float) -> re.Match | None:
        return wait_for(lambda: re.search(pattern, self.text()), timeout)

    def join(self, timeout: float = 2.0) -> str:
        self._thread.join(timeout)
        return self.text()


def alive(pid: int) -> bool:
    """True while ``pid`` exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def started_pids(text: str) -> dict[str, int]:
    return {m.group(1): int(m.group(2)) for m in STARTED.finditer(text)}


def stop_timed(proc: subprocess.Popen, sig: int) -> tuple[int, float]:
    t0 = time.monotonic()
    code = RosTestEnv.stop(proc, sig, timeout=8.0)
    return code, time.monotonic() - t0


@pytest.fixture
def fake_prefix(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An install prefix holding package `demo` with executables `a` and `sub/b`."""
    prefix = tmp_path / "prefix"
    (prefix / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (prefix / "share" / "ament_index" / "resource_index" / "packages" / "demo").touch()
    (prefix / "share" / "demo").mkdir()
    lib = prefix / "lib" / "demo"
    (lib / "sub").mkdir(parents=True)
    for path in (lib / "a", lib / "sub" / "b"):
        path.write_text("#!/bin/sh\nexit 0\n")
        path.chmod(0o755)
    (lib / "not_executable").write_text("data")
    monkeypatch.setenv("AMENT_PREFIX_PATH", f"{prefix}{os.pathsep}{tmp_path / 'missing'}")
    return prefix


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# ---- ament index -------------------------------------------------------------------------


@pytest.mark.unit
def test_ament_index_lookup(fake_prefix: Path) -> None:
    assert executables.package_share("demo") == str(fake_prefix / "share" / "demo")
    assert executables.list_executables("demo") == ["a", "b"]
    assert executables.find_executable("demo", "b") == str(
        fake_prefix / "lib" / "demo" / "sub" / "b"
    )
    with pytest.raises(executables.ExecutableNotFoundError, match="executables of 'demo': a, b"):
        executables.find_executable("demo", "not_executable")
    with pytest.raises(executables.PackageNotFoundError, match="available packages: demo"):
        executables.find_executable("nope", "a")


# ---- run: pure parts ---------------------------------------------------------------------


@pytest.mark.unit
def test_run_command_line() -> None:
    assert run.parse_args(["pkg", "exe", "--ros-args", "-p", "a:=1"]) == (
        "",
        "pkg",
        "exe",
        ["--ros-args", "-p", "a:=1"],
    )
    assert run.parse_args(["--prefix", "gdb --args", "p", "e", "-h"]) == (
        "gdb --args",
        "p",
        "e",
        ["-h"],
    )
    assert run.parse_args(["--help"]) is None
    with pytest.raises(run.UsageError, match="missing EXE"):
        run.parse_args(["pkg"])
    assert run.build_command("valgrind -q", "/x/exe", ["1"]) == ["valgrind", "-q", "/x/exe", "1"]
    assert run.exit_code(3 << 8) == 3
    assert run.exit_code(signal.SIGTERM) == 128 + signal.SIGTERM


@pytest.mark.unit
def test_run_exit_code_of_a_signalled_child() -> None:
    # --prefix runs `sh -c 'kill -TERM $$' .../talker`: the child dies of SIGTERM -> 143
    r = subprocess.run(
        [*VISFORCE, "run", "--prefix", "sh -c 'kill -TERM $$'", "visforce_cli", "talker"],
        capture_output=True,
        text=True,
        timeout=20,
    )
    assert r.returncode == 128 + signal.SIGTERM, r.stderr


# ---- launch_yaml: the pure reader -------------------------------------------------------


@pytest.mark.unit
@pytest.mark.parametrize(
    ("value", "text"),
    [
        (True, "true"),
        (3, "3"),
        (2.5, "2.5"),
        ("hi there", "'hi there'"),
        ("it's", "'it''s'"),
        ([1, 2.5], "[1.0, 2.5]"),
        (["a", "b"], "['a', 'b']"),
        ([True, False], "[true, false]"),
        (float("inf"), ".inf"),
    ],
)
def test_param_rendering(value: object, text: str) -> None:
    assert render_param_value(value) == text
    assert yaml.safe_load(text) == value  # what rcl reads back is the value


@pytest.mark.unit
def test_param_rendering_refuses_bad_lists() -> None:
    with pytest.raises(LaunchError, match="one type"):
        render_param_value([1, "a"], "p")
    with pytest.raises(LaunchError, match="empty list"):
        render_param_value([], "p")
    with pytest.raises(LaunchError, match="p: value must be"):
        render_param_value({"a": 1}, "p")


@pytest.mark.unit
def test_substitution_parser() -> None:
    parts = launch_yaml.parse_substitutions("a$(env 'MY VAR' $(var d))/b")
    assert parts == [
        "a",
        launch_yaml.Sub("env", (("MY VAR",), (launch_yaml.Sub("var", (("d",),)),))),
        "/b",
    ]
    with pytest.raises(LaunchError, match="unterminated substitution"):
        launch_yaml.parse_substitutions("$(var x")


def _share(pkg: str) -> str:
    return f"/share/{pkg}"


@pytest.mark.unit
def test_load_full_description(tmp_path: Path) -> None:
    params = write(tmp_path, "p.yaml", "/**:\n  ros__parameters:\n    message: hi\n")
    write(
        tmp_path,
        "inner.launch.yaml",
        """
launch:
- arg: {name: who}
- node: {pkg: demo, exec: listener, name: $(var who), namespace: inner}
""",
    )
    path = write(
        tmp_path,
        "main.launch.yaml",
        """
launch:
- arg: {name: rate, default: "5.0", description: the rate}
- arg: {name: flag, default: "true"}
- let: {name: topic, value: /demo/$(env VF_TEST_TOPIC words)}
- node:
    pkg: demo
    exec: talker
    name: talker
    namespace: /demo
    output: screen
    args: "--foo 'two words' $(var topic)"
    ros_args: "--log-level debug"
    param:
    - {name: rate_hz, value: $(var rate)}
    - {name: message, value: "$(var rate) Hz"}
    - {name: enabled, value: $(var flag)}
    - {name: gains, value: [1, 2.5]}
    - {name: ctl, param: [{name: kp, value: 2}]}
    - {from: "$(dirname)/p.yaml"}
    remap:
    - {from: chatter, to: $(var topic)}
- node: {pkg: demo, exec: skipped, if: $(not $(var flag))}
- group:
  - push_ros_namespace: {namespace: g}
  - include: {file: inner.launch.yaml, arg: [{name: who, value: lis}]}
- node: {pkg: $(find-pkg-share demo), exec: x, unless: "true"}
""",
    )
    env = {"PATH": os.environ.get("PATH", ""), "VF_TEST_TOPIC": "w"}
    desc = load(str(path), {"rate": "20.0", "stray": "1"}, env=env, find_share=_share)
    assert [a.name for a in desc.arguments] == ["rate", "flag", "who"]
    assert desc.unused_overrides == ["stray"]
    talker, listener = desc.nodes
    assert talker.command("/bin/talker") == [
        "/bin/talker",
        "--foo",
        "two words",
        "/demo/w",
        "--ros-args",
        "-r",
        "__node:=talker",
        "-r",
        "__ns:=/demo",
        "-p",
        "rate_hz:=20.0",
        "-p",
        "message:='20.0 Hz'",
        "-p",
        "enabled:=true",
        "-p",
        "gains:=[1.0, 2.5]",
        "-p",
        "ctl.kp:=2",
        "--params-file",
        str(params),
        "-r",
        "chatter:=/demo/w",
        "--log-level",
        "debug",
    ]
    assert talker.output == "screen" and talker.label == "talker"
    assert listener.namespace == "/g/inner" and listener.name == "lis"
    assert listener.output == "log"


@pytest.mark.unit
@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("launch: [\n", "not valid YAML"),
        ("nodes: []\n", "missing the top-level 'launch'"),
        ("launch: {node: {}}\n", "'launch' must be a list"),
        ("launch:\n- nod: {pkg: a, exec: b}\n", "unknown action 'nod'"),
        ("launch:\n- node: {pkg: a, exec: b, parms: []}\n", "unknown key 'parms'"),
        ("launch:\n- node: {exec: b}\n", "launch[0].node: missing required key 'pkg'"),
        ("launch:\n- node: {pkg: a}\n", "missing required key 'exec'"),
        ("launch:\n- node: {pkg: a, exec: b, respawn: true}\n", "not supported"),
        ("launch:\n- node: {pkg: [a], exec: b}\n", "node.pkg: expected a string"),
        ("launch:\n- node: {pkg: a, exec: b, remap: {from: x}}\n", "remap: must be a list"),
        ("launch:\n- node: {pkg: a, exec: b, param: [{name: p}]}\n", "needs a 'value'"),
        ("launch:\n- node: {pkg: a, exec: b, output: loud}\n", "output: must be one of"),
        ("launch:\n- node: {pkg: a, exec: b, name: 9x}\n", "invalid node name"),
        ("launch:\n- node: {pkg: $(var nope), exec: b}\n", "'nope' is defined"),
        ("launch:\n- node: {pkg: $(eval 1), exec: b}\n", "unsupported substitution"),
        ("launch:\n- arg: {name: x}\n", "launch argument 'x'"),
        ("launch:\n- node: b\n", "'node' must be a mapping"),
    ],
)
def test_malformed_files_name_the_key(tmp_path: Path, text: str, message: str) -> None:
    path = write(tmp_path, "bad.launch.yaml", text)
    with pytest.raises(LaunchError) as err:
        load(str(path), env={}, find_share=_share)
    assert message in str(err.value)


@pytest.mark.unit
def test_bad_parameter_files_are_reported(tmp_path: Path) -> None:
    bad = write(tmp_path, "bad.yaml", "a: [1,\n")
    flat = write(tmp_path, "flat.yaml", "message: hi\n")
    for params, message in (
        (bad, "is not valid YAML"),
        (flat, "no 'ros__parameters'"),
        (tmp_path / "none.yaml", "does not exist"),
    ):
        path = write(
            tmp_path,
            "f.launch.yaml",
            f"launch:\n- node: {{pkg: a, exec: b, param: [{{from: '{params}'}}]}}\n",
        )
        with pytest.raises(LaunchError) as err:
            load(str(path), env={})
        assert str(params) in str(err.value) and message in str(err.value)
        assert "launch[0].node.param[0].from" in str(err.value)


@pytest.mark.unit
def test_launch_print_and_show_args(capsys: pytest.CaptureFixture[str]) -> None:
    assert launch.main([str(LAUNCH_FILE), "--print", "rate:=20.0", "topic:=/x"]) == 0
    out = capsys.readouterr().out
    share = executables.package_share("visforce_bringup")
    assert f"--params-file {share}/config/talker.yaml -p rate_hz:=20.0" in out
    assert "listener: " in out and "-r chatter:=/x" in out
    assert launch.main(["visforce_bringup", "talker_listener.launch.yaml", "-s"]) == 0
    assert "'rate':" in capsys.readouterr().out
    assert launch.main([str(LAUNCH_FILE), "rate"]) == 2
    assert "name:=value" in capsys.readouterr().err


# ---- run: real nodes ---------------------------------------------------------------------


@pytest.mark.node
@pytest.mark.timeout(60)
def test_run_unknown_package_and_executable(ros: RosTestEnv) -> None:
    r = ros.run([*VISFORCE, "run", "visforce_cli", "nope"])
    assert r.returncode == 1
    assert "nope" in r.stderr and "listener" in r.stderr and "talker" in r.stderr
    r = ros.run([*VISFORCE, "run", "no_such_package", "talker"])
    assert r.returncode == 1
    assert "no_such_package" in r.stderr and "visforce_cli" in r.stderr


@pytest.mark.node
@pytest.mark.timeout(60)
@pytest.mark.parametrize("how", ["SIGINT to the group", "SIGTERM to visforce run only"])
def test_run_talker_publishes_and_stops(ros: RosTestEnv, how: str) -> None:
    from std_msgs.msg import String

    chatter = Collector(ros.node("probe"), String, "/chatter")
    proc = ros.start(
        [*VISFORCE, "run", "visforce_cli", "talker", "--ros-args"]
        + [
            "-p",
            "rate_hz:=50.0",
        ]
    )
    lines = Lines(proc)
    msgs = chatter.wait(5, timeout=20)
    assert len(msgs) >= 5, lines.text()
    assert msgs[0].data.startswith("hello ")
    if how.startswith("SIGINT"):
        code, took = stop_timed(proc, signal.SIGINT)
    else:  # only the parent gets it: it must forward the signal to the node
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=8)
        took = time.monotonic() - t0
    assert code == 0, lines.join()
    assert took < 5.0
    assert "at 50.0 Hz" in lines.join()


# ---- launch: real nodes ------------------------------------------------------------------


@pytest.mark.node
@pytest.mark.timeout(90)
def test_launch_talker_listener_with_params_file_and_remap(ros: RosTestEnv) -> None:
    from rcl_interfaces.srv import GetParameters
    from std_msgs.msg import Int64, String

    share = Path(executables.package_share("visforce_bringup"))
    expected = yaml.safe_load((share / "config" / "talker.yaml").read_text())
    message = expected["/**"]["ros__parameters"]["message"]

    probe = ros.node("probe")
    words = Collector(probe, String, "/test/words")
    chatter = Collector(probe, String, "/chatter")
    heard = Collector(probe, Int64, "/heard")
    proc = ros.start([*VISFORCE, "launch", str(LAUNCH_FILE), "rate:=40.0", "topic:=/test/words"])
    lines = Lines(proc)
    assert lines.wait(r"started listener pid=\d+", 20), lines.text()
    pids = started_pids(lines.text())
    assert set(pids) == {"talker", "listener"}

    # the listener hears the file's message on the remapped topic
    assert lines.wait(
        rf"\[listener\] .*first message: '{re.escape(message)} \d+'", 30
    ), lines.text()
    assert len(words.wait(5, timeout=20)) >= 5
    assert all(m.data.startswith(message + " ") for m in words.wait(5, 1))
    assert len(heard.wait(3, timeout=20)) >= 3
    assert len(chatter) == 0  # nothing left on the original name

    # parameters through the standard service: file value and launch argument
    client = probe.create_client(GetParameters, "/talker/get_parameters")
    assert client.wait_for_service(timeout_sec=20)
    future = client.call_async(GetParameters.Request(names=["message", "rate_hz"]))
    assert wait_for(future.done, 10)
    values = future.result().values
    assert values[0].string_value == message
    assert values[1].double_value == 40.0

    assert re.search(r"^\[talker\] ", lines.text(), re.M)
    code, took = stop_timed(proc, signal.SIGINT)
    text = lines.join()
    assert code == 0, text
    assert took < 5.0, text
    assert "SIGINT received" in text
    for name, pid in pids.items():
        assert wait_for(lambda pid=pid: not alive(pid), 2.0), f"{name} pid={pid} still alive"


@pytest.mark.node
@pytest.mark.timeout(60)
def test_launch_node_failure_shuts_down_the_graph(ros: RosTestEnv, tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "fail.launch.yaml",
        """
launch:
- node: {pkg: visforce_cli, exec: listener, output: screen}
- node:
    pkg: visforce_cli
    exec: talker
    output: screen
    param: [{name: rate_hz, value: 5000.0}]   # out of range: the talker exits 1
""",
    )
    proc = ros.start([*VISFORCE, "launch", str(path)])
    lines = Lines(proc)
    code = proc.wait(timeout=30)
    text = lines.join()
    assert code == 1, text
    assert re.search(r"^\[talker\] .*rate_hz", text, re.M), text
    assert "talker pid=" in text and "exited with code 1" in text
    pids = started_pids(text)
    assert set(pids) == {"listener", "talker"}
    for pid in pids.values():
        assert wait_for(lambda pid=pid: not alive(pid), 2.0)


@pytest.mark.node
@pytest.mark.timeout(30)
def test_launch_escalates_to_sigkill_within_5_s(ros: RosTestEnv, tmp_path: Path) -> None:
    """A node ignoring SIGINT and SIGTERM is SIGKILLed; launch still exits 0 within 5 s."""
    prefix = tmp_path / "prefix"
    (prefix / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (prefix / "share" / "ament_index" / "resource_index" / "packages" / "stubborn").touch()
    (prefix / "lib" / "stubborn").mkdir(parents=True)
    exe = prefix / "lib" / "stubborn" / "hang"
    exe.write_text("#!/bin/sh\ntrap '' INT TERM\necho ready\nwhile :; do sleep 0.1; done\n")
    exe.chmod(0o755)
    path = write(
        tmp_path,
        "hang.launch.yaml",
        "launch:\n- node: {pkg: stubborn, exec: hang, output: screen}\n",
    )
    proc = ros.start(
        [*VISFORCE, "launch", str(path)], env={**ros.env, "AMENT_PREFIX_PATH": str(prefix)}
    )
    lines = Lines(proc)
    assert lines.wait(r"\[hang\] ready", 10), lines.text()
    code, took = stop_timed(proc, signal.SIGINT)
    text = lines.join()
    assert code == 0, text
    assert took < 5.0, text
    assert "sending SIGTERM to hang" in text and "sending SIGKILL to hang" in text
    assert "killed by SIGKILL" in text
    assert wait_for(lambda: not alive(started_pids(text)["hang"]), 2.0)


@pytest.mark.node
@pytest.mark.timeout(30)
def test_launch_malformed_file_starts_nothing(ros: RosTestEnv, tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "bad.launch.yaml",
        "launch:\n- node: {pkg: visforce_cli, exec: talker}\n"
        "- node: {pkg: visforce_cli, exec: listener, remaps: []}\n",
    )
    r = ros.run([*VISFORCE, "launch", str(path)])
    assert r.returncode == 2
    assert "launch[1].node: unknown key 'remaps'" in r.stderr
    assert "started" not in r.stdout
