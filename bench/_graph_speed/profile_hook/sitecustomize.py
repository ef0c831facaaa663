"""
Measurement hook of bench/graph_speed.py, loaded by Python at start-up from PYTHONPATH.

With ``FJB_HOOK_ENV='K=V;K=V'`` it sets those variables at every ``rclpy.init`` (an
experiment with DDS settings the runner would overwrite). It measures nothing unless
``FJB_HOOK_OUT`` names a directory. Then, in every process that imports rclpy (graph
nodes, the single-process runner, ring nodes), it:

- times every subscription callback and every ``Publisher.publish`` (perf_counter), per
  node and topic;
- samples wall, main-thread CPU, process CPU (all threads: DDS included) and context
  switches at the first per-step callback and every 256th one after it, so the figures
  cover the stepping phase and not start-up;
- with ``FJB_HOOK_CPROFILE`` (comma-separated process tags, or ``all``) also runs cProfile
  on the main thread, where the executor calls every callback;

and writes ``<tag>.json`` (and ``<tag>.prof``) into the directory at exit. The tag is the
node module's last name (``plant_simulator``), ``single_process`` for ``cli run
--single-process``, ``cli`` for the multi-process runner, or ``ring_<role>``.
"""

import atexit
import json
import os
import resource
import sys
import time


def _tag() -> str:
    argv = list(getattr(sys, 'orig_argv', sys.argv))
    if '-m' in argv:
        module = argv[argv.index('-m') + 1]
        name = module.rsplit('.', 1)[-1]
        if name == 'cli' and '--single-process' in argv:
            return 'single_process'
        return name
    for i, arg in enumerate(argv):
        if arg.endswith('ring_node.py') and i + 1 < len(argv):
            return f'ring_{argv[i + 1]}'
    return os.path.basename(argv[1] if len(argv) > 1 else argv[0]).rsplit('.', 1)[0]


PER_STEP = ('joint_states', 'motor_states', 'motor_torque', 'wrench', 'estimated_wrench')


class _Stats:
    def __init__(self, tag: str, out_dir: str):
        self.tag = tag
        self.out_dir = out_dir
        self.callbacks = {}   # (node, topic) -> [count, seconds, publish seconds inside]
        self.publishes = {}   # (node, topic) -> [count, seconds]
        self.per_step_calls = 0
        self.first = None
        self.last = None
        self.depth = 0
        self.inner_publish = 0.0
        self.profile = None

    @staticmethod
    def sample() -> dict:
        usage = resource.getrusage(resource.RUSAGE_SELF)
        return {'wall': time.monotonic(), 'thread_cpu': time.thread_time(),
                'process_cpu': usage.ru_utime + usage.ru_stime,
                'user': usage.ru_utime, 'sys': usage.ru_stime,
                'vcsw': usage.ru_nvcsw, 'ivcsw': usage.ru_nivcsw}

    def wrap_callback(self, node_name: str, topic: str, callback):
        key = f'{node_name} {topic}'
        entry = self.callbacks.setdefault(key, [0, 0.0, 0.0])
        per_step = topic.rsplit('/', 1)[-1] in PER_STEP
        clock = time.perf_counter

        def timed(*args, **kwargs):
            self.depth += 1
            before_publish = self.inner_publish
            start = clock()
            try:
                return callback(*args, **kwargs)
            finally:
                elapsed = clock() - start
                self.depth -= 1
                entry[0] += 1
                entry[1] += elapsed
                entry[2] += self.inner_publish - before_publish
                if per_step:
                    self.per_step_calls += 1
                    if self.first is None:
                        self.first = self.sample()
                    elif self.per_step_calls % 256 == 0:
                        self.last = self.sample()
        return timed

    def install(self) -> None:
        from rclpy.node import Node
        from rclpy.publisher import Publisher

        stats = self
        original_create = Node.create_subscription
        original_publish = Publisher.publish

        def create_subscription(node, msg_type, topic, callback, *args, **kwargs):
            name = node.resolve_topic_name(topic) if isinstance(topic, str) else str(topic)
            return original_create(node, msg_type, topic,
                                   stats.wrap_callback(node.get_name(), name, callback),
                                   *args, **kwargs)

        thread_time = time.thread_time

        def publish(pub, msg):
            cpu = thread_time()
            start = time.perf_counter()
            try:
                return original_publish(pub, msg)
            finally:
                elapsed = time.perf_counter() - start
                cpu = thread_time() - cpu
                stats.inner_publish += elapsed
                entry = stats.publishes.get(id(pub))
                if entry is None:
                    entry = stats.publishes[id(pub)] = [pub.topic_name, 0, 0.0, 0.0]
                entry[1] += 1
                entry[2] += elapsed
                entry[3] += cpu

        Node.create_subscription = create_subscription
        Publisher.publish = publish

    def write(self) -> None:
        if self.profile is not None:
            self.profile.disable()
            self.profile.dump_stats(os.path.join(self.out_dir, f'{self.tag}.prof'))
        window = None
        if self.first is not None and self.last is not None:
            window = {k: self.last[k] - self.first[k] for k in self.first}
        publishes = {}
        for topic, count, seconds, cpu in self.publishes.values():
            old = publishes.get(topic, [0, 0.0, 0.0])
            publishes[topic] = [old[0] + count, old[1] + seconds, old[2] + cpu]
        threads = set()
        try:
            for task in os.listdir('/proc/self/task'):
                with open(f'/proc/self/task/{task}/comm', encoding='ascii') as stream:
                    name = stream.read().strip()
                if name.startswith('dds.'):
                    threads.add(name.split('.')[1])  # udp, shm, ev, asyn, ...
        except OSError:
            pass
        record = {'tag': self.tag, 'pid': os.getpid(), 'window': window,
                  'dds_threads': sorted(threads),
                  'per_step_calls': self.per_step_calls,
                  'callbacks': self.callbacks, 'publishes': publishes,
                  'total': self.sample()}
        path = os.path.join(self.out_dir, f'{self.tag}.json')
        with open(path, 'w', encoding='utf-8') as stream:
            json.dump(record, stream)


def _env_at_init(spec: str) -> None:
    """Set ``K=V;K=V`` in the environment at every ``rclpy.init`` (the runner resets some)."""
    import rclpy

    values = dict(item.split('=', 1) for item in spec.split(';') if '=' in item)
    original = rclpy.init

    def init(*args, **kwargs):
        os.environ.update(values)
        return original(*args, **kwargs)

    os.environ.update(values)
    rclpy.init = init


def _start() -> None:
    if os.environ.get('FJB_HOOK_ENV'):
        _env_at_init(os.environ['FJB_HOOK_ENV'])
    out_dir = os.environ.get('FJB_HOOK_OUT')
    if not out_dir:
        return
    tag = _tag()
    if tag in ('graph_speed', 'ring_node'):
        return
    try:
        import rclpy  # noqa: F401 - only processes that use rclpy are measured
    except ImportError:
        return
    stats = _Stats(tag, out_dir)
    stats.install()
    wanted = os.environ.get('FJB_HOOK_CPROFILE', '')
    if wanted and (wanted == 'all' or tag in wanted.split(',')):
        import cProfile
        stats.profile = cProfile.Profile()
        stats.profile.enable()
    atexit.register(stats.write)


_start()
