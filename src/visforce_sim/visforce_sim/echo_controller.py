"""A trivial controller for lockstep runs and benchmarks: answers every JointState at once.

It publishes a JointEffortCommand whose stamp echoes the state, with a constant torque
(parameter ``effort``, default zero) or, with ``damping`` > 0, -damping*q_dot. It is what the
sim benchmark's real-time factor is measured against, and a way to check the sim by hand:
    visforce run visforce_sim sim & visforce run visforce_sim echo_controller
Composed with a realtime sim (a container) it answers the sim's loop directly, as the
controller does (:func:`visforce_runtime.rtloop.register_answerer`).
"""

from __future__ import annotations

from typing import Any

from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from visforce_msgs.msg import JointEffortCommand
from visforce_runtime.node_main import run_node
from visforce_runtime.params import P, declare
from visforce_runtime.rtloop import Mailbox, PublishHandoff, register_answerer, unregister_answerer

PARAMS = [
    P("effort", [0.0, 0.0], "constant joint torque [N*m]", -10.0, 10.0, length=2),
    P("damping", 0.0, "if > 0, command -damping*q_dot [N*m*s/rad]", 0.0, 100.0),
]


class EchoController(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("echo_controller", **kwargs)
        self.p = declare(self, PARAMS)
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = self.create_publisher(JointEffortCommand, "joint_effort_cmd", qos)
        sub = self.create_subscription(JointState, "joint_states", self._on_state, qos)
        self._handoff: PublishHandoff | None = None
        self._topic = sub.topic_name
        register_answerer(self._topic, self)

    def rt_attach(self, mailbox: Mailbox | None, handoff: PublishHandoff | None) -> bool:
        self._handoff = handoff
        return True

    def rt_answer(self, js: JointState, wrench: Any) -> list[float]:
        cmd = self._command(js)
        self._handoff.publish(self.pub, cmd)
        return list(cmd.effort)

    def _command(self, js: JointState) -> JointEffortCommand:
        cmd = JointEffortCommand()  # a new one per publish (visforce_runtime.intra)
        cmd.header.stamp = js.header.stamp
        cmd.name = list(js.name)
        d = self.p["damping"]
        if d > 0.0 and len(js.velocity) == len(js.name):
            cmd.effort = [-d * v for v in js.velocity]
        else:
            cmd.effort = [float(x) for x in self.p["effort"]]
        return cmd

    def _on_state(self, js: JointState) -> None:
        if self._handoff is not None:
            return  # the sim's loop asks us directly (rt_answer)
        self.pub.publish(self._command(js))

    def destroy_node(self) -> None:
        unregister_answerer(self._topic, self)
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(EchoController, args)
