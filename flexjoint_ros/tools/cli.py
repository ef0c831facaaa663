"""
The ``flexjoint`` command: one entry point for the tools (docs/interfaces.md).

On a colcon install it runs as ``ros2 run flexjoint_ros flexjoint <subcommand>``.
"""

import argparse
import json
import os
from pathlib import Path
import sys
import time

from ..core.correction import CORRECTION_MODES
from ..core.observer import NonFiniteEstimateError
from ..core.scenario import ENCODER_CASES


def _progress(step: int, n_steps: int, started=[None]) -> None:  # noqa: B006 - a timer
    now = time.monotonic()
    if started[0] is None or step == 0:
        started[0] = now
    rate = step / (now - started[0]) if now > started[0] else 0.0
    print(f'  step {step:>7d} / {n_steps}  ({100.0 * step / n_steps:5.1f} %)  '
          f'{rate:8.0f} steps/s', file=sys.stderr, flush=True)


def robot_files(args) -> tuple:
    """
    Return (model file, true-robot file) of ``--model``, ``--true-robot``, checked.

    A file with an unknown key or a bad value raises ValueError in one line naming the
    key and the file (exit status 2), before any work.
    """
    from ..robot_file import check_robot_files
    robots = (getattr(args, 'model', None), getattr(args, 'true_robot', None))
    check_robot_files(*robots)
    return robots


def _model_changes(args) -> dict:
    """Return ``--model``'s robot.* values (checked): replay's and sweep's one model user."""
    if not args.model:
        return {}
    from ..robot_file import robot_file_values
    robot_files(args)
    return robot_file_values(args.model)


def cmd_paper_table(args) -> int:
    """Simulate in process and print the paper table (and plots with --plots)."""
    from ..core.simulation import simulate
    from ..param_files import load_scenario
    from .analysis import format_table, paper_table

    overrides = {'duration_s': args.duration} if args.duration else {}
    if args.case:
        overrides['encoder_case'] = args.case
    scenario = load_scenario(args.scenario, overrides or None, robots=robot_files(args))
    if args.p:
        scenario = _with_observer_tuning(scenario, args.p)
    if args.correction:
        from dataclasses import replace
        scenario = replace(scenario, correction=replace(scenario.correction,
                                                        mode=args.correction)).validate()
    try:
        history = simulate(scenario, progress=None if args.json else _progress)
        # no run_info behind an in-process run: its tuning is the scenario's (with -p)
        table = paper_table(history, scenario, set_by='scenario')
    except NonFiniteEstimateError as error:
        print(f'flexjoint paper-table: {error}', file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(table, indent=2))
    else:
        print(format_table(table))
    if args.plots:
        _report(history, scenario, table, args.plots)
    return _diverged_status('paper-table', table)


def _diverged_status(command: str, table: dict) -> int:
    """Say in one line which row diverged (case and window) and return 1; 0 if none did."""
    diverged = table.get('diverged') or ()
    if not diverged:
        return 0
    more = f' (and {len(diverged) - 1} more rows)' if len(diverged) > 1 else ''
    print(f'flexjoint {command}: diverged: {diverged[0]}{more}', file=sys.stderr)
    return 1


def _with_observer_tuning(scenario, assignments):
    """Return the scenario with ``-p NAME:=VALUE`` applied to its observer, as replay does."""
    from dataclasses import asdict, replace

    from .replay import parse_assignments, resolve_tuning
    current = {f'observer.{k}': v for k, v in asdict(scenario.observer).items()}
    current.update({f'robot.{k}': v for k, v in scenario.observer_robot.to_dict().items()})
    params, robot, _ = resolve_tuning(current, parse_assignments(assignments))
    return replace(scenario, observer=params, observer_robot=robot).validate()


def _report(history, scenario, table, out_dir) -> None:
    from .analysis import case_estimates, CASES, tuning_label
    from .plots import write_figures
    estimates = {case: case_estimates(history, scenario, case) for case in CASES}
    paths = write_figures(history, scenario, estimates, table['windows'], out_dir,
                          tunings={c: tuning_label(t) for c, t in table['tunings'].items()})
    print(f'wrote {len(paths)} figures to {out_dir}', file=sys.stderr)


def _out_in_use(command: str, out, default=None) -> bool:
    """
    Say so and return True if ``--out`` would overwrite something (checked before any work).

    A replay's new bag must not exist; a report or sweep directory may exist only empty,
    or be the default BAG/report, BAG/sweep, which a new report or sweep refreshes.
    """
    if out is None or not out.exists():
        return False
    if default is not None and out.is_dir():
        if out.resolve() == default.resolve() or not any(out.iterdir()):
            return False
        print(f'flexjoint {command}: --out {out} exists and is not empty; choose another '
              f'--out (only the default {default} is refreshed in place)', file=sys.stderr)
        return True
    print(f'flexjoint {command}: --out {out} exists; choose another --out', file=sys.stderr)
    return True


def _say_if_no_cut(bag, windows: dict, end_s: float) -> None:
    """Print the no-cut line (analysis.no_cut_message, the same in every command) if no window."""
    if not windows:
        from .analysis import no_cut_message
        print(no_cut_message(bag, end_s), file=sys.stderr)


def cmd_report(args) -> int:
    """Write the figures and the summary of a recorded run."""
    from .report import write_report
    if _out_in_use('report', args.out, args.bag / 'report'):
        return 2
    result = write_report(args.bag, args.out)
    _say_if_no_cut(args.bag, result['table']['windows'], result['end_s'])
    if args.json:
        print(json.dumps({'figures': result['figures'], 'summary': result['summary'],
                          'table': result['table']}, indent=2))
    else:
        print(f"wrote {len(result['figures'])} figures and {result['summary']}")
    return 0


def cmd_run(args) -> int:
    """Run the node graph, record the bag, print the table from the bag."""
    from ..param_files import load_scenario
    from .analysis import format_table, paper_table
    from .bagdata import history_of, scenario_of
    from .run_errors import RunError
    from .runner import run_graph

    robots = robot_files(args)
    scenario = load_scenario(args.scenario, robots=robots)
    name = scenario.name
    observer_params = {}
    if args.p:
        from .replay import parse_assignments, ReplayError
        observer_params = parse_assignments(args.p)
        errors = sorted(name for name in observer_params if name.startswith('model_error.'))
        if errors:
            # the node assumes robot.* as given; a relative model error is a replay's
            raise ReplayError(f'-p {errors[0]}: a model error is for replay and sweep; '
                              'the observer node takes robot.<field> instead')
        scenario = _with_observer_tuning(scenario, args.p)   # refuse a bad tuning first
    if args.correction:
        from dataclasses import replace
        # a correction that cannot help with this estimate is refused before the run
        replace(scenario, correction=replace(scenario.correction,
                                             mode=args.correction)).validate()
    bag = args.bag or Path('bags') / f'{name}_{time.strftime("%Y%m%d-%H%M%S")}'
    if bag.exists():
        print(f'flexjoint run: {bag} exists; choose another --bag', file=sys.stderr)
        return 2
    bag.parent.mkdir(parents=True, exist_ok=True)
    try:
        run_graph(args.scenario, bag, args.duration, args.single_process, args.domain_id,
                  args.wait_subscribers, args.timeout, correction=args.correction,
                  observer_params=observer_params, visualizer=not args.no_visualizer,
                  foxglove_port=args.foxglove, robots=robots,
                  leave_participant=args.own_process,
                  **_cell_options(args))
    except RunError as error:
        print(f'flexjoint run: {error}', file=sys.stderr)
        return error.exit_status
    if args.nodes and 'bag_recorder' not in args.nodes.split(','):
        print('flexjoint run: finished; the bag is on the host of bag_recorder',
              file=sys.stderr)
        return 0
    if args.no_report:
        from .param_changes import parameter_changes
        history = history_of(bag)
        table = paper_table(history, scenario_of(bag), changes=parameter_changes(bag))
        end_s = float(history.t_s[-1])
    else:
        from .report import write_report
        result = write_report(bag)
        table, end_s = result['table'], result['end_s']
        print(f"report: {len(result['figures'])} figures and {result['summary']}",
              file=sys.stderr)
    _say_if_no_cut(bag, table['windows'], end_s)
    print(json.dumps(table, indent=2) if args.json else format_table(table))
    print(f'bag: {bag}', file=sys.stderr)
    return _diverged_status('run', table)


def _cell_options(args) -> dict:
    """Return the options for other hosts and pacing as run_graph keywords."""
    if args.nodes and args.domain_id is None:
        raise ValueError('--nodes needs a fixed --domain-id: the other part of the graph '
                         'must join the same domain')
    return {'discovery': args.discovery, 'peers': tuple(args.peer), 'rate': args.rate,
            'nodes': args.nodes.split(',') if args.nodes else None,
            'wait_timeout_s': args.wait_timeout, 'namespace': args.namespace,
            'no_retune': args.no_retune, 'allow_retune': args.allow_retune,
            'expose': tuple(args.expose), 'certs': args.certs}



def cmd_certs(args) -> int:
    """Make a run CA and one certificate directory per host (tools/certs.py)."""
    from .certs import make_certs
    for host in make_certs(args.directory, args.hosts, args.days):
        print(f'flexjoint certs: {host}: give it to that host, for '
              f'flexjoint run --nodes ... --certs {host}', file=sys.stderr)
    print(f'flexjoint certs: keep {args.directory / "ca"} (the CA key) on this machine only',
          file=sys.stderr)
    return 0


def _print_tuning_changes(bag, result, changes) -> None:
    """Name the recorded retunes replay applied, or say why it did not."""
    from .param_changes import describe, parameter_changes
    for change in result['tuning_changes']:
        print(f'  retuned: {describe(change)}')
    if changes and any(c['node'] == 'observer' for c in parameter_changes(bag)):
        print('  the run retuned its observer: your tuning replaces it for the whole run')


def cmd_replay(args) -> int:
    """Re-estimate a bag with a new observer tuning; print metrics; optionally a new bag."""
    from ..core.model_error import label
    from .analysis import _fmt
    from .replay import (
        parse_assignments,
        parse_model_errors,
        public,
        replay,
        tuning_from_file,
        write_replay_bag,
    )

    if _out_in_use('replay', args.out):
        return 2
    changes = tuning_from_file(args.params) if args.params else {}
    changes.update(_model_changes(args))
    changes.update(parse_assignments(args.p))
    changes.update(parse_model_errors(args.model_error))
    try:
        result = replay(args.bag, changes, args.case)
    except NonFiniteEstimateError as error:
        print(f'flexjoint replay: {error}; no figure printed, no bag written', file=sys.stderr)
        return 1
    _say_if_no_cut(args.bag, result['window_times'], float(result['_estimates'][0].t_s[-1]))
    if args.out:
        counts = write_replay_bag(args.bag, args.out, result)
        print(f'wrote {args.out}: {sum(counts.values())} messages', file=sys.stderr)
    if args.json:
        print(json.dumps(public(result), indent=2))
        return 0
    print(f"case {result['case']}; tuning " + ', '.join(
        f'{k.split(".", 1)[1]}={v}' for k, v in result['tuning'].items())
        + f"; {label(result['model_error'])}")
    print(f"  {result['origins']}")
    _print_tuning_changes(args.bag, result, changes)
    for name, row in result['windows'].items():
        print(f"  {name:11s} q err max {_fmt(row['q_err_max_rad'])} rad   qd err max "
              f"{_fmt(row['qd_err_max_rad_s'])} rad/s   F err max {row['force_err_max_n']:.3g} N"
              f"  rms {row['force_err_rms_n']:.3g} N")
    return 0


def cmd_sweep(args) -> int:
    """Evaluate a grid of observer tunings over a bag in one vectorised pass; write the table."""
    from .sweep import format_summary, NoCutError, parse_grid, sweep

    if _out_in_use('sweep', args.out, args.bag / 'sweep'):
        return 2
    grid = [parse_grid(spec) for spec in args.grid]
    try:
        print(format_summary(sweep(args.bag, grid, args.case, args.out,
                                   model=_model_changes(args))))
    except NoCutError as error:
        print(f'{error}; sweep wrote nothing', file=sys.stderr)
    return 0


def cmd_view(args) -> int:
    """Serve a running graph to the Foxglove app (a graph started by hand or by another run)."""
    from ..ros.spin import main_for
    from .live_view import FoxgloveViewNode
    from .runner import live_view_arguments

    live_args = live_view_arguments(args.port, 'subnet' if args.all_interfaces else 'localhost',
                                    args.namespace)
    return main_for(FoxgloveViewNode, ['flexjoint view', *live_args])


def cmd_play(args) -> int:
    """Publish a bag's measurements and commands to a live observer, lockstep or paced."""
    from .play import play, PlayError

    try:
        result = play(args.bag, args.topics, args.rate, args.domain_id, args.timeout,
                      out=args.out, namespace=args.namespace)
    except PlayError as error:
        print(f'flexjoint play: {error}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('flexjoint play: interrupted', file=sys.stderr)
        return 130
    nominal = f' (nominal {result["nominal_s"]:.3f} s)' if result['nominal_s'] else ''
    print(f"flexjoint play: played {result['steps']} steps, "
          f"{sum(result['messages'].values())} messages in {result['play_s']:.3f} s{nominal}; "
          f"{len(result['estimates'])} estimates received", file=sys.stderr)
    if args.out:
        print(f"wrote {args.out}: {sum(result['out'].values())} messages (live estimates on "
              'observer/joint_states, estimated_wrench; the played ones under recorded/, in '
              "the bag's namespace)", file=sys.stderr)
    return 0


def cmd_identify(args) -> int:
    """Identify K, J_m, f_m, f_q per axis from an identification bag; write a robot file."""
    if 'scipy.linalg' not in sys.modules:
        # before scipy's BLAS loads: the fit's 10x10 expm calls take 24 us on one thread and
        # 6-30 ms when its thread pool fights other processes for 2 cores (decisions.md)
        os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
    from .identify import format_result, identified_robot_file, identify_bag

    started = time.monotonic()
    _, result = identify_bag(args.bag)
    args.out.write_text(identified_robot_file(result, args.bag), encoding='utf-8')
    if args.json:
        print(json.dumps(result.as_json(), indent=1))
    else:
        print(format_result(result))
        print(f'wrote {args.out} ({time.monotonic() - started:.1f} s); use it with '
              f'--model {args.out}')
    return 0


def cmd_bag_recover(args) -> int:
    """Salvage the complete chunks of a bag whose recorder died."""
    from ..bag.recover import recover
    counts = recover(args.src, args.dst)
    print(f'recovered {sum(counts.values())} messages into {args.dst}: ' + ', '.join(
        f'{t} {n}' for t, n in sorted(counts.items())))
    return 0


def _case_names() -> str:
    """Return the measurement cases --case takes, for its help."""
    from ..core.scenario import ENCODER_CASES
    return ' | '.join(ENCODER_CASES)


def _robot_options(parser, true_robot: bool = True) -> None:
    """Add ``--model FILE`` (and ``--true-robot FILE``): robot files in robot.yaml's layout."""
    parser.add_argument('--model', type=Path, default=None, metavar='FILE',
                        help="the model every model user reads (gains, correction, observer; "
                        "the plant too unless --true-robot): robot.yaml's layout, a key left "
                        "out is robot.yaml's")
    if true_robot:
        parser.add_argument('--true-robot', type=Path, default=None, metavar='FILE',
                            help="the true robot the plant alone integrates (and the process "
                            "sees): robot.yaml's layout, a key left out is the model's")


def build_parser() -> argparse.ArgumentParser:
    # the -p and --grid names, from the fields
    from .replay import accepted_names
    parser = argparse.ArgumentParser(prog='flexjoint', description=__doc__.splitlines()[1])
    sub = parser.add_subparsers(dest='command', required=True)
    p = sub.add_parser('paper-table', help='in-process run of a scenario and the paper table')
    p.add_argument('scenario', nargs='?', default=None, help='scenario YAML (default: paper)')
    p.add_argument('--json', action='store_true', help='print the table as JSON')
    p.add_argument('--duration', type=float, default=None, help='simulated seconds')
    p.add_argument('--plots', type=Path, default=None, help='directory for the PNG figures')
    p.add_argument('--correction', choices=CORRECTION_MODES, default=None,
                   help="tool-path correction of the closed loop (default: the scenario's, none)")
    p.add_argument('--case', choices=ENCODER_CASES, default=None,
                   help="measurements of the closed loop (default: the scenario's, "
                   "quantized_exact_speed); the other cases are observer passes")
    p.add_argument('-p', action='append', default=[], metavar='NAME:=VALUE',
                   help=f'one observer parameter: {accepted_names()}; repeatable')
    _robot_options(p)
    p.set_defaults(func=cmd_paper_table)

    p = sub.add_parser('run', help='run the node graph, record a bag, print the table')
    p.add_argument('scenario', nargs='?', default=None, help='scenario YAML (default: paper)')
    p.add_argument('--bag', type=Path, default=None,
                   help='bag directory to create (default bags/<scenario>_<time>)')
    p.add_argument('--duration', type=float, default=None, help='simulated seconds')
    p.add_argument('--single-process', action='store_true',
                   help='all nodes in one process on one executor')
    p.add_argument('--domain-id', type=int, default=None,
                   help='ROS_DOMAIN_ID (default: a free one, printed)')
    p.add_argument('--wait-subscribers', type=int, default=0, metavar='N',
                   help='hold step 0 until N external subscribers match /estimated_wrench')
    p.add_argument('--timeout', type=float, default=None, help='wall-clock limit, s')
    p.add_argument('--correction', choices=CORRECTION_MODES, default=None,
                   help='tool-path correction: none (the paper loop), estimated (from the '
                   'observer), truth (from the true force: a bound); default none')
    p.add_argument('--json', action='store_true', help='print the table as JSON')
    p.add_argument('-p', action='append', default=[], metavar='NAME:=VALUE',
                   help="one of the observer node's parameters: "
                   f'{accepted_names(model_errors=False)}; repeatable')
    p.add_argument('--no-report', action='store_true', help='write no figures')
    p.add_argument('--no-visualizer', action='store_true',
                   help='leave out the visualizer (its markers for Foxglove and RViz, '
                   'visualization/*, are then not in the bag)')
    p.add_argument('--foxglove', type=int, nargs='?', const=8765, default=None, metavar='PORT',
                   help='serve the run live to the Foxglove app over its WebSocket protocol '
                   '(default port 8765; on 127.0.0.1, on every interface with --discovery '
                   'subnet); open config/foxglove_layout.json there')
    p.add_argument('--discovery', choices=('localhost', 'subnet'), default='localhost',
                   help='localhost (default): loopback UDP, discovery on this machine only; '
                   'subnet: the graph stays on this machine (a private domain) and a '
                   'read-only gateway republishes /estimated_wrench (and --expose) on '
                   "the host's interfaces, on --domain-id, for a cell PC; with --nodes the "
                   'lockstep itself crosses the network (no shared memory either way)')
    p.add_argument('--expose', nargs='+', default=[], metavar='TOPIC',
                   help='with --discovery subnet: outputs the gateway republishes besides '
                   '/estimated_wrench: /observer/joint_states, /diagnostics, '
                   '/visualization/{markers,tool_pose,tool_error,q_error}')
    retunes = p.add_mutually_exclusive_group()
    retunes.add_argument('--no-retune', action='store_true',
                         help='refuse every runtime parameter change of the run (with that '
                         'reason); the default when --discovery is not localhost')
    retunes.add_argument('--allow-retune', action='store_true',
                         help='take runtime parameter changes on a run reachable from the '
                         'network (--discovery subnet)')
    p.add_argument('--peer', action='append', default=[], metavar='HOST',
                   help='static unicast discovery peer (ROS_STATIC_PEERS), with --discovery '
                   'subnet; repeatable')
    p.add_argument('--wait-timeout', type=float, default=None, metavar='S',
                   help='steady-clock wait for discovery and --wait-subscribers before the '
                   'run gives up (and writes no bag), s (default 30)')
    p.add_argument('--rate', type=float, default=None, metavar='R',
                   help='pace the run to R x real time (warns when the graph falls behind)')
    p.add_argument('--namespace', default='/', metavar='NS',
                   help='ROS namespace of every topic of the graph (e.g. /robot1), so that '
                   'robots in other namespaces can share the domain; the bag keeps the '
                   'namespaced names and every bag tool reads them (default /)')
    p.add_argument('--nodes', default=None, metavar='N1,N2,...',
                   help='start only these nodes here (the rest on another host, same fixed '
                   '--domain-id); the part without bag_recorder writes no bag')
    p.add_argument('--certs', type=Path, default=None, metavar='DIR/HOST',
                   help='with --nodes: the graph split over hosts on TLS-authenticated TCP '
                   'only, with the CA and certificate of DIR/HOST (flexjoint certs); '
                   'without it --nodes stays on this machine')
    _robot_options(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser('certs', help='a run CA and one certificate per host, for run --certs')
    p.add_argument('directory', type=Path, help='new directory: DIR/ca and DIR/<host>')
    p.add_argument('--hosts', nargs='+', required=True, metavar='NAME=ADDRESS',
                   help='the hosts of the split graph, each NAME=ADDRESS or an IPv4 ADDRESS')
    from .certs import DEFAULT_DAYS
    p.add_argument('--days', type=int, default=DEFAULT_DAYS,
                   help=f'validity of the CA and the certificates (default {DEFAULT_DAYS})')
    p.set_defaults(func=cmd_certs)

    p = sub.add_parser('replay', help='re-estimate a recorded bag with a new observer tuning')
    p.add_argument('bag', type=Path, help='recorded bag directory')
    p.add_argument('--params', type=Path, default=None,
                   help="ROS parameter file with the observer's new tuning")
    p.add_argument('-p', action='append', default=[], metavar='NAME:=VALUE',
                   help=f'one observer parameter: {accepted_names()} (as --model-error); '
                   'repeatable')
    p.add_argument('--model-error', action='append', default=[], metavar='GROUP=E',
                   help='the observer assumes the robot with this relative error of one '
                   'parameter group (stiffness, rotor_inertia, link_mass, joint_friction, '
                   'motor_friction), e.g. stiffness=-0.1 for -10 %%; repeatable')
    p.add_argument('--case', default=None, metavar='CASE',
                   help='re-derive the measurements of another case from the truth: '
                   + _case_names())
    p.add_argument('--out', type=Path, default=None, help='write a new bag with the estimates')
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    _robot_options(p, true_robot=False)
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser('sweep', help='metrics of a grid of observer tunings over a recorded bag')
    p.add_argument('bag', type=Path, help='recorded bag directory')
    p.add_argument('--grid', action='append', required=True,
                   metavar='NAME=START:STOP:COUNT|NAME=v1,v2,...',
                   help=f'one swept parameter ({accepted_names(model_errors=False)}): '
                   'COUNT log-spaced values '
                   'from START to STOP inclusive, or a list; repeatable (every combination); '
                   'model_error.GROUP=e1,e2,..: relative model errors, the groups one at a '
                   'time (the others nominal)')
    p.add_argument('--case', default=None, metavar='CASE',
                   help='re-derive the measurements of another case from the truth: '
                   + _case_names())
    p.add_argument('--out', type=Path, default=None,
                   help='directory for sweep.csv, sweep.json, sweep.png (default BAG/sweep)')
    _robot_options(p, true_robot=False)
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser('view', help='serve a running graph live to the Foxglove app '
                       '(its WebSocket protocol); a recorded bag opens in Foxglove directly')
    p.add_argument('--live', action='store_true', required=True,
                   help='attach to the graph running on this domain (set ROS_DOMAIN_ID and '
                   'the middleware as for a node started by hand)')
    p.add_argument('--port', type=int, default=8765, help='WebSocket port (default 8765)')
    p.add_argument('--all-interfaces', action='store_true',
                   help='listen on every interface, not only 127.0.0.1')
    p.add_argument('--namespace', default='/', metavar='NS', help="the graph's namespace")
    p.set_defaults(func=cmd_view)

    p = sub.add_parser('play', help='publish a bag to a live observer (lockstep or --rate)')
    p.add_argument('bag', type=Path, help='recorded bag directory')
    p.add_argument('--topics', nargs='+', default=None, metavar='T',
                   help='topics to publish (default: motor_encoder/joint_states '
                   "axis_controller/motor_torque, in the bag's namespace); clock always, "
                   'one per step')
    p.add_argument('--namespace', default=None, metavar='NS',
                   help="namespace of the observer played to (default: the bag's, from its "
                   'run_info; / for the root)')
    p.add_argument('--rate', type=float, default=None, metavar='R',
                   help='pace to R x real time instead of waiting for each estimate')
    p.add_argument('--domain-id', type=int, default=None,
                   help="ROS_DOMAIN_ID (default: the environment's)")
    p.add_argument('--timeout', type=float, default=10.0, metavar='S',
                   help='steady-clock wait for the observer and for each estimate, s')
    p.add_argument('--out', type=Path, default=None, metavar='NEW_BAG',
                   help='write a new bag with the live estimates (the played ones under '
                   '/recorded/), to compare with replay')
    p.set_defaults(func=cmd_play)

    p = sub.add_parser('report', help='figures and a summary of a recorded run')
    p.add_argument('bag', type=Path, help='recorded bag directory')
    p.add_argument('--out', type=Path, default=None, help='directory (default BAG/report)')
    p.add_argument('--json', action='store_true', help='print the figure list and table')
    p.set_defaults(func=cmd_report)

    p = sub.add_parser('identify', help='K, J_m, f_m, f_q per axis from an identification bag '
                       '(motor side only)')
    p.add_argument('bag', type=Path, help='bag of config/scenario_identify.yaml')
    p.add_argument('--out', type=Path, required=True, metavar='FILE',
                   help="robot file (robot.yaml's layout) for --model FILE")
    p.add_argument('--json', action='store_true', help='print the estimates as JSON')
    p.set_defaults(func=cmd_identify)

    p = sub.add_parser('bag', help='bag utilities')
    bag_sub = p.add_subparsers(dest='bag_command', required=True)
    q = bag_sub.add_parser('recover', help='salvage the complete chunks of a broken bag')
    q.add_argument('src', type=Path)
    q.add_argument('dst', type=Path)
    q.set_defaults(func=cmd_bag_recover)
    return parser


# Exit status when the reader of stdout went away (``flexjoint replay BAG --json | head -1``):
# 128 + SIGPIPE, what the shell reports for a C tool killed by the signal (docs/decisions.md).
EXIT_STDOUT_CLOSED = 141


def _stdout_closed() -> int:
    """Point stdout at /dev/null (so the exit flush cannot fail again) and return 141."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):   # no file descriptor behind stdout (a test's capture)
        pass
    return EXIT_STDOUT_CLOSED


def main(argv=None, own_process: bool = False) -> int:
    """
    Run ``flexjoint <argv>``; return its exit status.

    ``own_process``: the command is this process's only work (``console_main``), so
    ``flexjoint run`` may leave its participant to the process's end.
    """
    try:
        return _main(argv, own_process)
    except BrokenPipeError:
        # quietly, for every subcommand and for -h: the reader has all it wanted
        return _stdout_closed()


def console_main() -> None:
    """
    Run the `flexjoint` command of this process and end the process with its status.

    Through ros/process_end.py: a run's own participant is left to this end, which then
    does not tear it down (a teardown that can deadlock in Fast DDS, holding the GIL).
    """
    import traceback

    from ..ros.process_end import end_process, left
    try:
        status = main(own_process=True)
    except KeyboardInterrupt:
        # a Ctrl-C after the run (its own handlers are gone): the same end, not the exit's
        if not left():
            raise
        print('flexjoint: interrupted by SIGINT', file=sys.stderr)
        status = 130
    except SystemExit as leaving:
        if not left():
            raise
        if leaving.code is not None and not isinstance(leaving.code, int):
            print(leaving.code, file=sys.stderr)
        status = leaving.code if isinstance(leaving.code, int) else int(bool(leaving.code))
    except Exception:  # noqa: BLE001 - a defect: its trace, then the same end
        if not left():
            raise
        traceback.print_exc()
        status = 1
    end_process(status)


def _main(argv, own_process: bool = False) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit:
        sys.stdout.flush()          # -h: a closed pipe shows here, not in the exit flush
        raise
    args.own_process = own_process
    try:
        status = args.func(args)
        sys.stdout.flush()          # likewise for the command's output
        return status
    except BrokenPipeError:
        raise
    except (ValueError, FileNotFoundError, OSError) as error:
        print(f'flexjoint {args.command}: {error}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    console_main()
