"""base_bridge node (skeleton until its issue lands): joins the graph, reports on /diagnostics."""

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from atrv_common import diagnostics


class SkeletonNode(Node):
    def __init__(self) -> None:
        super().__init__('base_bridge')
        self._pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(0.5, self._report)

    def _report(self) -> None:
        st = diagnostics.status('base_bridge', 'atrv_base_bridge',
                                diagnostics.WARN, "skeleton: not implemented")
        self._pub.publish(diagnostics.array(self.get_clock().now().to_msg(), [st]))


def main(args=None) -> None:
    rclpy.init(args=args)
    node = SkeletonNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
