"""
Benchmark: speed of the multi-process node graph against a bare ring of the same traffic.

In one run (the machine is shared and noisy: only ratios measured together mean much):

1. ring: seven processes (bench/_graph_speed/ring_node.py) with the graph's topology,
   topics, message types, QoS, executor, transport settings and lockstep rule (resend
   included) and no work (every answer a copy); steps/s from the ring's plant (steady
   clock, step 0 to the last replies). Its traffic is the graph's: 20 deliveries a step,
   the visualizer's four best-effort readers and the controller's two wrench readers
   included (``--variant FJB_RING_TRAFFIC=bare``: the six-process ring of 14 deliveries
   that the figures before them were measured against);
2. graph: ``flexjoint run --duration (STEPS - 1) * 1e-4 --no-report``, one process per
   node; steps/s from the plant's log lines 'all nodes ready' and 'finished' (their ROS
   timestamps: the plant runs on the system clock);
3. single process: the same with ``--single-process``;
4. with ``--full``: the whole default scenario (``flexjoint run --no-report``), wall time
   of the command.

A ring whose plant resends one step STALL_RESENDS times has stalled for good (Fast DDS
shared memory under load could do that): the stall is counted and reported, and the ring's rate
up to it (the plant reports every 1000th step) is used if it got a quarter of the steps,
else the ring is run again (at most RING_TRIES times). A graph run that fails is reported
and run again once.

``--profile`` adds runs with bench/_graph_speed/profile_hook (a sitecustomize.py put on
PYTHONPATH) in every process: CPU, context switches, callback and publish time per step
for each process, and the DDS transports it runs; ``--cprofile TAGS`` also writes and
prints cProfile tables (tags such as ``plant_simulator``, ``single_process``,
``ring_plant``, or ``all``). ``--micro`` times each node's per-step work in-process;
``--nodes`` (alone: no ring, no graph run) builds the seven nodes as the runner does and
drives them in-process through their own callbacks: each node's CPU a step and its top
functions, free of DDS and of the executor (the part of a step's cost that is the nodes'
own Python).

Experiments, each measured against the plain run of the same round:
``--variant KEY=VALUE`` (repeatable) also runs the ring with these variables, e.g.
``FJB_RING_RAW=0`` (rclpy message objects in and out instead of the CDR bytes the graph
sends),
``FLEXJOINT_EXECUTOR=single_threaded``, or ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` with
``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` (UDP only: with LOCALHOST, rmw_fastrtps sets its own
transports, shared memory included, whatever FASTDDS_BUILTIN_TRANSPORTS says);
``--ring-env KEY=VALUE`` sets a variable for every ring of the run.

Targets (issue 17): graph >= 0.85 x ring; full pass <= 90 s; single process >= 3000
steps/s. The figure is on the last line: ``graph_ring_ratio: X ratio`` (``full_pass_wall:
X s`` with ``--full``).
"""

import argparse
import json
import os
from pathlib import Path
import re
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time

HERE = Path(__file__).resolve().parent
HELPERS = HERE / '_graph_speed'
RING_NODE = HELPERS / 'ring_node.py'
HOOK_DIR = HELPERS / 'profile_hook'
REPO = HERE.parent
try:
    import flexjoint_ros
except ImportError:  # run from the work tree without PYTHONPATH
    sys.path.insert(0, str(REPO))
    import flexjoint_ros

from flexjoint_ros.ros import transport  # noqa: E402
from flexjoint_ros.tools import runner  # noqa: E402
from flexjoint_ros.tools.domains import free_domain_id  # noqa: E402

RING_ORDER = ('recorder', 'plant', 'encoder', 'controller', 'force', 'observer', 'visualizer')


def ring_order(env: dict) -> tuple:
    """Return the ring's processes: the graph's seven, or six for ``FJB_RING_TRAFFIC=bare``."""
    if env.get('FJB_RING_TRAFFIC', 'graph') == 'bare':
        return RING_ORDER[:-1]
    return RING_ORDER
STALL_RESENDS = 10   # 5 s on one step (a resend every 0.5 s): stalled for good
PROGRESS_MIN = 2000  # a stalled ring's rate up to the stall counts from this many steps
RING_TRIES = 3
PERIOD_S = 1e-4
FULL_STEPS = 90201   # the default scenario (for the timeout of a --full run)
TARGET_RATIO = 0.85
TARGET_FULL_S = 90.0
TARGET_SINGLE = 3000.0
READY_RE = re.compile(r'\[(\d+\.\d+)\] \[plant_simulator\]: all nodes ready: running (\d+) steps')
FINISHED_RE = re.compile(r'\[(\d+\.\d+)\] \[plant_simulator\]: finished (\d+) steps')
PROGRESS_RE = re.compile(r'^  sim t +[\d.]+ s  step (\d+) .* wall +([\d.]+) s$', re.M)
RESEND_RE = re.compile(r'\[plant_simulator\]: no reply for step .*\((\d+) resends so far\)')


class BenchError(RuntimeError):
    pass


class StalledError(BenchError):
    pass


class GraphFailedError(BenchError):
    """A failed ``flexjoint run``; ``partial`` is its rate up to the failure, if measurable."""

    def __init__(self, message: str, partial: dict = None):
        super().__init__(message)
        self.partial = partial


def log(text: str = '') -> None:
    print(text, file=sys.stderr, flush=True)


def base_env(hook_out: Path = None, cprofile: str = '', extra: dict = None,
             init_env: dict = None) -> dict:
    """Environment of every child: the runner's DDS settings, this package, the hook."""
    # the runner's middleware settings (loopback UDP only)
    env = transport.graph_environment()
    paths = [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p]
    package_root = str(Path(flexjoint_ros.__file__).resolve().parents[1])
    if package_root not in paths and 'site-packages' not in package_root:
        paths.insert(0, package_root)
    for key in ('FJB_HOOK_OUT', 'FJB_HOOK_CPROFILE', 'FJB_HOOK_ENV'):
        env.pop(key, None)
    if hook_out is not None or init_env:
        paths.insert(0, str(HOOK_DIR))
    if init_env:
        env['FJB_HOOK_ENV'] = ';'.join(f'{k}={v}' for k, v in init_env.items())
    if hook_out is not None:
        env['FJB_HOOK_OUT'] = str(hook_out)
        if cprofile:
            env['FJB_HOOK_CPROFILE'] = cprofile
    env['PYTHONPATH'] = os.pathsep.join(paths)
    env.update(extra or {})
    return env


terminate = runner.terminate_children


def json_lines(path: Path) -> list:
    out = []
    try:
        text = path.read_text(encoding='utf-8', errors='replace')
    except OSError:
        return out
    for line in text.splitlines():
        line = line.strip()
        if line.startswith('{'):
            try:
                out.append(json.loads(line))
            except ValueError:
                pass
    return out


def native_stacks(procs: dict, work: Path) -> None:
    """Write every thread's native stack of each live ring process (gdb, if installed)."""
    gdb = shutil.which('gdb')
    if not gdb:
        return
    for role, proc in procs.items():
        if proc.poll() is None:
            with open(work / f'ring_{role}.gdb', 'w') as out:
                subprocess.run([gdb, '-p', str(proc.pid), '-batch', '-ex',
                                'thread apply all bt'], stdout=out, stderr=subprocess.STDOUT,
                               timeout=120, check=False)


def ring_resends(work: Path) -> int:
    try:
        return (work / 'ring_plant.err').read_text(errors='replace').count('publishing it again')
    except OSError:
        return 0


def run_ring(steps: int, work: Path, hook_out: Path = None, extra_env: dict = None,
             stacks: bool = False) -> dict:
    """Run the bare ring for ``steps`` steps; return {'rate', 'elapsed_s', 'wall_s', ...}."""
    for old in work.glob('ring_*'):
        old.unlink()
    lease = free_domain_id()
    env = base_env(hook_out, extra=extra_env)
    env['ROS_DOMAIN_ID'] = str(lease.domain)
    procs, outs = {}, {}
    started = time.monotonic()
    timeout_s = 60.0 + steps / 50.0
    plant = recorder = None
    failure = None
    stalled = False
    roles = ring_order(env)
    try:
        for role in roles:
            outs[role] = work / f'ring_{role}.out'
            with open(outs[role], 'w') as out, open(work / f'ring_{role}.err', 'w') as err:
                procs[role] = subprocess.Popen(
                    [sys.executable, str(RING_NODE), role, str(steps)], env=env, stdout=out,
                    stderr=err, start_new_session=True)
        while True:
            time.sleep(0.05)
            plant = plant or next((r for r in json_lines(outs['plant']) if 'steps' in r), None)
            recorder = recorder or next(iter(json_lines(outs['recorder'])), None)
            if plant and recorder:
                break
            dead = [r for r, p in procs.items() if p.poll() is not None]
            if dead:
                failure = f'ring node {dead[0]} exited with {procs[dead[0]].returncode}'
                break
            if time.monotonic() - started > timeout_s:
                failure = (f'ring did not finish {steps} steps within {timeout_s:g} s'
                           if not plant else 'ring recorder did not receive every message')
                break
            if not plant and ring_resends(work) >= STALL_RESENDS:
                stalled = True
                failure = (f'ring stalled: the plant resent one step {STALL_RESENDS} times '
                           f'(Python stacks in ring_*.err'
                           + (', native ones in ring_*.gdb' if stacks else '') + ')')
                if stacks:
                    native_stacks(procs, work)
                for proc in procs.values():
                    if proc.poll() is None:
                        os.kill(proc.pid, signal.SIGUSR1)
                time.sleep(0.5)
                break
    finally:
        killed = terminate(procs)
        lease.release()
    if stalled:
        progress = [r for r in json_lines(outs['plant']) if 'progress' in r]
        if progress and progress[-1]['progress'] >= max(PROGRESS_MIN, steps // 4):
            # the steady rate up to the stall is still a measurement of the ring
            last = progress[-1]
            return {'steps': last['progress'], 'elapsed_s': last['elapsed_s'],
                    'rate': last['progress'] / last['elapsed_s'], 'counts': None,
                    'resends': ring_resends(work), 'killed': killed, 'stalled': True,
                    'wall_s': time.monotonic() - started}
    if failure:
        tails = '\n'.join(f'  {role}: ' + (work / f'ring_{role}.err').read_text()
                          .replace('publishing it again\n', '')[-600:].strip()
                          for role in roles)
        error = StalledError if stalled else BenchError
        raise error(f'{failure}; domain {lease.domain}; stderr tails:\n{tails}')
    return {'steps': plant['steps'], 'elapsed_s': plant['elapsed_s'],
            'rate': plant['steps'] / plant['elapsed_s'], 'counts': recorder['counts'],
            'resends': plant.get('resends', 0), 'killed': killed, 'stalled': False,
            'wall_s': time.monotonic() - started}


def ring_until_done(steps: int, work: Path, stalls: list, **kwargs) -> dict:
    """``run_ring``, again after a stall (at most RING_TRIES runs); stalls are appended."""
    for attempt in range(RING_TRIES):
        try:
            result = run_ring(steps, work, **kwargs)
            if result['stalled']:
                stalls.append(f'stalled after {result["steps"]} steps')
                log(f'  ring stalled after {result["steps"]} of {steps} steps; its rate up '
                    'to the stall is used')
            return result
        except StalledError as error:
            stalls.append(str(error))
            log(f'  ring stalled (try {attempt + 1} of {RING_TRIES}): '
                + str(error).split(';')[0])
            if attempt == RING_TRIES - 1:
                raise
            keep = work / f'stall_{len(stalls)}'
            keep.mkdir(exist_ok=True)
            for path in work.glob('ring_*'):
                shutil.copy(path, keep / path.name)
    raise AssertionError('unreachable')


def parse_plant_log(text: str):
    ready = READY_RE.findall(text)
    finished = FINISHED_RE.findall(text)
    if not ready or not finished:
        return None
    t0 = float(ready[-1][0])
    t1, n1 = float(finished[-1][0]), int(finished[-1][1])
    return n1, t1 - t0


def run_graph(steps, work: Path, single: bool = False, tag: str = 'graph',
              hook_out: Path = None, cprofile: str = '',
              keep_bag: bool = False, init_env: dict = None, extra: tuple = ()) -> dict:
    """``flexjoint run`` for ``steps`` steps (all of the scenario if None); steps/s and wall."""
    bag = work / f'{tag}_bag'
    shutil.rmtree(bag, ignore_errors=True)
    cmd = [sys.executable, '-m', 'flexjoint_ros.tools.cli', 'run', '--bag', str(bag),
           '--no-report']
    if steps:
        cmd += ['--duration', f'{(steps - 1) * PERIOD_S:.6f}']
    # a run whose recorder never hears 'finished' would wait for ever: bounded
    cmd += ['--timeout', f'{120 + (steps or FULL_STEPS) / 100:.0f}']
    if single:
        cmd.append('--single-process')
    cmd += list(extra)
    err_path = work / f'{tag}.err'
    started = time.monotonic()
    with open(work / f'{tag}.out', 'w') as out, open(err_path, 'w') as err:
        proc = subprocess.run(cmd, env=base_env(hook_out, cprofile, init_env=init_env),
                              stdout=out, stderr=err, cwd=str(REPO), timeout=3600,
                              check=False)
    wall = time.monotonic() - started
    text = err_path.read_text(encoding='utf-8', errors='replace')
    if proc.returncode != 0:
        raise GraphFailedError(f'{" ".join(cmd[3:])} exited with {proc.returncode}:\n'
                               f'{text[-2500:]}', progress_rate(text, wall))
    parsed = parse_plant_log(text)
    if parsed is None:
        raise BenchError(f'no plant ready/finished log lines in the output of {tag}')
    n, elapsed = parsed
    if steps and n != steps:
        raise BenchError(f'{tag}: the plant ran {n} steps, expected {steps}')
    if not keep_bag:
        shutil.rmtree(bag, ignore_errors=True)
    resends = [int(m) for m in RESEND_RE.findall(text)]
    return {'steps': n, 'elapsed_s': elapsed, 'rate': n / elapsed, 'wall_s': wall,
            'resends': max(resends, default=0), 'bag': bag, 'stalled': False}


def progress_rate(text: str, wall: float):
    """Return the steady rate of a failed run from the runner's progress lines, or None."""
    points = [(int(step), float(at)) for step, at in PROGRESS_RE.findall(text)]
    moving = [p for p in points if p[0] > 0]
    if len(moving) < 2:
        return None
    first = moving[0]
    last = next(p for p in moving if p[0] == moving[-1][0])   # when the steps stopped
    if last[0] - first[0] < PROGRESS_MIN:
        return None
    rate = (last[0] - first[0]) / (last[1] - first[1])
    return {'steps': last[0], 'elapsed_s': last[0] / rate, 'rate': rate, 'wall_s': wall,
            'resends': max((int(m) for m in RESEND_RE.findall(text)), default=0),
            'bag': None, 'stalled': True}


def same_history(bag_a: Path, bag_b: Path) -> str:
    """Compare two recorded runs field by field; return '' if equal, else what differs."""
    import numpy as np

    from flexjoint_ros.tools.bagdata import history_of

    a, b = history_of(bag_a), history_of(bag_b)
    if len(a) != len(b):
        return f'{len(a)} against {len(b)} steps'
    differ = [name for name in vars(a) if not np.array_equal(getattr(a, name),
                                                               getattr(b, name))]
    return ', '.join(differ)


def graph_until_done(steps, work: Path, failures: list, **kwargs) -> dict:
    """
    ``run_graph``; a failed run is appended to ``failures`` and shown.

    A run that failed after PROGRESS_MIN steps counts with its rate up to the failure (the
    runner's progress lines); an earlier failure is run once more.
    """
    tag = kwargs.get('tag', 'graph')
    for attempt in range(2):
        try:
            return run_graph(steps, work, **kwargs)
        except GraphFailedError as error:
            failures.append(f'{tag}: ' + str(error).splitlines()[-2][:300])
            lines = [line for line in str(error).splitlines() if 'ERROR' in line
                     or 'exited' in line]
            log(f'  {tag} failed: ' + ' | '.join(lines[-2:])[:300])
            if error.partial is not None:
                part = error.partial
                log(f'  {tag}: {part["rate"]:.0f} steps/s up to step {part["steps"]} (runner '
                    'progress lines) is used')
                return part
            if attempt == 1:
                raise
    raise AssertionError('unreachable')


def series(values) -> str:
    """'median (each value)' of ratios, or 'none'."""
    if not values:
        return 'none'
    return f'{statistics.median(values):.3f} (' + ' '.join(f'{r:.3f}' for r in values) + ')'


def experiment(failures: list, steps, work: Path, **kwargs):
    """``graph_until_done`` for an experiment: None (reported, counted) if it fails twice."""
    try:
        return graph_until_done(steps, work, failures, **kwargs)
    except BenchError as error:
        failures.append(str(error))
        log(f'  {kwargs.get("tag")} failed twice: ' + str(error).splitlines()[-1][:200])
        return None


# -- profile report ----------------------------------------------------------------------

def load_hook(out_dir: Path) -> dict:
    records = {}
    for path in sorted(out_dir.glob('*.json')):
        try:
            record = json.loads(path.read_text())
        except ValueError:
            continue
        records[record['tag']] = record
    return records


def report_hook(title: str, records: dict, steps: int, rate: float) -> list:
    """Print per-process costs per step (us) of one hooked run; return the rows."""
    log(f'\n{title}: {steps} steps at {rate:.0f} steps/s = {1e6 / rate:.0f} us/step')
    log('  per step, us: cpu = process CPU (all threads), main = main-thread CPU, cb = in '
        'subscription callbacks (publish included), pub = in publish(), exec = main - cb '
        '(executor: take, deserialize, dispatch), dds = cpu - main (DDS threads); csw = '
        'context switches per step')
    log(f'  {"process":24s} {"cpu%":>5s} {"main%":>5s} {"cpu":>6s} {"main":>6s} '
        f'{"cb":>6s} {"pub":>6s} {"exec":>6s} {"dds":>6s} {"csw":>5s}  transports')
    rows = []
    for tag, rec in sorted(records.items()):
        window = rec.get('window')
        if not window or window['wall'] <= 0:
            continue
        win_steps = window['wall'] * rate
        cb = sum(v[1] for v in rec['callbacks'].values()) / steps
        pub = sum(v[1] for v in rec['publishes'].values()) / steps
        cpu = window['process_cpu'] / win_steps
        main = window['thread_cpu'] / win_steps
        row = {'tag': tag, 'cpu_frac': window['process_cpu'] / window['wall'],
               'main_frac': window['thread_cpu'] / window['wall'],
               'cpu_us': 1e6 * cpu, 'main_us': 1e6 * main, 'callback_us': 1e6 * cb,
               'publish_us': 1e6 * pub, 'executor_us': 1e6 * (main - cb),
               'dds_threads_us': 1e6 * (cpu - main),
               'csw': (window['vcsw'] + window['ivcsw']) / win_steps}
        rows.append(row)
        transports = ','.join(t for t in rec.get('dds_threads', []) if t in ('udp', 'shm'))
        log(f'  {tag:24s} {100 * row["cpu_frac"]:5.0f} {100 * row["main_frac"]:5.0f} '
            f'{row["cpu_us"]:6.0f} {row["main_us"]:6.0f} {row["callback_us"]:6.0f} '
            f'{row["publish_us"]:6.0f} {row["executor_us"]:6.0f} '
            f'{row["dds_threads_us"]:6.0f} {row["csw"]:5.1f}  {transports}')
        for key, (count, seconds, inner) in sorted(rec['callbacks'].items()):
            if count >= steps // 2:
                log(f'      cb  {key:50s} {count:7d} x {1e6 * seconds / count:6.1f} us '
                    f'(publish inside {1e6 * inner / count:5.1f})')
        for topic, (count, seconds, *cpu) in sorted(rec['publishes'].items()):
            if count >= steps // 20:
                cpu_us = f' ({1e6 * cpu[0] / count:5.1f} us CPU)' if cpu else ''
                log(f'      pub {topic:50s} {count:7d} x {1e6 * seconds / count:6.1f} us'
                    + cpu_us)
    total_cpu = sum(r['cpu_us'] for r in rows)
    log(f'  all processes: {total_cpu:.0f} us CPU per step = {total_cpu * rate / 1e6:.2f} '
        f'cores busy of {os.cpu_count()}')
    return rows


def report_cprofile(out_dir: Path, lines: int = 30) -> None:
    import pstats
    for path in sorted(out_dir.glob('*.prof')):
        log(f'\ncProfile {path.stem} (main thread, sorted by tottime):')
        stats = pstats.Stats(str(path), stream=sys.stderr)
        stats.sort_stats('tottime').print_stats(lines)


# -- in-process timing of each node's per-step work ----------------------------------------

def micro() -> dict:
    """Time per call (us) of each node's per-step work, in this process (no DDS)."""
    import timeit

    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState

    from flexjoint_ros.bag.cdr import decode_joint_state, decode_wrench_stamped
    from flexjoint_ros.codec import stamp_ns
    from flexjoint_ros.core.controller import CascadeController, gains_from_bandwidths
    from flexjoint_ros.core.observer import HighGainObserver
    from flexjoint_ros.core.plant import elastic_torque, step as plant_step
    from flexjoint_ros.core.robot import RobotModel
    from flexjoint_ros.core.simulation import (
        initial_state_of_path,
        make_encoder,
        make_process_force,
        tool_point,
    )
    from flexjoint_ros.core.trajectory import joint_reference
    from flexjoint_ros.param_files import load_scenario
    from flexjoint_ros.ros.convert import joint_state, read_joint_state, read_wrench, wrench
    from flexjoint_ros.ros.wire import JointStateCodec, WrenchCodec

    sc = load_scenario()
    model = RobotModel(sc.robot)
    x = initial_state_of_path(model, sc.path)
    names = ('joint1', 'joint2')
    encoder = make_encoder(sc)
    controller = CascadeController(gains_from_bandwidths(sc.controller, sc.robot),
                                   sc.robot.gear_ratios, sc.robot.torque_constants_nm_per_v)
    force = make_process_force(sc.process_model, sc.milling, sc.workpiece)
    observer = HighGainObserver(sc.observer, RobotModel(sc.observer_robot))
    observer.reset((x[4], x[5]), (x[6], x[7]))
    t_cut = 0.5 * sc.path.duration_s
    stamp = 12_345 * 100_000
    js = joint_state(stamp, names, x[0:2], x[2:4], (0.1, 0.2))
    ws = wrench(stamp, (1.0, 2.0), 'tool0')
    js_bytes = serialize_message(js)
    ws_bytes = serialize_message(ws)
    gamma = (0.01, 0.02)
    cases = {
        'convert.joint_state (build a JointState)':
            lambda: joint_state(stamp, names, x[0:2], x[2:4], (0.1, 0.2)),
        'convert.read_joint_state (validate)': lambda: read_joint_state(js, names),
        'convert.wrench (build)': lambda: wrench(stamp, (1.0, 2.0), 'tool0'),
        'convert.read_wrench': lambda: read_wrench(ws, 'tool0'),
        'serialize JointState': lambda: serialize_message(js),
        'deserialize JointState': lambda: deserialize_message(js_bytes, JointState),
        'serialize WrenchStamped': lambda: serialize_message(ws),
        'deserialize WrenchStamped': lambda: deserialize_message(ws_bytes, WrenchStamped),
        'recorder: codec.stamp_ns of raw bytes': lambda: stamp_ns(js_bytes),
        'plant: core.plant.step (RK4)':
            lambda: plant_step(model, x, gamma, (1.0, 2.0), 1e-4, sc.plant_substeps),
        'plant: elastic_torque': lambda: elastic_torque(model, x),
        'encoder: core encoder.step': lambda: encoder.step((x[4], x[5]), (x[6], x[7]), 1e-4),
        'controller: joint_reference (IK)': lambda: joint_reference(model, sc.path, t_cut),
        'controller: cascade step':
            lambda: controller.step((x[0], x[1]), (0.0, 0.0), (x[4], x[5]), (x[6], x[7]), 1e-4),
        'force: tool_point + milling force':
            lambda: force(*tool_point(model, (x[0], x[1]), (x[2], x[3]))),
        'observer: core step + estimate':
            lambda: (observer.step((x[4], x[5]), (x[6], x[7]), gamma, 1e-4),
                     observer.estimate()),
    }
    joints, wrenches = JointStateCodec(names), WrenchCodec('tool0')
    cases.update({
        'graph: wire JointState encode': lambda: joints.encode(stamp, x[0:2], x[2:4], (0.1, 0.2)),
        'graph: wire JointState decode + check': lambda: joints.decode(js_bytes),
        'graph: wire WrenchStamped encode': lambda: wrenches.encode(stamp, (1.0, 2.0)),
        'graph: wire WrenchStamped decode + check': lambda: wrenches.decode(ws_bytes),
        'bag reader: cdr.decode_joint_state (rosbags)': lambda: decode_joint_state(js_bytes),
        'bag reader: cdr.decode_wrench_stamped (rosbags)': lambda: decode_wrench_stamped(ws_bytes),
    })
    out = {}
    log('\nin-process time per call of the per-step work (best of 5 x 2000, us):')
    for name, fn in cases.items():
        best = min(timeit.repeat(fn, number=2000, repeat=5)) / 2000
        out[name] = 1e6 * best
        log(f'  {name:44s} {out[name]:7.2f}')
    return out


# -- each node's per-step work in-process, through its own callbacks -----------------------

# the parts a node's own CPU is summed into: the wire codecs with the lockstep gates and
# checks, the core's physics, the node's own code, rclpy (publish), the bag writer, mcap
AREAS = (('wire+gates', ('ros/wire.py', 'ros/lockstep.py', 'flexjoint_ros/codec.py',
                         'nodes/base.py')),
         ('core', ('flexjoint_ros/core/',)), ('bag writer', ('flexjoint_ros/bag/',)),
         ('mcap', ('/mcap/',)), ('node', ('flexjoint_ros/nodes/',)),
         ('rclpy', ('/rclpy/',)))


def cost_area(path: str, func: str) -> str:
    """Return the part of a step's work a profiled function belongs to (AREAS)."""
    if 'rclpy' in func:
        return 'rclpy'
    for area, marks in AREAS:
        if any(mark in path for mark in marks):
            return area
    return 'other'


def node_costs(steps: int = 2000, top: int = 6) -> dict:
    """
    CPU per step (us) of each node's callbacks, the nodes built as the runner builds them.

    The seven nodes are built in one process from the run's parameter files (as
    ``--single-process`` builds them) and driven by hand, one lockstep step after the
    other: each node's subscription callbacks get the bytes the graph would deliver
    (publish included, into writers with no reader: each node is alone in a domain of its
    own), so the figures hold no DDS delivery and no executor, only what the node itself
    does a step. CPU time of this thread (``time.thread_time``, for cProfile too), so
    other processes' load inflates them less than wall time.
    Prints, per node, its CPU per step and its ``top`` functions (cProfile, own time, over
    a quarter as many steps more: the profiler's own cost stays out of the figures).
    """
    import cProfile
    import pstats

    from builtin_interfaces.msg import Time
    import rclpy
    from rclpy.context import Context
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock as ClockMsg

    from flexjoint_ros.param_files import NODE_NAMES
    from flexjoint_ros.ros import topics as t
    from flexjoint_ros.tools.preflight import node_class

    work = Path(tempfile.mkdtemp(prefix='node_costs_'))
    profiled = max(steps // 4, 100)
    overrides, _ = runner.build_run(None, work / 'bag', (steps + profiled + 5) * PERIOD_S, 0,
                                    visualizer=True)
    # each node alone in a domain of its own: its writers have no reader to deliver to
    leases, contexts, nodes = [], [], {}
    try:
        for name in NODE_NAMES:
            leases.append(free_domain_id())
            contexts.append(Context())
            rclpy.init(context=contexts[-1], args=[], domain_id=leases[-1].domain)
            nodes[name] = node_class(name)(
                context=contexts[-1], use_global_arguments=False,
                cli_args=runner.node_arguments(name, None, overrides))
        plant, encoder, controller = (nodes[n] for n in NODE_NAMES[:3])
        force, observer, recorder, viewer = (nodes[n] for n in NODE_NAMES[3:])

        def subscription(node, topic):
            name = node.resolve_topic_name(topic)
            return next(s.callback for s in node.subscriptions if s.topic_name == name)

        recorded = {name: (lambda data, topic=topic: recorder._on_message(topic, data))
                    for name, topic in recorder._topics.items()}
        viewed = {topic: subscription(viewer, topic) for topic in (
            t.PLANT_JOINT_STATES, t.OBSERVER_JOINT_STATES, t.PROCESS_WRENCH,
            t.ESTIMATED_WRENCH)}

        recorded = {name: recorded[recorder.resolve_topic_name(name)] for name in (
            t.PLANT_MOTOR_STATES, t.PLANT_JOINT_STATES, t.ENCODER_JOINT_STATES, t.MOTOR_TORQUE,
            t.PROCESS_WRENCH, t.OBSERVER_JOINT_STATES, t.ESTIMATED_WRENCH, t.CLOCK)}

        def record(topic, data):
            recorded[topic](data)

        cpu = {name: 0.0 for name in NODE_NAMES}
        thread_time = time.thread_time
        profiles = {name: cProfile.Profile(thread_time) for name in NODE_NAMES}

        profiling = []

        def call(name, fn, *args):
            if profiling:
                profile = profiles[name]
                profile.enable()
                fn(*args)
                profile.disable()
                return
            start = thread_time()
            fn(*args)
            cpu[name] += thread_time() - start

        plant.start()     # step 0 published (the node's own start, run_info included)
        # first the figures, then a quarter as many steps under cProfile for the top lists
        for k in range(steps + profiled):
            if k == steps:
                profiling.append(True)
            joint, motor = plant._step_messages
            stamp_ns = plant.step_index * plant.dt_ns
            call('encoder_quantizer', encoder.on_motor_state, motor)
            measured = encoder.last_output
            call('process_force', force.on_state, joint)
            planar = force.last_output[0]
            call('observer', observer.on_measurement, measured)
            estimate, estimated_wrench = observer.last_estimate[1:]
            call('axis_controller', controller.on_force, t.ESTIMATED_WRENCH, estimated_wrench)
            call('axis_controller', controller.on_force, t.PROCESS_WRENCH, planar)
            call('axis_controller', controller.on_measurement, measured)
            torque = controller.last_output
            call('observer', observer.on_torque, torque)
            for topic, data in ((t.PLANT_JOINT_STATES, joint),
                                (t.OBSERVER_JOINT_STATES, estimate),
                                (t.PROCESS_WRENCH, planar),
                                (t.ESTIMATED_WRENCH, estimated_wrench)):
                call('visualizer', viewed[topic], data)
            for topic, data in ((t.PLANT_MOTOR_STATES, motor), (t.PLANT_JOINT_STATES, joint),
                                (t.ENCODER_JOINT_STATES, measured),
                                (t.MOTOR_TORQUE, torque), (t.PROCESS_WRENCH, planar),
                                (t.OBSERVER_JOINT_STATES, estimate),
                                (t.ESTIMATED_WRENCH, estimated_wrench)):
                call('bag_recorder', record, topic, data)
            if stamp_ns % (plant.clock_every * plant.dt_ns) == 0:
                clock = serialize_message(ClockMsg(clock=Time(sec=stamp_ns // 10**9,
                                                              nanosec=stamp_ns % 10**9)))
                call('bag_recorder', record, t.CLOCK, clock)
            call('plant_simulator', plant.on_wrench, planar)
            call('plant_simulator', plant.on_torque, torque)
        out = {}
        log(f"\nin-process CPU per step of each node's callbacks ({steps} steps, publish "
            'included, no DDS delivery, no executor), us; its top functions by own CPU:')
        total = {}
        for name in NODE_NAMES:
            out[name] = 1e6 * cpu[name] / steps
            log(f'  {name:18s} {out[name]:7.1f} us/step; share of its profiled CPU:')
            stats = pstats.Stats(profiles[name])
            total[name] = sum(row[2] for row in stats.stats.values()) or 1.0
            rows = sorted(stats.stats.items(), key=lambda kv: kv[1][2], reverse=True)[:top]
            for (path, line, func), (_, calls, own, _cum, _) in rows:
                where = f'{Path(path).parent.name}/{Path(path).name}:{line}' if line else ''
                log(f'      {100 * own / total[name]:5.1f} %  {calls / profiled:4.1f} x  '
                    f'{func} {where}')
            areas = {}
            for (path, _, func), row in stats.stats.items():
                area = cost_area(path, func)
                areas[area] = areas.get(area, 0.0) + row[2]
            log('      by part: ' + ', '.join(
                f'{area} {100 * own / total[name]:.0f} %' for area, own
                in sorted(areas.items(), key=lambda kv: -kv[1])[:5]))
        log(f'  all nodes          {sum(out.values()):7.1f} us/step')
        return out
    finally:
        for node in nodes.values():
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            node.destroy_node()
        for context in contexts:
            rclpy.try_shutdown(context=context)
        for lease in leases:
            lease.release()
        shutil.rmtree(work, ignore_errors=True)


# -- main ----------------------------------------------------------------------------------

def parse_env(entries) -> dict:
    out = {}
    for entry in entries or ():
        key, sep, value = entry.partition('=')
        if not sep or not key:
            raise SystemExit(f'--ring-env {entry!r}: expected KEY=VALUE')
        out[key] = value
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--steps', type=int, default=20000,
                        help='control steps of each run (default 20000)')
    parser.add_argument('--rounds', type=int, default=1,
                        help='repeat ring, graph, single process this often; medians reported')
    parser.add_argument('--full', action='store_true',
                        help='also run the whole default scenario and report its wall time')
    parser.add_argument('--profile', action='store_true',
                        help='hooked runs of ring, graph and single process: costs per step')
    parser.add_argument('--cprofile', default='',
                        help='with --profile: cProfile these process tags (comma list, or all)')
    parser.add_argument('--micro', action='store_true',
                        help="time each node's per-step work in-process")
    parser.add_argument('--nodes', action='store_true',
                        help='CPU per step of each node built as the runner builds it, '
                        'driven in-process through its callbacks, with its top functions')
    parser.add_argument('--ring-env', action='append', metavar='KEY=VALUE',
                        help='an environment variable for the ring only (experiments)')
    parser.add_argument('--variant', action='append', metavar='KEY=VALUE',
                        help='each round also runs the ring with these variables and '
                        'reports its rate against the plain ring (e.g. transports, executor)')
    parser.add_argument('--graph-variant', action='append', metavar='KEY=VALUE',
                        help='each round also runs the graph (both modes) with these '
                        'variables set at every rclpy.init (the hook), e.g. UDP only, and '
                        'checks that it records the same run')
    parser.add_argument('--ring-only', action='store_true', help='measure the ring only')
    parser.add_argument('--correction', default='estimated',
                        choices=('estimated', 'truth', 'off'),
                        help='each round also runs the graph with this tool-path correction '
                        '(the observer, or the force model, on the critical path) and '
                        'reports its rate against the plain graph of the same round'),
    parser.add_argument('--stall-stacks', action='store_true',
                        help='on a ring stall also save native stacks (gdb)')
    parser.add_argument('--keep', action='store_true', help='keep the work directory')
    args = parser.parse_args(argv)
    if args.steps < 10:
        parser.error('--steps must be >= 10')
    if args.nodes:
        # in-process only: no ring, no graph run
        costs = node_costs(min(args.steps, 5000))
        print('node_cpu_per_step_us: ' + ', '.join(f'{k} {v:.1f}' for k, v in costs.items()))
        print(f'nodes_cpu_per_step: {sum(costs.values()):.1f} us')
        return 0
    ring_env = parse_env(args.ring_env)
    variant_env = dict(ring_env, **parse_env(args.variant)) if args.variant else None

    work = Path(tempfile.mkdtemp(prefix='graph_speed_'))
    log(f'graph_speed: {args.steps} steps per run, {args.rounds} round(s), work directory '
        f'{work}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}'
        + (f', ring env {ring_env}' if ring_env else ''))
    rings, graphs, singles, ratios, variants = [], [], [], [], []
    corrected = []
    graph_env = parse_env(args.graph_variant)
    trials = []   # (name, run_graph arguments): the graph experiments of every round
    if graph_env:
        trials.append((f'variant {graph_env}', {'init_env': graph_env}))
    trial_results = {name: {'multi': [], 'single': [], 'checks': [], 'failed': 0,
                            'stalled': 0} for name, _ in trials}
    ring_resends, graph_resends = [], []
    stalls, failures = [], []
    full = None
    try:
        for i in range(args.rounds):
            ring = ring_until_done(args.steps, work, stalls, extra_env=ring_env,
                                   stacks=args.stall_stacks)
            rings.append(ring['rate'])
            ring_resends.append(ring['resends'])
            log(f'  round {i + 1}: ring          {ring["rate"]:7.0f} steps/s '
                f'({ring["steps"]} steps in {ring["elapsed_s"]:.2f} s, {ring["resends"]} '
                f'resends, wall {ring["wall_s"]:.1f} s)')
            if variant_env:
                var = ring_until_done(args.steps, work, stalls, extra_env=variant_env,
                                      stacks=args.stall_stacks)
                variants.append(var['rate'] / ring['rate'])
                log(f'  round {i + 1}: ring variant  {var["rate"]:7.0f} steps/s '
                    f'({var["steps"]} steps in {var["elapsed_s"]:.2f} s, {var["resends"]} '
                    f'resends): {variants[-1]:.3f} of the ring')
            if args.ring_only:
                continue
            graph = graph_until_done(args.steps, work, failures, tag=f'graph{i}',
                                     keep_bag=bool(trials))
            graphs.append(graph['rate'])
            graph_resends.append(graph['resends'])
            ratios.append(graph['rate'] / ring['rate'])
            log(f'  round {i + 1}: graph         {graph["rate"]:7.0f} steps/s '
                f'({graph["elapsed_s"]:.2f} s, {graph["resends"]} resends, command '
                f'{graph["wall_s"]:.1f} s): {ratios[-1]:.3f} of the ring')
            if args.correction != 'off':
                on = graph_until_done(args.steps, work, failures, tag=f'corrected{i}',
                                      extra=('--correction', args.correction))
                corrected.append(on['rate'] / graph['rate'])
                log(f'  round {i + 1}: corrected     {on["rate"]:7.0f} steps/s '
                    f'({args.correction}): {corrected[-1]:.3f} of the graph')
            single = graph_until_done(args.steps, work, failures, single=True,
                                      tag=f'single{i}')
            singles.append(single['rate'])
            log(f'  round {i + 1}: single proc.  {single["rate"]:7.0f} steps/s '
                f'({single["elapsed_s"]:.2f} s, command {single["wall_s"]:.1f} s)')
            for t, (name, kwargs) in enumerate(trials):
                res = trial_results[name]
                multi = experiment(failures, args.steps, work, tag=f'trial{t}_graph{i}',
                                   keep_bag=True, **kwargs)
                if multi is None:
                    res['failed'] += 1
                else:
                    res['multi'].append(multi['rate'] / graph['rate'])
                    if multi['bag'] and graph['bag']:
                        differ = same_history(graph['bag'], multi['bag'])
                        res['checks'].append(differ)
                        shutil.rmtree(multi['bag'], ignore_errors=True)
                        check = f'DIFFERS in {differ}' if differ else 'identical'
                    else:
                        res['stalled'] += 1
                        check = 'not compared (a run stalled)'
                    log(f'  round {i + 1}: {name}: graph {multi["rate"]:7.0f} steps/s, '
                        f'{res["multi"][-1]:.3f} of the graph ({multi["resends"]} resends); '
                        'recorded run ' + check)
                one = experiment(failures, args.steps, work, single=True,
                                 tag=f'trial{t}_single{i}', **kwargs)
                if one is None:
                    res['failed'] += 1
                else:
                    res['single'].append(one['rate'] / single['rate'])
                    log(f'  round {i + 1}: {name}: single process {one["rate"]:7.0f} '
                        f'steps/s, {res["single"][-1]:.3f} of the single process')
            if trials and graph['bag']:
                shutil.rmtree(graph['bag'], ignore_errors=True)
        if args.full:
            full = graph_until_done(None, work, failures, tag='full')
            log(f'  full scenario: {full["steps"]} steps at {full["rate"]:.0f} steps/s '
                f'({full["elapsed_s"]:.1f} s stepping, {full["resends"]} resends), command '
                f'{full["wall_s"]:.1f} s')
        if args.profile:
            for name in ('ring', 'graph', 'single'):
                out = work / f'hook_{name}'
                shutil.rmtree(out, ignore_errors=True)
                out.mkdir()
                if name == 'ring':
                    res = ring_until_done(args.steps, work, stalls, hook_out=out,
                                          extra_env=ring_env)
                else:
                    res = graph_until_done(args.steps, work, failures,
                                           single=name == 'single', tag=f'hooked_{name}',
                                           hook_out=out, cprofile=args.cprofile)
                what = f'cProfile {args.cprofile}' if args.cprofile else 'timing only'
                report_hook(f'hooked {name} ({what})', load_hook(out), args.steps,
                            res['rate'])
                if args.cprofile:
                    report_cprofile(out)
        if args.micro:
            micro()
    except BenchError as error:
        log(f'graph_speed: {error}')
        log(f'work directory kept: {work}')
        return 1

    ring_rate = statistics.median(rings)
    if variants:
        print(f'ring_variant_ratio: {statistics.median(variants):.3f} '
              f'({" ".join(f"{r:.3f}" for r in variants)}; variant {variant_env})')
    if args.ring_only:
        print(f'ring_stalls: {len(stalls)} runs; resends {sum(ring_resends)}')
        print(f'ring_steps_per_s: {ring_rate:.0f} steps/s')
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
        return 0
    print(f'ring_steps_per_s: {ring_rate:.0f} steps/s')
    graph_rate = statistics.median(graphs)
    single_rate = statistics.median(singles)
    ratio = statistics.median(ratios)
    print(f'graph_steps_per_s: {graph_rate:.0f} steps/s')
    print(f'single_process_steps_per_s: {single_rate:.0f} steps/s')
    if corrected:
        print(f'corrected_graph_ratio: {statistics.median(corrected):.3f} of the uncorrected '
              f'graph ({args.correction}; {" ".join(f"{r:.3f}" for r in corrected)})')
    print(f'stalls and resends: ring stalled {len(stalls)} runs, resent {sum(ring_resends)} '
          f'steps; graph resent {sum(graph_resends)} steps; {len(failures)} graph runs failed'
          + (': ' + '; '.join(f.split(':')[0] for f in failures) if failures else ''))
    if args.rounds > 1:
        print(f'graph_ring_ratios: {" ".join(f"{r:.3f}" for r in ratios)}')
    for name, res in trial_results.items():
        same = 'identical' if not any(res['checks']) else 'DIFFERENT: ' + '; '.join(
            c for c in res['checks'] if c)
        print(f'trial {name}: graph x{series(res["multi"])}, single process '
              f'x{series(res["single"])}; recorded runs {same} ({len(res["checks"])} '
              f'compared); stalled {res["stalled"]}, failed {res["failed"]} runs')
    met = {True: 'met', False: 'NOT met'}
    targets = [f'graph/ring {ratio:.3f} >= {TARGET_RATIO:g} {met[ratio >= TARGET_RATIO]}',
               f'single process {single_rate:.0f} >= {TARGET_SINGLE:g} steps/s '
               f'{met[single_rate >= TARGET_SINGLE]}']
    if full is not None:
        targets.append(f'full pass {full["wall_s"]:.1f} s <= {TARGET_FULL_S:g} s '
                       f'{met[full["wall_s"] <= TARGET_FULL_S]}')
    print('targets: ' + '; '.join(targets))
    if full is not None:
        print(f'full_pass_steps_per_s: {full["rate"]:.0f} steps/s')
        print(f'full_pass_stepping: {full["elapsed_s"]:.1f} s')
        print(f'graph_ring_ratio: {ratio:.3f} ratio')
        print(f'full_pass_wall: {full["wall_s"]:.1f} s')
    else:
        print(f'graph_ring_ratio: {ratio:.3f} ratio')
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
