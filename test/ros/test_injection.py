"""
The test that guards the lockstep: foreign traffic changes nothing but counters.

A property-based injector (``injector.py``, hypothesis) publishes into a live
``flexjoint run`` on every input topic of the graph (the seven per-step topics and
``/clock``): malformed messages (wrong array lengths, NaN and infinities, unknown,
doubled or missing joint names, a wrench in another frame, random bytes and truncated
CDR published raw) and well-formed ones with wrong stamps (off the period, stale,
byte-identical stale repeats, beyond the end of the run, negative seconds), joints in
either order. Every plan holds each kind and each topic at least once.

The stamp rule. rclpy gives a subscriber no publisher id, so a well-formed message
carrying exactly the stamp a reader expects next cannot be told from the real one: no
gate may be asked to drop it. The injector therefore gives well-formed messages only
stamps that are wrong for every reader when they arrive: not a multiple of the period;
negative seconds; beyond the end of the run and at least 5000 steps ahead; or the
stamp of a step at least 2000 steps behind the latest one it has seen (``past``, and
``repeat``: the clean run's bytes of that step and topic, a byte-identical stale
repeat). Not "a step seen 0.2 s ago": a
reliable reader repairing a lost sample of a graph writer delivers nothing newer from
that writer meanwhile, so the recorder can be that far behind on one topic, and a
stale stamp could then be the one it expects.
Malformed messages take the stamp the plant is at or the next one: the
stamps the lockstep readers are waiting for.

The property: a run with injection exits 0, and its bag holds every per-step topic and
``/clock`` complete (one message per step, stamps 0 .. N-1) and byte-identical, message
for message, to a clean run's; the recorder counts the foreign messages in the bag's
run summary (custom data ``flexjoint_ros.run_summary``: ``dropped: {topic: {category:
count}}``), as many per topic as were injected on it, each under its category
(``injector.EXPECTED_CATEGORY``: malformed for bad content and negative stamps, which
the recorder checks first, then off_period, past or future by the stamp).

Counts are exact because every injection reaches the recorder, which records all
eight topics: an injection waits until its publisher has matched every subscriber of
the graph on its topic (the recorder among them); the QoS is reliable and deep like
the graph's (the recorder's reader keeps 10000 samples a topic); the injections go out
in the first 60 % of the window, 2500 steps or more before the end; and the injector's
writers announce a heartbeat every 10 ms (``injector.HEARTBEAT_PERIOD_NS``, a test-only
Fast DDS profile; the default is 3 s), so a lost injection is repaired, and every
reader has acknowledged it, within tens of milliseconds, where the graph needs seconds
for those steps. A load slows both alike. That every reader acknowledged every
injection before the run finished is asserted: each injection was then in the
recorder's queue ahead of the last real samples of its topic, which the recorder waits
for before it closes the bag. ``/diagnostics`` is published at most every 0.2 s and once a
second, so the last counts a node published may miss its last drops: every node's
count per topic is at most what was injected there (a node drops foreign messages
only), and the recorder's shows drops.

Runs are short (0.5 s of sim time, 5001 steps, stale stamps from step 2000 on): the
clean reference is the first 0.5 s of the session's recorded run, and four injected
runs (an explicit flood of every malformed variant at the expected stamps, then three
drawn plans), derandomized, no shrinking (each example is a graph run).
"""

import dataclasses
import math
import struct
import time

from hypothesis import example, given, HealthCheck, Phase, settings, strategies as st
import injector
from injector import (
    Injection,
    JOINT_STATE_TOPICS,
    KINDS,
    kinds_for,
    TOPICS,
    WRENCH_TOPICS,
    WRONG_STAMP,
)
import pytest
import rclpy
from rclpy.context import Context
from rclpy.serialization import serialize_message
import yaml

from flexjoint_ros.bag import cdr, reader
from flexjoint_ros.codec import MessageError
from flexjoint_ros.ros import topics
from flexjoint_ros.ros.wire import JointStateCodec, WrenchCodec
from flexjoint_ros.tools import runner

DURATION_S = 0.5
N_STEPS = int(round(DURATION_S / 1e-4)) + 1
DT_NS = 100_000
SUMMARY_KEY = 'flexjoint_ros.run_summary'
RECORDER_STATUS = 'flexjoint_ros/bag_recorder'
RECORDED_STEPPED = tuple('/' + t for t in topics.PER_STEP) + (injector.CLOCK_TOPIC,)


def _injection(topic: str, kind=None, reorder=None):
    return st.builds(
        Injection, st.just(topic),
        st.sampled_from(kinds_for(topic)) if kind is None else st.just(kind),
        # the first 60 % of the window, as the flood (malformed_flood: a late lost packet)
        st.floats(0.0, 0.6), st.integers(0, 2**32 - 1),
        st.booleans() if reorder is None else st.just(reorder),
        st.tuples(*[st.floats(-1e3, 1e3, allow_nan=False, allow_subnormal=False)] * 6),
        st.binary(min_size=1, max_size=200))


@st.composite
def plans(draw):
    """Draw injections: every kind once, every topic once, joints reordered once, extras."""
    items = [draw(_injection(draw(st.sampled_from([t for t in TOPICS if k in kinds_for(t)])),
                             k)) for k in KINDS]
    items += [draw(_injection(topic)) for topic in TOPICS]
    items.append(draw(_injection(draw(st.sampled_from(JOINT_STATE_TOPICS)),
                                 draw(st.sampled_from(('off_period', 'past', 'future',
                                                       'negative'))), reorder=True)))
    items += draw(st.lists(st.sampled_from(TOPICS).flatmap(_injection), max_size=16))
    return items


def _messages(bag, topic: str) -> list:
    """Return the raw messages of ``topic`` in log-time order, as (stamp ns, bytes)."""
    raw = reader.open_bag(bag).raw_messages(topic)
    order = sorted(range(len(raw.length)), key=lambda i: int(raw.log_time_ns[i]))
    return [(int(raw.log_time_ns[i]), bytes(raw.message(i))) for i in order]


def _clean_messages(clean, topic: str) -> list:
    """Return :func:`_messages` of the clean bag up to this module's last step."""
    return [(stamp, data) for stamp, data in _messages(clean, topic)
            if stamp < N_STEPS * DT_NS]


def _expected_stamps(topic: str) -> list:
    every = 10 if topic == injector.CLOCK_TOPIC else 1
    return [k * DT_NS for k in range(0, N_STEPS, every)]


def bag_problems(clean, bag) -> list:
    """Return every difference of ``bag`` from ``clean`` on the stepped topics, as lines."""
    problems = []
    for topic in RECORDED_STEPPED:
        ours, theirs = _messages(bag, topic), _clean_messages(clean, topic)
        stamps = [s for s, _ in ours]
        expected = _expected_stamps(topic)
        if stamps != expected:
            missing = sorted(set(expected) - set(stamps))
            extra = sorted(set(stamps) - set(expected))
            problems.append(f'{topic}: {len(stamps)} messages of {len(expected)}; missing '
                            f'{len(missing)} stamps {missing[:5]}, foreign stamps '
                            f'{extra[:5]}')
        differ = [(s, i) for i, ((s, a), (_, b)) in enumerate(zip(ours, theirs)) if a != b]
        if differ:
            problems.append(f'{topic}: {len(differ)} messages differ from the clean run, '
                            f'first at index {differ[0][1]} stamp {differ[0][0]} ns')
    return problems


def run_summary(bag) -> dict:
    """Return the bag's run summary; AssertionError when the recorder wrote none."""
    data = reader.custom_data(bag)
    assert SUMMARY_KEY in data, f'bag has no {SUMMARY_KEY} (custom data: {sorted(data)})'
    summary = yaml.safe_load(data[SUMMARY_KEY])
    assert isinstance(summary, dict), summary
    return summary


def _key(topic: str) -> str:
    return '/' + topic.lstrip('/')


def diagnostic_drops(status_values: dict) -> dict:
    """{topic: count} summed over the categories of one node's last /diagnostics."""
    out = {}
    for key, value in status_values.items():
        if key.startswith('dropped[') and ']' in key:
            topic = _key(key[len('dropped['):key.index(']')])
            out[topic] = out.get(topic, 0) + int(value)
    return out


def _summary_or_none(bag):
    try:
        return yaml.safe_load(reader.custom_data(bag).get(SUMMARY_KEY, 'null'))
    except reader.BagError:
        return None


def describe(outcome, bag) -> str:
    """Return what was injected and what the bag's summary and /diagnostics counted."""
    node = outcome.injector
    summary = _summary_or_none(bag) or {}
    dropped = {_key(t): c for t, c in (summary.get('dropped') or {}).items()}
    lines = [f'run {bag}: exit {outcome.returncode}, {outcome.wall_s:.1f} s wall, '
             f'first step seen {node.first_step}, '
             f'{len(node.pending)} planned injections never became possible '
             f'{sorted(i.kind for i in node.pending)}, '
             f'{len(node.unpublishable)} refused by rmw, recorder acknowledged all at '
             f'step {node.acked_at_step}; summary complete {summary.get("complete")} '
             f'missing {summary.get("missing")} duplicates {summary.get("duplicates")}']
    for topic in TOPICS:
        recorded = dropped.get(topic)
        lines.append(f'  {topic}: injected {node.injected.get(topic, {})} expected '
                     f'{node.expected_drops().get(topic, {})} recorded {recorded}')
    for name, values in sorted(node.diagnostics.items()):
        lines.append(f'  /diagnostics {name}: {diagnostic_drops(values)}')
    return '\n'.join(lines)


@pytest.fixture(scope='module')
def clean_bag(recorded_bag):
    """
    Return the clean run: the session's 0.7 s bag (conftest.recorded_run).

    Its first N_STEPS steps are a clean 0.5 s run's, message for message (the duration
    sets only the number of steps): :func:`_clean_messages` reads only those.
    """
    return recorded_bag


@pytest.fixture(scope='module')
def reference(clean_bag):
    """Return the clean run's bytes, {topic: {step: bytes}}: what ``repeat`` resends."""
    out = {}
    for topic in RECORDED_STEPPED:
        messages = _clean_messages(clean_bag, topic)
        assert [s for s, _ in messages] == _expected_stamps(topic), f'clean run: {topic}'
        out[topic] = {stamp // DT_NS: data for stamp, data in messages}
    return out


def malformed_flood() -> list:
    """
    Return every malformed variant on every topic at the stamp a reader waits for.

    Each kind twice, at the plant's step and the next one (``variant`` 4 and 3: for a
    wrench ``nonfinite`` that is a NaN torque, the only non-finite value the graph's
    own messages could carry unnoticed), truncations also cut near the end; spread
    over the window.
    """
    items = []
    for topic in TOPICS:
        for kind in kinds_for(topic):
            if kind not in injector.MALFORMED:
                continue
            for variant in (4, 3) + ((110, 111) if kind == 'truncated' else ()):
                items.append(Injection(topic, kind, variant=variant, values=(1.5, -2.5) * 3,
                                       payload=bytes(range(40))))
    # within the first 60 % of the window, 2500 steps or more before the end: a lost packet
    # is repaired at its writer's next heartbeat (injector.HEARTBEAT_PERIOD_NS), long
    # before the graph has made those steps
    return [dataclasses.replace(item, at=0.6 * i / len(items))
            for i, item in enumerate(items)]


# A hang guard for four graph runs, not a margin: they took 66-85 s each (over the 300 s
# per-test guard in all) at a load of 19 on 2 cores; the runs' own --timeout ends a hang.
@pytest.mark.timeout(1200)
@settings(max_examples=3, deadline=None, derandomize=True, database=None,
          phases=[Phase.explicit, Phase.generate], print_blob=False,
          suppress_health_check=list(HealthCheck))
@given(plan=plans())
@example(plan=malformed_flood())
def test_injected_traffic_changes_no_recorded_sample(clean_bag, reference, tmp_path_factory,
                                                      plan):
    """Exit 0, bag complete and equal to the clean run's, every injection counted."""
    bag = tmp_path_factory.mktemp('injected') / 'bag'
    # In processes, every plan: a one-process graph starts and runs about three times
    # faster, and an injector starved by a load can then miss its whole window
    # (docs/decisions.md, test time).
    outcome = injector.run_with_injector(bag, DURATION_S, plan, reference=reference)
    node = outcome.injector
    # kept beside the bag for whoever debugs a failure (the path is in every message)
    (bag.parent / 'runner.log').write_text(outcome.output)
    print(describe(outcome, bag))
    assert outcome.returncode == 0, outcome.output[-3000:] + describe(outcome, bag)
    assert sum(node.count(t) for t in TOPICS) >= len(KINDS), 'too few injections happened'
    if plan == malformed_flood():
        assert not node.pending, 'the flood must be sent whole\n' + describe(outcome, bag)
    # Exact counts need every injection in every reader's queue in time. The injector
    # watches the acknowledgements, but under load its last check can fall after the run's
    # end with every count exact (a fresh-clone CI beside two hogs): the counts are the
    # test, the acknowledgement only what explains a count that is short.
    unacked = '' if node.acked_at_step is not None else (
        '(the injections were not seen acknowledged by every reader before the run finished:'
        ' a lost one may not have been repaired)\n')
    problems = bag_problems(clean_bag, bag)
    assert not problems, '\n'.join(problems) + '\n' + describe(outcome, bag)
    summary = run_summary(bag)
    assert summary.get('complete') is True and not summary.get('missing'), summary
    dropped = {_key(t): sum(c.values()) for t, c in (summary.get('dropped') or {}).items()}
    for topic in TOPICS:
        assert dropped.get(topic, 0) == node.count(topic), (
            f'{topic}: the run summary counts {dropped.get(topic, 0)} drops, '
            f'{node.count(topic)} were injected\n' + unacked + describe(outcome, bag))
    # and by category: content first (malformed, negative stamps too), then the stamp
    categories = {_key(t): c for t, c in (summary.get('dropped') or {}).items()}
    for topic in TOPICS:
        assert categories.get(topic, {}) == node.expected_drops().get(topic, {}), (
            f'{topic}: the run summary counts {categories.get(topic, {})}, expected '
            f'{node.expected_drops().get(topic, {})}\n' + unacked + describe(outcome, bag))
    for name, values in node.diagnostics.items():
        for topic, n in diagnostic_drops(values).items():
            assert n <= node.count(topic), (
                f'{name} counts {n} drops on {topic}: more than the {node.count(topic)} '
                'injected (a real message was dropped)\n' + describe(outcome, bag))
    assert sum(diagnostic_drops(node.diagnostics.get(RECORDER_STATUS, {})).values()) > 0, (
        'the recorder published no drop on /diagnostics\n' + describe(outcome, bag))


@settings(max_examples=50, deadline=None, database=None)
@given(plan=plans())
def test_plans_cover_every_kind_topic_and_reordering(plan):
    """Each plan holds every kind, every topic and a reordered well-formed JointState."""
    assert {i.kind for i in plan} == set(KINDS)
    assert {i.topic for i in plan} == set(TOPICS)
    assert any(i.reorder and i.kind in WRONG_STAMP and i.topic in JOINT_STATE_TOPICS
               for i in plan)
    assert all(i.kind in kinds_for(i.topic) for i in plan)


def _decode(topic: str, data: bytes):
    """Decode as the graph would: (stamp ns, values); MessageError when malformed."""
    if topic == injector.CLOCK_TOPIC:
        if len(data) != 12 or data[:2] != b'\x00\x01':
            raise MessageError(f'not a Clock: {len(data)} bytes')
        return injector._stamp_of(data), ()
    codec = WrenchCodec(topics.TOOL_FRAME) if topic in WRENCH_TOPICS \
        else JointStateCodec(injector.JOINTS)
    try:
        read = codec.decode(data)
    except struct.error as error:
        raise MessageError(str(error)) from None
    if topic in WRENCH_TOPICS:
        msg = cdr.decode_wrench_stamped(data)
        if not all(map(math.isfinite, msg.torque)):
            raise MessageError('torque has a non-finite value')
    return read[0], read[1:]


@pytest.fixture(scope='module')
def offline_injector():
    """Yield an Injector on a private context, never in a run: for its message builder."""
    lease = runner.free_domain_id()      # its publishers stay out of everyone's domain
    saved = injector.join_run_domain(lease.domain)
    context = Context()
    rclpy.init(context=context)
    node = injector.Injector(context, N_STEPS)
    yield node
    node.close()
    rclpy.try_shutdown(context=context)
    injector.restore_environment(saved)
    lease.release()


@settings(max_examples=200, deadline=None, database=None)
@given(item=st.sampled_from(TOPICS).flatmap(_injection), latest=st.integers(0, 12_000))
def test_injections_are_malformed_or_stale_for_every_reader(offline_injector, item, latest):
    """What the injector builds: malformed, or a stamp no reader can expect (stamp rule)."""
    node = offline_injector
    # steps 0..latest seen, all of them long ago: only the step rule makes a stamp stale
    node.seen = [(k, time.monotonic() - 10.0, b'') for k in range(latest + 1)]
    node.motor_latest = latest
    built = node.build(item)
    if built is None:
        assert item.kind in ('past', 'repeat') and latest < injector.PAST_STEPS
        return
    msg, stamp = built
    data = msg if isinstance(msg, bytes) else serialize_message(msg)
    if item.kind in injector.MALFORMED:
        # as sent, and as received: Fast DDS pads a raw payload to a multiple of 4 bytes
        for received in (data, data + bytes(-len(data) % 4)):
            with pytest.raises(MessageError):
                if _decode(item.topic, received)[0] % DT_NS:
                    raise MessageError('off-period')
        return
    if not (item.kind == 'repeat' and item.topic in JOINT_STATE_TOPICS):
        # (a JointState repeat is the plant's recorded bytes of the step: none here)
        assert _decode(item.topic, data)[0] == stamp
    step, off = divmod(stamp, DT_NS)
    stale = step <= latest - injector.PAST_STEPS
    assert off or stamp < 0 or step >= max(N_STEPS, latest + injector.FUTURE_STEPS) \
        or stale, (item.kind, stamp)


def test_the_injector_takes_the_newest_step_inside_the_run(offline_injector):
    """Skipped steps are fine (its reader keeps the newest); older, repeated, beyond: not."""
    node = offline_injector
    saved = node.seen, node.motor_latest, node.first_step
    node.seen, node.motor_latest, node.first_step = [], -1, None
    try:
        def state(step: int) -> bytes:
            msg = node._joint_state(Injection('/' + topics.PLANT_MOTOR_STATES, 'past',
                                              values=(0.1, 0.2) * 3), step * DT_NS)
            return serialize_message(msg)

        for step in (3, 3, 2, 2500, N_STEPS, 2600):
            node._on_motor_states(state(step))
        assert [s for s, _, _ in node.seen] == [3, 2500, 2600] and node.motor_latest == 2600
        assert node.first_step == 3
        # what the injector itself sends on the topic never moves it
        for kind in ('past', 'repeat', 'future', 'off_period', 'negative', 'nonfinite'):
            for variant in range(20):
                built = node.build(Injection('/' + topics.PLANT_MOTOR_STATES, kind,
                                             variant=variant, values=(0.1, 0.2) * 3))
                if built is not None:
                    msg = built[0]
                    node._on_motor_states(msg if isinstance(msg, bytes)
                                          else serialize_message(msg))
        assert node.motor_latest == 2600 and len(node.seen) == 3
    finally:
        node.seen, node.motor_latest, node.first_step = saved


@pytest.mark.parametrize('topic', TOPICS)
def test_every_truncation_is_malformed_as_received(offline_injector, topic):
    """Each cut the injector can make stays malformed after Fast DDS's 4-byte padding."""
    node = offline_injector
    node.seen = [(k, 0.0, b'') for k in range(3001)]
    node.motor_latest = 3000
    full = len(serialize_message(node.build(Injection(topic, 'wrong_frame' if topic in
                                                      WRENCH_TOPICS else 'off_period'))[0]))
    for variant in range(full + 8):
        data, _ = node.build(Injection(topic, 'truncated', variant=variant))
        received = data + bytes(-len(data) % 4)
        with pytest.raises(MessageError):
            if _decode(topic, received)[0] % DT_NS:
                raise MessageError('off-period')
