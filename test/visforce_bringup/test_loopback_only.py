"""With the project's environment no DDS (RTPS) packet leaves loopback."""

from __future__ import annotations

import os
import select
import socket
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
ETH_P_ALL = 0x0003


def _non_loopback_interfaces() -> list[str]:
    return [n for n in os.listdir("/sys/class/net") if n != "lo"]


def test_env_script_ci_and_fixture_set_localhost() -> None:
    assert (
        "export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST" in (ROOT / "scripts/env.sh").read_text()
    )
    assert "ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST" in (ROOT / ".ci/run").read_text()
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"


@pytest.mark.node
@pytest.mark.timeout(60)
@pytest.mark.skipif(os.geteuid() != 0, reason="packet capture needs root (AF_PACKET)")
def test_no_rtps_packet_on_non_loopback_interfaces(ros) -> None:
    """Sniff every non-loopback interface while a talker and a listener discover each other."""
    socks = []
    for name in _non_loopback_interfaces() + ["lo"]:
        s = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ALL))
        try:
            s.bind((name, 0))
        except OSError:  # interface down: nothing can leave through it
            s.close()
            continue
        s.setblocking(False)
        socks.append((name, s))
    try:
        ros.start([sys.executable, "-m", "visforce_cli.demo_nodes_cli", "talker"])
        ros.start([sys.executable, "-m", "visforce_cli.demo_nodes_cli", "listener"])
        by_sock = {s: name for name, s in socks}
        rtps: dict[str, int] = {name: 0 for name, _ in socks}
        deadline = time.monotonic() + 4.0
        while time.monotonic() < deadline:
            ready, _, _ = select.select(list(by_sock), [], [], 0.2)
            ready = [s for s in ready if s in by_sock]
            for s in ready:
                try:
                    frame = s.recv(65535)
                except OSError:  # the interface went down: nothing leaves through it
                    by_sock.pop(s)
                    continue
                if b"RTPS" in frame[:64]:  # RTPS header magic right after the UDP header
                    rtps[by_sock[s]] += 1
        # positive control: the sniffer does see the DDS traffic where it is allowed to be
        assert rtps.get("lo", 0) > 0, "no RTPS seen even on loopback: the sniffer is broken"
        leaked = {name: n for name, n in rtps.items() if name != "lo" and n}
        assert not leaked, f"RTPS packets left loopback: {leaked}"
    finally:
        for _, s in socks:
            s.close()
