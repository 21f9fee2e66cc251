"""An rclpy node in a context of its own, spun on a background thread.

For the programs that watch and poke a running stack rather than being part of it: door_trials'
runner, the tests' probe, the benchmarks. Its own context and domain keep it apart from any
other rclpy use in the process; it installs no signal handlers, so Ctrl-C and SIGTERM stay the
program's own (rclpy's handler would swallow SIGINT and leave started processes running).
"""

from __future__ import annotations

import os
import threading
import time
from typing import Any

import rclpy
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions


class SpunNode:
    """`node`, `context` and `executor`, spinning until `close()`. Discovery stays on this
    machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST)."""

    def __init__(self, domain_id: int, name: str, *, threads: int = 1) -> None:
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        self.context = rclpy.Context()
        # args: not sys.argv, whose `-p part:name:=value` or pytest options rcl would parse
        rclpy.init(args=[name], context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = (SingleThreadedExecutor(context=self.context) if threads <= 1 else
                         MultiThreadedExecutor(num_threads=threads, context=self.context))
        self.executor.add_node(self.node)
        self._clients: dict[tuple[str, Any], Any] = {}
        self._clients_lock = threading.Lock()
        self._running = True
        self._spin_thread = threading.Thread(target=self._spin, name=f'{name}-spin', daemon=True)
        self._spin_thread.start()

    def _spin(self) -> None:
        while self._running and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # noqa: BLE001 - shutdown races end the loop
                if not self._running:
                    return
                raise

    def client(self, srv_type: Any, name: str) -> Any:
        """This node's client for `name`, made once and kept. A new client's response reader
        must be discovered by the server again, and Fast DDS drops a response sent before that
        ('failed to send response'), so a client per call would risk that on every call."""
        with self._clients_lock:
            client = self._clients.get((name, srv_type))
            if client is None:
                client = self._clients[(name, srv_type)] = self.node.create_client(srv_type,
                                                                                  name)
            return client

    def call_service(self, srv_type: Any, name: str, request: Any, timeout_s: float,
                     resend_s: float | None = None) -> Any | None:
        """The reply, or None after `timeout_s` (waiting for a server included). `resend_s`,
        for a request that is safe to repeat: send it again when no reply came in that long
        (the request was served; its reply may have been lost)."""
        client = self.client(srv_type, name)
        deadline = time.monotonic() + timeout_s
        while not client.service_is_ready():
            if time.monotonic() > deadline:
                return None
            time.sleep(0.05)
        while True:
            future = client.call_async(request)
            attempt_end = deadline if resend_s is None else min(deadline,
                                                                time.monotonic() + resend_s)
            while not future.done():
                if time.monotonic() > attempt_end:
                    client.remove_pending_request(future)
                    break
                time.sleep(0.02)
            else:
                return future.result()
            if time.monotonic() > deadline:
                return None

    def close(self) -> None:
        self._running = False
        self._spin_thread.join(timeout=2.0)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()
