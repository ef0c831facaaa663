"""
Parameter files: the ROS 2 layout and the install layout, turned into core objects.

Parameter files use the ROS 2 layout (``node: ros__parameters: ...``, with
``/**`` for every node). Nested keys become dotted names, as rclpy does, so the
in-process loop reads exactly the parameters the nodes are given. This sits above
the core (which knows neither node names nor where the package is installed) and
imports no rclpy: the in-process tools and the nodes' checks both use it.
"""

from dataclasses import fields
import difflib
from pathlib import Path
import re

import yaml

from .core.controller import ControllerParams
from .core.correction import CorrectionParams
from .core.damping import DampingParams
from .core.excitation import ExcitationParams
from .core.fsw import FswParams
from .core.milling import MillingParams, Workpiece
from .core.observer import ObserverParams
from .core.robot import RobotParams
from .core.scenario import GroupError, Scenario, scenario_from_parameters
from .core.trajectory import LinePath


def flatten(tree: dict, prefix: str = '') -> dict:
    """Nested dicts to dotted keys, the way rclpy reads a parameter file."""
    out = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            out.update(flatten(value, name + '.'))
        else:
            out[name] = value
    return out


def yaml_error_line(error: yaml.YAMLError) -> str:
    """One line for a YAML syntax error: where (line, column) and what, no excerpt."""
    mark = getattr(error, 'problem_mark', None)
    problem = getattr(error, 'problem', None)
    if mark is None or problem is None:
        return ' '.join(str(error).split())
    return f'invalid YAML at line {mark.line + 1}, column {mark.column + 1}: {problem}'


# libyaml's loader where PyYAML has it: a run's overrides file holds run_info twice as
# quoted strings (about 29 kB), which the pure-Python loader took 0.04 s to parse, and
# the runner's check and every node read it tens of times (a graph run's start, loaded:
# about 2 s of the preflight's 5 s); results are equal on every file of config/
_FAST_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


def read_parameter_file(path) -> dict:
    """
    Read one parameter file as a mapping; ValueError (one line, naming the file) if not.

    A YAML syntax error becomes a ValueError too, so every command reports it as
    bad input in one line instead of a traceback.
    """
    with open(path, encoding='utf-8') as stream:
        text = stream.read()
    try:
        document = yaml.load(text, Loader=_FAST_LOADER) or {}
    except yaml.YAMLError:
        # the pure-Python loader decides what is refused, and how the message reads
        try:
            document = yaml.safe_load(text) or {}
        except yaml.YAMLError as error:
            raise ValueError(f'{path}: {yaml_error_line(error)}') from None
    if not isinstance(document, dict):
        raise ValueError(f'{path}: expected a mapping of node names')
    return document


# The parameter groups that are fields of one core dataclass, in every node that declares
# them (``declare_dataclass``): a name under such a prefix that is no field is a typo.
GROUPS = {'robot': RobotParams, 'controller': ControllerParams, 'observer': ObserverParams,
          'correction': CorrectionParams, 'damping': DampingParams,
          'path': LinePath, 'workpiece': Workpiece, 'milling': MillingParams,
          'fsw': FswParams, 'excitation': ExcitationParams}


def check_group_names(values: dict, path) -> None:
    """Raise ValueError naming the first dotted name of a dataclass group that is no field."""
    for name in values:
        prefix, dot, rest = name.partition('.')
        if not dot or prefix not in GROUPS:
            continue
        known = [f.name for f in fields(GROUPS[prefix])]
        if rest not in known:
            close = difflib.get_close_matches(rest, known, n=1)
            hint = f"did you mean '{prefix}.{close[0]}'?" if close else \
                f'known: {", ".join(sorted(known))}'
            raise ValueError(f'{path}: unknown parameter {name!r} ({hint})')


def node_section(node_name: str) -> str:
    """
    Return the parameter-file section of a node in any namespace: ``/**/node_name``.

    rcl matches a section against the node's full name: a bare ``observer:`` reaches
    ``/observer`` only, not ``/robot1/observer``.
    """
    return '/**/' + node_name


def load_parameter_files(paths, node_name: str) -> dict:
    """
    Merge ROS 2 parameter files in order for ``node_name``: later files win.

    Sections ``/**``, ``/**/node_name`` (the node in any namespace, the layout of the
    config files) and ``node_name`` (with or without a leading slash) apply.
    Raises ValueError naming a file that is not YAML or not in the ``ros__parameters``
    layout, or that names a field its dataclass group lacks (``milling.tooth``).
    """
    merged = {}
    for path in paths:
        merged.update(file_values(path, node_name))
    return merged


def file_values(path, node_name: str) -> dict:
    """Return the dotted names one parameter file gives ``node_name`` (load_parameter_files)."""
    values = {}
    for section, body in read_parameter_file(path).items():
        if section not in ('/**', node_section(node_name), node_name, '/' + node_name):
            continue
        if not isinstance(body, dict) or 'ros__parameters' not in body:
            raise ValueError(f'{path}: section {section!r} has no ros__parameters')
        flat = flatten(body['ros__parameters'] or {})
        check_group_names(flat, path)
        values.update(flat)
    return values


def config_dir() -> Path:
    """Return the config directory: the source tree's if run from it, else the installed one."""
    here = Path(__file__).resolve()
    source = here.parents[1] / 'config'
    if source.is_dir():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory('flexjoint_ros')) / 'config'
    except Exception:  # noqa: BLE001 - any failure means: not installed with an index
        pass
    import sys
    return Path(sys.prefix) / 'share' / 'flexjoint_ros' / 'config'


# the visualizer last: it only subscribes, and `flexjoint run --no-visualizer` leaves it out
NODE_NAMES = ('plant_simulator', 'encoder_quantizer', 'axis_controller', 'process_force',
              'observer', 'bag_recorder', 'visualizer')
VISUALIZER = 'visualizer'


def parameter_files(node_name: str, scenario_file=None, extra=(), robots=(None, None)) -> list:
    """
    List the files a node is given, in order: robot.yaml, robots, scenario, own file, extras.

    ``robots`` (model file, true-robot file), either None: the model file goes to every
    node, the true robot's to the world's nodes only (robot_file.py).
    """
    cfg = config_dir()
    scenario_file = Path(scenario_file) if scenario_file else cfg / 'scenario_paper.yaml'
    if not scenario_file.is_file():
        # named as the scenario: a stray word (``--namespace robot 1``) lands here
        raise ValueError(f'scenario {str(scenario_file)!r}: no such file')
    files = [cfg / 'robot.yaml'] + robot_files(node_name, robots) + [scenario_file]
    own = cfg / f'{node_name}.yaml'
    if own.exists():
        files.append(own)
    return files + [Path(p) for p in extra]


def robot_files(node_name: str, robots=(None, None)) -> list:
    """Return the robot files of a node: the model for all, the true robot for the world's."""
    from .robot_file import WORLD_NODES
    model, true_robot = robots or (None, None)
    files = [Path(model)] if model else []
    if true_robot and node_name in WORLD_NODES:
        files.append(Path(true_robot))
    return files


def node_parameters(scenario_file=None, extra=(), robots=(None, None)) -> dict:
    """{node: {dotted name: value}} as each node of the graph reads its files."""
    return {name: load_parameter_files(parameter_files(name, scenario_file, extra, robots),
                                       name)
            for name in NODE_NAMES}


def load_scenario(scenario_file=None, overrides: dict = None, extra=(),
                  robots=(None, None)) -> Scenario:
    """
    Build a :class:`Scenario` from config/robot.yaml, a scenario file and the node files.

    The same files, in the same order, parameterise the nodes of the graph. A value
    the core refuses raises ValueError in one line naming the parameter and the file
    that gave it: ``fsw.tilt_deg must be <= 5.0, got 9.0 (in config/scenario_fsw.yaml)``.
    ``robots``: (model file, true-robot file), see :func:`parameter_files`.
    """
    try:
        return scenario_from_parameters(node_parameters(scenario_file, extra, robots),
                                        overrides=overrides)
    except GroupError as error:
        source = _source_of(error, scenario_file, extra, robots)
        raise ValueError(f'{error} (in {source})') from None
    except ValueError as error:
        named = re.match(r'[A-Za-z_]\w*', str(error))
        if overrides and named and named.group(0) in overrides:
            raise                       # an override (--duration, --case), not a file's value
        raise ValueError(f'{error} (in {_scenario_path(scenario_file)})') from None


def _scenario_path(scenario_file) -> Path:
    return Path(scenario_file) if scenario_file else config_dir() / 'scenario_paper.yaml'


def _source_of(error: GroupError, scenario_file, extra, robots=(None, None)) -> Path:
    """Return the last file that sets the refused parameter for its node (else the scenario)."""
    source = None
    for path in parameter_files(error.node, scenario_file, extra, robots):
        values = file_values(path, error.node)
        if error.name in values or any(k.startswith(error.name + '.') for k in values):
            source = path
    return source or _scenario_path(scenario_file)
