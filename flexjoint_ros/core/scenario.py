"""
Scenario and parameter files: the one place that turns YAML into core objects.

Parameter files use the ROS 2 layout (``node: ros__parameters: ...``, with
``/**`` for every node). Nested keys become dotted names, as rclpy does, so the
in-process loop reads exactly the parameters the nodes are given.
"""

from dataclasses import dataclass, field, fields
import difflib
from pathlib import Path
import re

import yaml

from . import validation as check
from .controller import ControllerParams
from .correction import CorrectionParams
from .damping import DampingParams
from .fsw import check_holdable, FswModel, FswParams
from .milling import MillingParams, Workpiece
from .observer import ObserverParams
from .robot import RobotParams
from .trajectory import LinePath

PROCESS_MODELS = ('milling', 'none', 'fsw')
ENCODER_CASES = {
    # case name: (quantize_position, speed_source)
    'exact': (False, 'exact'),
    'quantized_exact_speed': (True, 'exact'),
    'quantized_fd_speed': (True, 'finite_difference'),
}


def encoder_case_name(quantize_position: bool, speed_source: str) -> str:
    """Name of the measurement case of an encoder setting (the paper table's CASE)."""
    for name, setting in ENCODER_CASES.items():
        if setting == (quantize_position, speed_source):
            return name
    raise ValueError(
        f'no measurement case has quantize_position={quantize_position!r} and '
        f'speed_source={speed_source!r}')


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


def read_parameter_file(path) -> dict:
    """
    Read one parameter file as a mapping; ValueError (one line, naming the file) if not.

    A YAML syntax error becomes a ValueError too, so every command reports it as
    bad input in one line instead of a traceback.
    """
    try:
        with open(path, encoding='utf-8') as stream:
            document = yaml.safe_load(stream) or {}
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
          'fsw': FswParams}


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


class GroupError(ValueError):
    """
    A parameter group that its dataclass refuses; the message names ``group.field``.

    ``node`` and ``name`` (the dotted parameter, or the group alone if no field is
    named) let a loader say which file gave the value (:func:`load_scenario`).
    """

    def __init__(self, node: str, prefix: str, cls, error: Exception):
        text = str(error)
        first = re.match(r'[A-Za-z_]\w*', text)
        if first and first.group(0) in {f.name for f in fields(cls)}:
            self.name, message = f'{prefix}.{first.group(0)}', f'{prefix}.{text}'
        else:
            self.name, message = prefix, f'{prefix}: {text}'
        self.node = node
        super().__init__(message)


def build_group(node: str, params: dict, prefix: str, cls):
    """Build the dataclass ``cls`` from the ``prefix.*`` names of a node; GroupError if refused."""
    try:
        return cls.from_dict(section(params, prefix))
    except (ValueError, TypeError) as error:
        raise GroupError(node, prefix, cls, error) from None


def section(params: dict, prefix: str) -> dict:
    """Sub-dict of the dotted names under ``prefix.`` with the prefix removed."""
    start = prefix + '.'
    return {k[len(start):]: v for k, v in params.items() if k.startswith(start)}


@dataclass(frozen=True)
class Scenario:
    """Everything one closed-loop run needs, as core objects."""

    name: str = 'paper_milling'
    robot: RobotParams = field(default_factory=RobotParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    correction: CorrectionParams = field(default_factory=CorrectionParams)
    damping: DampingParams = field(default_factory=DampingParams)
    observer: ObserverParams = field(default_factory=ObserverParams)
    observer_robot: RobotParams = field(default_factory=RobotParams)
    path: LinePath = field(default_factory=LinePath)
    workpiece: Workpiece = field(default_factory=Workpiece)
    milling: MillingParams = field(default_factory=MillingParams)
    fsw: FswParams = field(default_factory=FswParams)
    process_model: str = check.param('milling', f'process: {" | ".join(PROCESS_MODELS)}')
    encoder_case: str = check.param('quantized_exact_speed',
                                    f'encoder case: {" | ".join(ENCODER_CASES)}')
    counts_per_rev: int = check.param(
        4096, 'encoder counts per rotor revolution: quantum 2 pi / counts', minimum=1)
    # at least 1 ns: every stamp is a whole number of ns (timebase.period_ns)
    control_period_s: float = check.param(
        1e-4, 'control period: every stamp is a multiple of it, a whole number of ns', 's',
        minimum=1e-9)
    plant_substeps: int = check.param(1, 'RK4 steps of the plant per control period',
                                      minimum=1)
    duration_s: float = check.param(0.0, 'simulated time; 0: the whole path', 's',
                                    minimum=0.0)
    # the real actuator (issue 20), each off by default: the paper's ideal one
    computation_delay_steps: int = check.param(
        0, 'control periods between the measurement and the torque it gives (0 | 1)',
        minimum=0, maximum=1)
    current_loop_bandwidth_rad_s: float = check.param(
        0.0, 'first-order current loop of the amplifier; 0: ideal (the torque as commanded)',
        'rad/s', minimum=0.0)

    def validate(self) -> 'Scenario':
        check.choice('process_model', self.process_model, PROCESS_MODELS)
        check.choice('encoder_case', self.encoder_case, tuple(ENCODER_CASES))
        check.scalar('control_period_s', self.control_period_s, minimum=1e-9)
        check.scalar('duration_s', self.duration_s, nonnegative=True)
        check.scalar('current_loop_bandwidth_rad_s', self.current_loop_bandwidth_rad_s,
                     nonnegative=True)
        if self.computation_delay_steps not in (0, 1) or isinstance(
                self.computation_delay_steps, bool):
            raise ValueError('computation_delay_steps must be 0 or 1, got '
                             f'{self.computation_delay_steps!r}')
        for name in ('counts_per_rev', 'plant_substeps'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f'{name} must be a positive integer, got {value!r}')
        for part in (self.robot, self.controller, self.correction, self.damping,
                     self.observer,
                     self.observer_robot,
                     self.path, self.workpiece, self.milling, self.fsw):
            part.validate()
        if self.process_model == 'fsw':
            # a weld the robot cannot hold is refused here, naming the motor limit
            check_holdable(FswModel(self.fsw, self.path), self.robot)
        return self

    @property
    def run_duration_s(self) -> float:
        """Simulated time of the run: ``duration_s`` if set, else the whole path."""
        return self.duration_s if self.duration_s > 0.0 else self.path.duration_s


def config_dir() -> Path:
    """Return the config directory: the source tree's if run from it, else the installed one."""
    here = Path(__file__).resolve()
    source = here.parents[2] / 'config'
    if source.is_dir():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory('flexjoint_ros')) / 'config'
    except Exception:  # noqa: BLE001 - any failure means: not installed with an index
        pass
    import sys
    return Path(sys.prefix) / 'share' / 'flexjoint_ros' / 'config'


NODE_NAMES = ('plant_simulator', 'encoder_quantizer', 'axis_controller', 'process_force',
              'observer', 'bag_recorder')


def parameter_files(node_name: str, scenario_file=None, extra=()) -> list:
    """List the files a node is given, in order: robot.yaml, scenario, own file, extras."""
    cfg = config_dir()
    scenario_file = Path(scenario_file) if scenario_file else cfg / 'scenario_paper.yaml'
    if not scenario_file.is_file():
        # named as the scenario: a stray word (``--namespace robot 1``) lands here
        raise ValueError(f'scenario {str(scenario_file)!r}: no such file')
    files = [cfg / 'robot.yaml', scenario_file]
    own = cfg / f'{node_name}.yaml'
    if own.exists():
        files.append(own)
    return files + [Path(p) for p in extra]


def node_parameters(scenario_file=None, extra=()) -> dict:
    """{node: {dotted name: value}} as each node of the graph reads its files."""
    return {name: load_parameter_files(parameter_files(name, scenario_file, extra), name)
            for name in NODE_NAMES}


def scenario_from_parameters(params: dict, name: str = None, overrides: dict = None) -> Scenario:
    """Build a :class:`Scenario` from per-node parameter dicts (files, or a bag's run_info)."""
    plant = params['plant_simulator']
    observer = params['observer']
    controller = params['axis_controller']
    force = params['process_force']
    encoder = params['encoder_quantizer']
    values = dict(
        name=str(name or plant.get('scenario.name', 'scenario')),
        robot=build_group('plant_simulator', plant, 'robot', RobotParams),
        controller=build_group('axis_controller', controller, 'controller', ControllerParams),
        correction=build_group('axis_controller', controller, 'correction', CorrectionParams),
        damping=build_group('axis_controller', controller, 'damping', DampingParams),
        observer=build_group('observer', observer, 'observer', ObserverParams),
        observer_robot=build_group('observer', observer, 'robot', RobotParams),
        path=build_group('axis_controller', controller, 'path', LinePath),
        workpiece=build_group('process_force', force, 'workpiece', Workpiece),
        milling=build_group('process_force', force, 'milling', MillingParams),
        fsw=build_group('process_force', force, 'fsw', FswParams),
        process_model=str(force.get('process_model', 'milling')),
        encoder_case=encoder_case_name(bool(encoder.get('quantize_position', True)),
                                       str(encoder.get('speed_source', 'exact'))),
        counts_per_rev=int(encoder.get('counts_per_rev', 4096)),
        control_period_s=float(plant.get('control_period_s', 1e-4)),
        plant_substeps=int(plant.get('plant_substeps', 1)),
        duration_s=float(plant.get('scenario.duration_s', 0.0)),
        computation_delay_steps=int(controller.get('computation_delay_steps', 0)),
        current_loop_bandwidth_rad_s=float(plant.get('current_loop_bandwidth_rad_s', 0.0)),
    )
    if overrides:
        values.update(overrides)
    return Scenario(**values).validate()


def load_scenario(scenario_file=None, overrides: dict = None, extra=()) -> Scenario:
    """
    Build a :class:`Scenario` from config/robot.yaml, a scenario file and the node files.

    The same files, in the same order, parameterise the nodes of the graph. A value
    the core refuses raises ValueError in one line naming the parameter and the file
    that gave it: ``fsw.tilt_deg must be <= 5.0, got 9.0 (in config/scenario_fsw.yaml)``.
    """
    try:
        return scenario_from_parameters(node_parameters(scenario_file, extra),
                                        overrides=overrides)
    except GroupError as error:
        raise ValueError(f'{error} (in {_source_of(error, scenario_file, extra)})') from None
    except ValueError as error:
        named = re.match(r'[A-Za-z_]\w*', str(error))
        if overrides and named and named.group(0) in overrides:
            raise                       # an override (--duration, --case), not a file's value
        raise ValueError(f'{error} (in {_scenario_path(scenario_file)})') from None


def _scenario_path(scenario_file) -> Path:
    return Path(scenario_file) if scenario_file else config_dir() / 'scenario_paper.yaml'


def _source_of(error: GroupError, scenario_file, extra) -> Path:
    """Return the last file that sets the refused parameter for its node (else the scenario)."""
    source = None
    for path in parameter_files(error.node, scenario_file, extra):
        values = file_values(path, error.node)
        if error.name in values or any(k.startswith(error.name + '.') for k in values):
            source = path
    return source or _scenario_path(scenario_file)
