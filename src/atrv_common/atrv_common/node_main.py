"""The one `main()` every node executable shares.

It owns what each node would otherwise repeat: rclpy init, construction (a configuration error
becomes a one-line message and exit status 2, not a traceback), an optional start-up step
(autostart of a lifecycle node), spinning until Ctrl-C or external shutdown, and a `finally`
that always runs the node's safe-stop hook before the node is destroyed — so every exit path
leaves the hardware stopped.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from typing import TypeVar

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node

from atrv_common.params import ParameterError

N = TypeVar('N', bound=Node)

# What a bad params file, profile or device path raises while a node is being built.
CONFIG_ERRORS: tuple[type[Exception], ...] = (ParameterError, ValueError, OSError)


def run_node(make_node: Callable[[], N], *, name: str,
             stop: Callable[[N], None] | None = None,
             on_start: Callable[[N], None] | None = None,
             threads: int = 1, args: Sequence[str] | None = None) -> int:
    """Build the node, spin it, and always run `stop(node)` on the way out.

    Returns the process exit status: 0 after a normal shutdown, 2 when the node could not be
    configured (the message names the parameter or file).
    """
    rclpy.init(args=args)
    try:
        node = make_node()
    except CONFIG_ERRORS as exc:
        print(f'{name}: configuration error: {exc}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    executor = None
    try:
        if on_start is not None:
            on_start(node)
        if threads > 1:
            executor = MultiThreadedExecutor(num_threads=threads)
            executor.add_node(node)
            executor.spin()
        else:
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if stop is not None:
            stop(node)
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
