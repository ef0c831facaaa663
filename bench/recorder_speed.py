"""
Benchmark: messages per second through the bag writer, before and after (same run).

Usage: ``bench/recorder_speed.py [STEPS] [BEFORE_REV]``. Writes the messages of STEPS
(default 20000) graph steps, as the recorder writes them (five JointState and two
WrenchStamped a step, a Clock every ten, from the graph's own codecs, values along a
smooth path like a run's), through :class:`BagWriter` (``write_raw``, the recorder's
flush every second of wall time left out: it only closes a chunk early) and through the
writer of git revision BEFORE_REV (default ``4694a57``, the rosbags-based one, loaded
from git history). Prints each one's messages/s, bytes a message and bag size, best of
three; the last line is ``recorder_speed: value messages/s`` (the current writer). The
graph records about 8,000 messages/s (1,100 steps/s, bench/graph_speed.py): the writer
must stay far above that.
"""

import importlib.util
from pathlib import Path
import subprocess
import sys
import tempfile
import time

import numpy as np

from flexjoint_ros.bag import BagWriter
from flexjoint_ros.ros import topics
from flexjoint_ros.ros.wire import JointStateCodec, WrenchCodec

REPO = Path(__file__).resolve().parents[1]
BEFORE_REV = '4694a57'
REPEATS = 3
PERIOD_NS = 100_000
JOINT_TOPICS = ('/plant/joint_states', '/plant/motor_states', '/motor_encoder/joint_states',
                '/axis_controller/motor_torque', '/observer/joint_states')
WRENCH_TOPICS = ('/process_force/wrench', '/estimated_wrench')


def messages(steps: int) -> list:
    """Return ``(topic, msgtype, log_time_ns, bytes)`` in the order the recorder gets them."""
    from rosbags.typesys.stores.ros2_jazzy import (
        builtin_interfaces__msg__Time as Time,
        rosgraph_msgs__msg__Clock as Clock,
    )

    from flexjoint_ros.bag.writer import typestore

    joints = JointStateCodec(('joint1', 'joint2'))
    wrench = WrenchCodec(topics.TOOL_FRAME)
    rng = np.random.default_rng(1)
    t = np.arange(steps) * 1e-4
    base = np.stack([np.sin(2.1 * t), np.cos(1.3 * t)], axis=1)
    out = []
    for k in range(steps):
        stamp = k * PERIOD_NS
        for i, topic in enumerate(JOINT_TOPICS):
            noise = rng.normal(scale=1e-6, size=(3, 2))
            q = base[k] * (1 + 0.01 * i) + noise[0]
            out.append((topic, 'sensor_msgs/msg/JointState', stamp,
                        joints.encode(stamp, q, 0.5 * q + noise[1], 3.0 * q + noise[2])))
        for topic in WRENCH_TOPICS:
            force = 40.0 * base[k] + rng.normal(scale=0.1, size=2)
            out.append((topic, 'geometry_msgs/msg/WrenchStamped', stamp,
                        wrench.encode(stamp, force)))
        if k % 10 == 0:
            clock = Clock(clock=Time(sec=stamp // 10**9, nanosec=stamp % 10**9))
            out.append(('/clock', 'rosgraph_msgs/msg/Clock', stamp,
                        bytes(typestore().serialize_cdr(clock, 'rosgraph_msgs/msg/Clock'))))
    return out


def writer_before(rev: str):
    """Return the BagWriter class of git revision ``rev``, loaded from its source."""
    source = subprocess.run(['git', 'show', f'{rev}:flexjoint_ros/bag/writer.py'], cwd=REPO,
                            check=True, capture_output=True, text=True).stdout
    path = Path(tempfile.mkdtemp()) / 'writer_before.py'
    path.write_text(source)
    # a module of the bag package, so that its relative imports (errors) resolve
    spec = importlib.util.spec_from_file_location('flexjoint_ros.bag._writer_before', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.BagWriter


def write(writer_class, path: Path, msgs) -> float:
    start = time.perf_counter()
    with writer_class(path, {'bench': 'recorder_speed'}) as writer:
        connections = {}
        for topic, msgtype, stamp, data in msgs:
            connection = connections.get(topic)
            if connection is None:
                connection = connections[topic] = writer.add_topic(topic, msgtype)
            writer.write_raw(connection, stamp, data)
    return time.perf_counter() - start


def main(argv) -> int:
    steps = int(argv[1]) if len(argv) > 1 else 20000
    rev = argv[2] if len(argv) > 2 else BEFORE_REV
    msgs = messages(steps)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, writer_class in ((f'before ({rev}, rosbags)', writer_before(rev)),
                                   ('after (mcap, zstd)', BagWriter)):
            best = float('inf')
            for repeat in range(REPEATS):
                path = Path(tmp) / f'{len(results)}_{repeat}'
                best = min(best, write(writer_class, path, msgs))
            size = sum(f.stat().st_size for f in path.iterdir())
            results[name] = (len(msgs) / best, size)
    print(f'{len(msgs)} messages of {steps} steps, best of {REPEATS}')
    for name, (rate, size) in results.items():
        print(f'  {name:28s} {rate:10.0f} messages/s  {size / len(msgs):6.1f} bytes/message'
              f'  {size / 1e6:7.2f} MB')
    print(f'recorder_speed: {rate:.0f} messages/s')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
