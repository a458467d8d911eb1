"""Two small nodes used by the launch and CLI tests and the README's first steps.

``talker`` publishes std_msgs/String on ``chatter`` at ``rate_hz``; ``listener`` counts what
it hears on ``chatter`` and republishes the count on ``heard``. ``talker`` rejects an
out-of-range ``rate_hz`` through its descriptor and a ``message`` that is empty through its
on-set-parameters callback, so both rejection paths of ``visforce param set`` can be tested.
"""

from __future__ import annotations

from typing import Any

import rclpy
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from std_msgs.msg import Int64, String

from visforce_runtime.node_main import run_node


class Talker(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("talker", **kwargs)
        self.declare_parameter(
            "message",
            "hello",
            ParameterDescriptor(description="text published on chatter; must not be empty"),
        )
        self.declare_parameter(
            "rate_hz",
            10.0,
            ParameterDescriptor(
                description="publication rate [Hz]",
                floating_point_range=[FloatingPointRange(from_value=0.1, to_value=1000.0)],
            ),
        )
        self.add_on_set_parameters_callback(self._on_set)
        self._pub = self.create_publisher(String, "chatter", 10)
        self._count = 0
        self._timer = self.create_timer(1.0 / self.get_parameter("rate_hz").value, self._tick)
        self.get_logger().info(
            f"talking '{self.get_parameter('message').value}' at "
            f"{self.get_parameter('rate_hz').value} Hz"
        )

    def _on_set(self, params: list[rclpy.parameter.Parameter]) -> SetParametersResult:
        for p in params:
            if p.name == "message" and not str(p.value):
                return SetParametersResult(successful=False, reason="message must not be empty")
            if p.name == "rate_hz":
                self._timer.cancel()
                self._timer = self.create_timer(1.0 / float(p.value), self._tick)
        return SetParametersResult(successful=True)

    def _tick(self) -> None:
        self._count += 1
        self._pub.publish(String(data=f"{self.get_parameter('message').value} {self._count}"))


class Listener(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("listener", **kwargs)
        self._heard = 0
        self._pub = self.create_publisher(Int64, "heard", 10)
        self.create_subscription(String, "chatter", self._on_msg, 10)

    def _on_msg(self, msg: String) -> None:
        self._heard += 1
        if self._heard == 1:
            self.get_logger().info(f"first message: '{msg.data}'")
        self._pub.publish(Int64(data=self._heard))


def talker_main(args: list[str] | None = None) -> int:
    return run_node(Talker, args)


def listener_main(args: list[str] | None = None) -> int:
    return run_node(Listener, args)
