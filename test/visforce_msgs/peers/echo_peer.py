"""Peer process for the interface tests: echoes every visforce_msgs type and serves LoadTask.

For each custom message type T it subscribes to ``/in/T`` and republishes the same message on
``/out/T``; it serves ``/load_task`` (visforce_msgs/srv/LoadTask), answering ok when the YAML
parses to a mapping with a ``name`` key, else naming what is wrong.
"""

from __future__ import annotations

import sys

import yaml
from rclpy.node import Node

from visforce_msgs import msg as vmsg
from visforce_msgs.srv import LoadTask
from visforce_runtime.node_main import run_node

TYPES = [
    "ImageFeatures",
    "JointEffortCommand",
    "VisualForceTrajectory",
    "VisualForceControllerState",
    "ConstrainedGroundTruth",
    "VisualServoState",
    "JointVelocityCommand",
    "EyeInHandGroundTruth",
]


class EchoPeer(Node):
    def __init__(self) -> None:
        super().__init__("echo_peer")
        self._pubs = {}
        for name in TYPES:
            cls = getattr(vmsg, name)
            self._pubs[name] = self.create_publisher(cls, f"/out/{name}", 10)
            self.create_subscription(cls, f"/in/{name}", self._make_cb(name), 10)
        self.create_service(LoadTask, "/load_task", self._load_task)
        self.get_logger().info("ready")

    def _make_cb(self, name: str):
        return lambda msg: self._pubs[name].publish(msg)

    def _load_task(self, req: LoadTask.Request, resp: LoadTask.Response) -> LoadTask.Response:
        try:
            doc = yaml.safe_load(req.yaml)
        except yaml.YAMLError as exc:
            resp.ok, resp.message = False, f"yaml: {exc}"
            return resp
        if not isinstance(doc, dict) or "name" not in doc:
            resp.ok, resp.message = False, "task: missing required field 'name'"
            return resp
        resp.ok, resp.message = True, f"loaded task '{doc['name']}' (start={req.start})"
        return resp


if __name__ == "__main__":
    sys.exit(run_node(EchoPeer))
