"""TrialWriter throughput and file size per compression (prints figures; never asserts).

A 100 Hz JointState + 50 Hz Odometry + 10 Hz DiagnosticArray stream, like a trial, written as
fast as possible: messages/s the writer sustains, bytes per second of trial, compression ratio,
and the time to recover a footer-less copy. Then the cost of crash safety: the same trial with
a flush (what bounds the loss on a SIGKILL) every trial second, as the recorder does by default,
with the time each flush takes, and how that grows over a long (600 s) recording.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
from rosbags.typesys import Stores, get_typestore

from atrv_recorder.mcap_writer import TrialWriter, recover

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
TRIAL_S = 60


def payloads():
    hdr = T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=1, nanosec=2),
                                   frame_id='base_link')
    js = T['sensor_msgs/msg/JointState'](
        header=hdr, name=['base_yaw_joint', 'wrist_yaw_joint', 'wrist_pitch_joint'],
        position=np.random.rand(3), velocity=np.random.rand(3), effort=np.zeros(0))
    v3 = T['geometry_msgs/msg/Vector3'](x=0.1, y=0.0, z=0.0)
    odom = T['nav_msgs/msg/Odometry'](
        header=hdr, child_frame_id='base_link',
        pose=T['geometry_msgs/msg/PoseWithCovariance'](pose=T['geometry_msgs/msg/Pose'](
            position=T['geometry_msgs/msg/Point'](x=1.0, y=2.0, z=0.0),
            orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)),
            covariance=np.random.rand(36)),
        twist=T['geometry_msgs/msg/TwistWithCovariance'](
            twist=T['geometry_msgs/msg/Twist'](linear=v3, angular=v3),
            covariance=np.zeros(36)))
    kv = T['diagnostic_msgs/msg/KeyValue']
    st = T['diagnostic_msgs/msg/DiagnosticStatus'](level=0, name='arm_driver', message='ok',
                                                   hardware_id='can0',
                                                   values=[kv(key=f'k{i}', value=str(i))
                                                           for i in range(8)])
    diag = T['diagnostic_msgs/msg/DiagnosticArray'](header=hdr, status=[st, st])
    def cdr(msg) -> bytes:
        return bytes(TS.serialize_cdr(msg, msg.__msgtype__))

    return [('/joint_states', js.__msgtype__, cdr(js), 100),
            ('/odom', odom.__msgtype__, cdr(odom), 50),
            ('/diagnostics', diag.__msgtype__, cdr(diag), 10)]


def main() -> None:
    items = payloads()
    raw_bytes = sum(len(p) * hz for _, _, p, hz in items) * TRIAL_S
    print(f'trial: {TRIAL_S} s, raw CDR {raw_bytes / 1e6:.2f} MB')
    with tempfile.TemporaryDirectory() as tmp:
        for compression in ('zstd', 'lz4', 'none'):
            path = Path(tmp) / f'{compression}.mcap'
            w = TrialWriter(path, compression=compression, chunk_size_bytes=256 * 1024)
            for topic, type_name, _, _ in items:
                w.add_topic(topic, type_name)
            n = 0
            t0 = time.perf_counter()
            for k in range(TRIAL_S * 100):
                t_ns = k * 10_000_000
                for topic, _, payload, hz in items:
                    if k % (100 // hz) == 0:
                        w.write(topic, payload, t_ns)
                        n += 1
            w.close()
            dt = time.perf_counter() - t0
            size = path.stat().st_size
            cut = Path(tmp) / 'cut.mcap'
            with open(path, 'rb') as src, open(cut, 'wb') as dst:
                dst.write(src.read(size * 2 // 3))
            t1 = time.perf_counter()
            rep = recover(cut, Path(tmp) / 'fixed.mcap')
            dr = time.perf_counter() - t1
            print(f'{compression:5s}: {n / dt:9.0f} msg/s ({dt * 1e3:6.1f} ms for {n} msgs), '
                  f'file {size / 1e6:5.2f} MB = {size / TRIAL_S / 1e3:6.1f} kB/s of trial, '
                  f'ratio {raw_bytes / size:4.1f}; recover 2/3 cut: {rep.messages} msgs in '
                  f'{dr * 1e3:.0f} ms')
        flush_cost(tmp, items)


def write_with_flushes(path: Path, items, flush_every_s: float,
                       trial_s: int = TRIAL_S) -> tuple[float, list[float], int]:
    """(write CPU seconds without the flushes, each flush's CPU seconds, messages) for one
    trial. CPU time (user + system, this thread), so the figures hold on a loaded machine."""
    w = TrialWriter(path, chunk_size_bytes=256 * 1024, flush_interval_s=1e9)
    for topic, type_name, _, _ in items:
        w.add_topic(topic, type_name)
    flushes: list[float] = []
    n, write_s, next_flush_ns = 0, 0.0, int(flush_every_s * 1e9)
    for k in range(trial_s * 100):
        t_ns = k * 10_000_000
        t0 = time.thread_time()
        for topic, _, payload, hz in items:
            if k % (100 // hz) == 0:
                w.write(topic, payload, t_ns)
                n += 1
        write_s += time.thread_time() - t0
        if t_ns >= next_flush_ns:
            next_flush_ns += int(flush_every_s * 1e9)
            t0 = time.thread_time()
            w.flush()
            flushes.append(time.thread_time() - t0)
    w.close()
    return write_s, flushes, n


def flush_cost(tmp: str, items) -> None:
    for every_s in (1.0, 0.2):
        path = Path(tmp) / f'flushed-{every_s}.mcap'
        write_s, flushes, n = write_with_flushes(path, items, every_s)
        total = write_s + sum(flushes)
        print(f'flush every {every_s:3.1f} s (CPU time): {n / total:9.0f} msg/s with flushes '
              f'({n / write_s:.0f} without), {len(flushes)} flushes: mean '
              f'{1e3 * sum(flushes) / len(flushes):5.2f} ms, max {1e3 * max(flushes):5.2f} ms, '
              f'{100 * sum(flushes) / TRIAL_S:5.3f} % of a core; '
              f'file {path.stat().st_size / 1e6:5.2f} MB')
    # a commit rewrites the summary, which grows by one chunk index per commit
    long_s = 600
    _, flushes, _ = write_with_flushes(Path(tmp) / 'long.mcap', items, 1.0, long_s)
    print(f'a {long_s} s recording, flush every 1.0 s: the first 10 flushes '
          f'{1e3 * sum(flushes[:10]) / 10:.2f} ms each, the last 10 '
          f'{1e3 * sum(flushes[-10:]) / 10:.2f} ms')


if __name__ == '__main__':
    main()
