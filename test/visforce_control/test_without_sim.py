"""The controller and the designer need no simulator: built in a workspace of their own with
``visforce_runtime``, ``visforce_models`` and ``visforce_control`` only (``visforce_msgs`` from
the underlay, as a real station would have it), where ``visforce_sim``, ``visforce_vision`` and
``visforce_bringup`` cannot be imported, both start and answer: the controller a command for
every lockstep state, the designer samples of a task and its ``load_task`` service."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from test_controller_node import FakeStation
from test_designer_node import GOOD, _call

from visforce_msgs.msg import VisualForceControllerState, VisualForceTrajectory
from visforce_msgs.srv import LoadTask
from visforce_runtime.testing import Collector, wait_for

ROOT = Path(__file__).resolve().parents[2]
STATION = ("visforce_runtime", "visforce_models", "visforce_control")
ABSENT = ("visforce_sim", "visforce_vision", "visforce_bringup", "visforce_cli")
PACKAGES = ("runtime", "models", "sim", "vision", "control", "cli", "bringup")
RELIABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def _strip(value: str) -> str:
    """Drop every path entry that holds a visforce package other than the interfaces: a
    colcon install or source directory of one (``.../install/visforce_sim/...``,
    ``src/visforce_sim``), or a directory containing one (a site-packages it was put in)."""

    def foreign(entry: str) -> bool:
        if re.search(r"/(install|src)/visforce_(?!msgs\b)\w+", entry):
            return True
        return any(Path(entry, f"visforce_{name}").exists() for name in PACKAGES)

    return os.pathsep.join(p for p in value.split(os.pathsep) if p and not foreign(p))


@pytest.fixture(scope="module")
def station_env(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """colcon build of the three packages into a fresh install base; the environment of that
    workspace over the venv and the underlay's visforce_msgs, nothing else of this one."""
    ws = tmp_path_factory.mktemp("station")
    import visforce_msgs

    # the interfaces' install prefix (lib/pythonX.Y/site-packages/visforce_msgs/__init__.py)
    msgs = str(Path(visforce_msgs.__file__).resolve().parents[4])
    base = dict(os.environ)
    for key in ("PYTHONPATH", "AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH", "LD_LIBRARY_PATH"):
        base[key] = _strip(base.get(key, ""))
    site = f"lib/python{sys.version_info.major}.{sys.version_info.minor}/site-packages"
    base["AMENT_PREFIX_PATH"] = os.pathsep.join([msgs, base["AMENT_PREFIX_PATH"]])
    base["CMAKE_PREFIX_PATH"] = os.pathsep.join([msgs, base["CMAKE_PREFIX_PATH"]])
    base["PYTHONPATH"] = os.pathsep.join([os.path.join(msgs, site), base["PYTHONPATH"]])
    base["LD_LIBRARY_PATH"] = os.pathsep.join([os.path.join(msgs, "lib"), base["LD_LIBRARY_PATH"]])
    build = subprocess.run(
        ["colcon", "--log-base", str(ws / "log"), "build", "--base-paths", str(ROOT / "src"),
         "--build-base", str(ws / "build"), "--install-base", str(ws / "install"),
         "--packages-select", *STATION, "--event-handlers", "console_cohesion-", "status-"],
        cwd=ws, env=base, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    env = dict(base)
    for pkg in STATION:
        prefix = str(ws / "install" / pkg)
        env["AMENT_PREFIX_PATH"] = os.pathsep.join([prefix, env["AMENT_PREFIX_PATH"]])
        env["PYTHONPATH"] = os.pathsep.join([os.path.join(prefix, site), env["PYTHONPATH"]])
    env["VISFORCE_STATION_INSTALL"] = str(ws / "install")
    return env


def _python(env: dict[str, str], code: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60
    )


@pytest.mark.node
@pytest.mark.timeout(300)
def test_the_station_workspace_has_no_simulator(station_env: dict[str, str]) -> None:
    for pkg in ABSENT:
        r = _python(station_env, f"import {pkg}")
        assert r.returncode != 0 and f"No module named '{pkg}'" in r.stderr, (pkg, r.stderr)
    r = _python(
        station_env,
        "import visforce_control.controller_node, visforce_control.designer_node, "
        "visforce_control.constrained_control as c; print(c.__file__)",
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(station_env["VISFORCE_STATION_INSTALL"]), r.stdout


def _exe(env: dict[str, str], name: str) -> str:
    return os.path.join(
        env["VISFORCE_STATION_INSTALL"], "visforce_control/lib/visforce_control", name
    )


@pytest.mark.node
@pytest.mark.timeout(300)
def test_controller_answers_without_the_simulator(ros, station_env: dict[str, str]) -> None:
    node = ros.node("station_controller_test")
    st = FakeStation(node)
    env = {
        **station_env,
        **{k: ros.env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")},
    }
    args = ["--ros-args", "-p", "vision_delay_s:=0.0", "-p", "sync_timeout_s:=5.0"]
    proc = ros.start([_exe(env, "controller"), *args], env=env)
    assert wait_for(st.ready, 30.0), "the controller did not come up"
    for _ in range(350):  # INIT (0.3 s) then free motion: one command per state
        st.step()
    assert len(st.cmds) == 350 and proc.poll() is None
    assert st.states.messages[-1].phase == VisualForceControllerState.PHASE_FREE


@pytest.mark.node
@pytest.mark.timeout(300)
def test_designer_answers_without_the_simulator(ros, station_env, tmp_path: Path) -> None:
    task = tmp_path / "task.yaml"
    task.write_text(GOOD.format(name="station", start="[230.0, 110.0]"))
    node = ros.node("station_designer_test")
    samples = Collector(node, VisualForceTrajectory, "/trajectory/desired", RELIABLE)
    env = {
        **station_env,
        **{k: ros.env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")},
    }
    args = ["--ros-args", "-p", f"task_file:={task}", "-p", "rate_hz:=200.0"]
    proc = ros.start([_exe(env, "designer"), *args], env=env)
    first = samples.wait(5, 30.0)
    assert len(first) >= 5, "no samples from the designer"
    assert {m.task_name for m in first} == {"station"}, "not the task given in task_file"
    n = len(samples)
    assert len(samples.wait(n + 5, 10.0)) >= n + 5, "the designer stopped publishing"
    bad = _call(node, LoadTask.Request(yaml="task: {name: x, segments: [{type: fly}]}"))
    assert not bad.ok and "task.segments[0]" in bad.message, bad
    assert proc.poll() is None
