"""Watching a run of the graph: progress, faults, its end, --wait-subscribers and --rate."""

import sys
import time

import yaml

from ..core.timebase import ns_to_s
from ..ros import run_key, topics
from .run_errors import exit_status_text, RunInterruptedError

PROGRESS_PERIOD_S = 2.0
RECORDER = 'bag_recorder'
PLANT = 'plant_simulator'
# the recorder's drain timeout (10 s) and a margin for closing a large bag
RECORDER_AFTER_PLANT_S = 30.0
# the runner's reader of run_state: depth (transient-local and reliable, as its writers)
RUN_STATE_DEPTH = 100
# --rate R is held while the sim time reaches this fraction of R x the wall time
HELD_FRACTION = 0.95


class DropRates:
    """
    The nodes' drop counters on /diagnostics, as drop rates per topic.

    A flood on one topic starves the node that reads it, and the run then fails on
    a reply timeout that names a silent topic; the flooded topic and its rate are
    the cause. Each node reports cumulative counts ``dropped[<topic>] <category>``;
    a topic's count is the largest any one reader reports (each reader sees the
    whole flood), its rate the growth of that between two reports.
    """

    def __init__(self, prefix: str = 'flexjoint_ros/'):
        self.prefix = prefix
        self.counts = {}       # (status name, topic, category) -> count
        self.worst = None      # (rate per s, topic, category, reader) of the last window
        self._last = None      # (steady time, {(topic, category): (count, reader)})

    def update(self, status_name: str, values) -> None:
        """Take one status of /diagnostics: its ``dropped[...]`` counts."""
        if not status_name.startswith(self.prefix):
            return
        for key, value in values:
            if not key.startswith('dropped[') or '] ' not in key:
                continue
            topic, _, category = key[len('dropped['):].partition('] ')
            try:
                self.counts[(status_name, topic, category)] = int(value)
            except ValueError:
                continue

    def totals(self) -> dict:
        """Return {(topic, category): (largest count of one reader, that reader)}."""
        out = {}
        for (name, topic, category), n in self.counts.items():
            if n > out.get((topic, category), (-1, ''))[0]:
                out[(topic, category)] = (n, name[len('flexjoint_ros'):])
        return out

    def measure(self, now_s: float) -> None:
        """Close a window: the fastest-growing drop count since the last call."""
        totals = self.totals()
        if self._last is not None and now_s > self._last[0]:
            dt_s, before = now_s - self._last[0], self._last[1]
            rates = [((n - before.get(key, (0, ''))[0]) / dt_s, key[0], key[1], reader)
                     for key, (n, reader) in totals.items()]
            rates = [r for r in rates if r[0] > 0.0]
            self.worst = max(rates) if rates else None
        self._last = (now_s, totals)

    def describe(self) -> str:
        """'/process_force/wrench flooded: 6600 dropped/s (malformed, at /plant_simulator)'."""
        if self.worst is None:
            return ''
        rate, topic, category, reader = self.worst
        return f'{topic} flooded: {rate:.0f} dropped/s ({category}, at {reader})'


class Progress:
    """A small rclpy node of the runner: /clock, run_state and /diagnostics."""

    def __init__(self, context, namespace: str = topics.ROOT, key=None):
        """Watch the run in ``namespace``; run_state counts only signed with ``key``."""
        from diagnostic_msgs.msg import DiagnosticArray
        import rclpy
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String

        from ..ros.convert import stamp_to_ns
        self._stamp_to_ns = stamp_to_ns
        # in the run's namespace: its relative topics are this robot's, not another's
        self.node = rclpy.create_node('flexjoint_runner', context=context,
                                      namespace=topics.namespace(namespace))
        self.namespace = topics.namespace(namespace)
        self.key = key
        self.foreign = 0      # run_state messages not signed with the run key, ignored
        self.sim_ns = 0
        self.state = {}
        ns = self.namespace.rstrip('/')
        self.drop_rates = DropRates(f'flexjoint_ros{ns}/')
        self.node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS,
                                      self._on_diagnostics, QoSProfile(depth=100))
        self.node.create_subscription(Clock, topics.CLOCK, self._on_clock, QoSProfile(depth=10))
        # deep, not the writers' depth 1: run_state has several writers (the plant, a node
        # that fails) and one instance, so a reader of depth 1 lets a later sample replace
        # a failed one before its callback ran, and the cause of the failure was lost
        self.node.create_subscription(
            String, topics.RUN_STATE, self._on_state,
            QoSProfile(depth=RUN_STATE_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL,
                       history=HistoryPolicy.KEEP_LAST))
        self.started = time.monotonic()
        self.last_print = 0.0
        self.last_sim_ns = 0
        self.last_time = self.started

    def _on_clock(self, msg) -> None:
        # Progress only, but /clock is open to anyone in the domain: take a value that is
        # a step, not behind, and at most 1 s of sim time ahead (a foreign 2e9 s is not)
        value = self._stamp_to_ns(msg.clock)
        steps = self.state.get('steps')
        if value % 100_000 == 0 and self.sim_ns <= value <= self.sim_ns + 1_000_000_000 \
                and (not steps or value <= steps * 100_000):
            self.sim_ns = value

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            self.drop_rates.update(status.name, [(v.key, v.value) for v in status.values])

    def _on_state(self, msg) -> None:
        if not run_key.is_signed(msg.data, self.key):
            self.foreign += 1     # not the graph's: a forged finished must not end the run
            return
        try:
            state = yaml.safe_load(msg.data) or {}
        except yaml.YAMLError:
            return
        if not isinstance(state, dict):
            return
        if self.state.get('state') == 'failed':
            return      # the first failure names the cause; what follows is its echo
        self.state = state

    def report(self, force: bool = False, dt_ns: int = 100_000) -> None:
        now = time.monotonic()
        if not force and now - self.last_print < PROGRESS_PERIOD_S:
            return
        rate = (self.sim_ns - self.last_sim_ns) / dt_ns / max(now - self.last_time, 1e-9)
        total = self.state.get('steps')
        done = self.sim_ns // dt_ns
        pct = f' ({100.0 * done / total:5.1f} %)' if total else ''
        self.drop_rates.measure(now)
        flood = self.drop_rates.describe()
        print(f'  sim t {ns_to_s(self.sim_ns):7.3f} s  step {done}{pct}  {rate:7.0f} steps/s  '
              f'wall {now - self.started:6.1f} s' + (f'  {flood}' if flood else ''),
              file=sys.stderr, flush=True)
        self.last_print, self.last_sim_ns, self.last_time = now, self.sim_ns, now


def _flood(progress) -> str:
    """Return '; <the flooded topic and its drop rate>' ('' if nothing was dropped)."""
    rates = getattr(progress, 'drop_rates', None)
    flood = rates.describe() if rates is not None else ''
    return f'; {flood}' if flood else ''


def _reason(progress) -> str:
    """Return ' (the failed run_state's reason)' and the flooded topic, if any."""
    reason = progress.state.get('reason', '')
    return (f' ({reason})' if reason else '') + _flood(progress)


def watch(executor, progress, timeout_s, exit_codes, waits=None, rate=None,
           stop=None) -> str:
    """
    Spin the runner's node until the run ends; return the failure, or None.

    ``exit_codes()`` maps each node to its exit status (None while it runs).
    RunInterruptedError once ``stop`` (a ros.spin.StopSignals) has a signal.
    The recorder ends by itself with status 0 only once run_state said
    finished and every topic drained (after failed: status 1), so its exit is
    the verdict; the runner's own view of run_state serves progress and reasons.
    """
    from ..ros.spin import spin_for

    started = time.monotonic()
    failure = None
    plant_left = None
    pace = RateWatch(rate)
    while executor.context.ok():
        spin_for(executor)
        if stop is not None and stop.signum is not None:
            raise RunInterruptedError(stop.signum)
        progress.report()
        if waits is not None:
            waits.report(progress)
        pace.check(progress)
        codes = exit_codes()
        dead = [n for n, c in codes.items() if c not in (None, 0)]
        if dead:
            # take what is already delivered (a node acknowledges its failed run_state
            # before it exits) before naming the cause
            spin_for(executor)
            failure = f'node {dead[0]} {exit_status_text(codes[dead[0]])}' + _reason(progress)
            break
        if RECORDER not in codes:
            # part of a graph: done when the run ended and its recorder, elsewhere, left
            done, failure = remote_end(progress, codes)
            if done:
                break
            if timeout_s and time.monotonic() - started > timeout_s:
                failure = f'run did not finish within {timeout_s:g} s' + _flood(progress)
                break
            continue
        if codes[RECORDER] == 0:
            break
        if PLANT not in codes:
            continue
        # The plant leaves once its readers hold every sample; a recorder that then
        # still waits would wait for ever (it never heard the end of the run).
        if codes[PLANT] == 0 and plant_left is None:
            plant_left = time.monotonic()
        if plant_left is not None and time.monotonic() - plant_left > RECORDER_AFTER_PLANT_S:
            failure = (f'{RECORDER} did not finish within {RECORDER_AFTER_PLANT_S:g} s of '
                       f'{PLANT} exiting' + _reason(progress))
            break
        if timeout_s and time.monotonic() - started > timeout_s:
            failure = f'run did not finish within {timeout_s:g} s' + _flood(progress)
            break
    if waits is not None and failure is None:
        waits.ran()
    progress.report(force=True)
    if getattr(progress, 'foreign', 0):
        print(f'flexjoint run: ignored {progress.foreign} run_state message(s) not signed '
              'by this run (a foreign writer on the domain)', file=sys.stderr, flush=True)
    return failure


def remote_end(progress, codes) -> tuple:
    """
    Return (done, failure) of a run whose plant and recorder run elsewhere.

    Done once the plant's and the recorder's endpoints, seen before, have both left
    the graph (until then the recorder may still be repairing samples of our
    writers), judged from discovery rather than from run_state, which this
    process's reader may not get across hosts; a failed run_state ends it at once.
    Once run_state said finished, the wait for them to leave is bounded by
    RECORDER_AFTER_PLANT_S: by then the recorder has drained (drain_timeout_s, 10 s)
    or failed, so our writers' samples no longer matter; a lost goodbye of theirs
    cannot hold this part for ever. While it waits it says what it still sees.
    """
    node = progress.node
    # by the plant's own writer and the two nodes' names: the axis controller here reads
    # process_force/wrench too, so its readers do not tell whether the plant is there.
    # Names with their namespace: another robot's plant on the domain is not ours.
    ns = progress.namespace if hasattr(progress, 'namespace') else topics.ROOT
    names = {name for name, node_ns in node.get_node_names_and_namespaces() if node_ns == ns}
    writer = node.count_publishers(topics.resolve(ns, topics.PLANT_MOTOR_STATES)) > 0
    seen = ([f'the writer of {topics.resolve(ns, topics.PLANT_MOTOR_STATES)}'] if writer
            else []) + [f'node {n}' for n in (PLANT, RECORDER) if n in names]
    progress.remote_seen = getattr(progress, 'remote_seen', False) or bool(seen)
    state = progress.state.get('state')
    if state == 'failed':
        return True, f'{PLANT} failed' + _reason(progress)
    now = time.monotonic()
    if state == 'finished' and getattr(progress, 'finished_at', None) is None:
        progress.finished_at = now
    finished_at = getattr(progress, 'finished_at', None)
    if seen and finished_at is not None:
        if now - finished_at > RECORDER_AFTER_PLANT_S:
            print(f'flexjoint run: the run finished {RECORDER_AFTER_PLANT_S:g} s ago and '
                  f'discovery still shows {", ".join(seen)}: stopping the nodes here',
                  file=sys.stderr)
            return True, None
        if now - getattr(progress, 'said_waiting', 0.0) > 5.0:
            progress.said_waiting = now
            print(f'flexjoint run: run finished; waiting for {PLANT} and {RECORDER} to leave '
                  f'the graph (still seen: {", ".join(seen)})', file=sys.stderr, flush=True)
    if seen or not progress.remote_seen:
        return False, None
    print(f'flexjoint run: {PLANT} and {RECORDER} left the graph (run {state or "ended"}): '
          'stopping the nodes here', file=sys.stderr)
    return True, None


class WaitReport:
    """What ``--wait-subscribers`` waits for: the topic and how many have matched."""

    def __init__(self, wanted: int, internal: int, namespace: str = topics.ROOT):
        self.wanted = int(wanted or 0)
        self.topic = topics.resolve(namespace, topics.ESTIMATED_WRENCH)
        # the graph's own subscribers started here: the recorder, the axis controller
        self.internal = int(internal)
        self.matched = 0
        self.started = False
        self.last_print = time.monotonic()
        # with the gateway: a callable giving the count matched on the network side
        self.counter = None

    def report(self, progress) -> None:
        if self.started or not self.wanted:
            return
        if progress.state.get('state') in ('running', 'finished'):
            # the plant starts only once the observer has them all: this process's own
            # view of the graph may lag behind
            self.matched = max(self.matched, self.wanted)
            self.started = True
            print(f'flexjoint run: {self.describe()}; starting', file=sys.stderr, flush=True)
            return
        count = (self.counter() if self.counter is not None
                 else progress.node.count_subscribers(self.topic))
        self.matched = max(0, count - self.internal)
        now = time.monotonic()
        if now - self.last_print >= PROGRESS_PERIOD_S:
            self.last_print = now
            print(f'flexjoint run: waiting: {self.describe()}', file=sys.stderr, flush=True)

    def ran(self) -> None:
        """Say once that the run went through: step 0 was held until they had matched."""
        if self.wanted and not self.started:
            self.matched, self.started = self.wanted, True
            print(f'flexjoint run: {self.describe()}; ran', file=sys.stderr, flush=True)

    def describe(self) -> str:
        return (f'--wait-subscribers {self.wanted}: {self.matched} of {self.wanted} external '
                f'subscribers of {self.topic} matched')

    def gave_up(self, error) -> bool:
        """Return True if the run failed waiting for the subscribers, before step 0."""
        return bool(self.wanted) and not self.started and 'start timeout' in str(error)


class RateWatch:
    """``--rate R``: warn on stderr when the graph runs slower than R x real time."""

    PERIOD_S = 2.0

    def __init__(self, rate, dt_ns: int = 100_000):
        self.rate = rate
        self.dt_ns = dt_ns
        self.started = None
        self.last_print = 0.0

    def check(self, progress) -> None:
        if not self.rate or progress.state.get('state') != 'running':
            return
        now = time.monotonic()
        if self.started is None:
            self.started = now
            return
        wall = now - self.started
        if wall < self.PERIOD_S or now - self.last_print < self.PERIOD_S:
            return
        # /clock comes every clock_every steps: allow one period of it
        sim_s = ns_to_s(progress.sim_ns + progress.state.get('clock_every', 10) * self.dt_ns)
        if sim_s < HELD_FRACTION * self.rate * wall:
            self.last_print = now
            print(f'flexjoint run: warning: falling behind --rate {self.rate:g}: the graph runs '
                  f'at {ns_to_s(progress.sim_ns) / wall:.3g} x real time '
                  '(bench/rate_hold.py measures the rate it holds)', file=sys.stderr,
                  flush=True)
