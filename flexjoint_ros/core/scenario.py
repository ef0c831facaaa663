"""
Scenario: everything one closed-loop run needs, built from dotted parameter names.

The names are those the nodes declare (``robot.m1``, ``observer.gain``); where they
come from (parameter files, a bag's run_info) is the caller's business: the files
are read one layer up, in ``flexjoint_ros.param_files``.
"""

from dataclasses import dataclass, field, fields, replace
import re

from . import validation as check
from .bounds import check_integrable
from .controller import ControllerParams
from .correction import CorrectionParams
from .damping import DampingParams
from .excitation import ExcitationParams
from .fsw import check_holdable, FswModel, FswParams
from .milling import MillingParams, Workpiece
from .observer import ObserverParams
from .robot import RobotModel, RobotParams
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
    """
    Everything one closed-loop run needs, as core objects.

    ``robot`` is the model that the controller's gains and the correction use;
    ``observer_robot`` the observer's; ``plant_robot`` the true robot the plant
    integrates and the process sees (None: the model, ``robot``). A replace() of
    ``robot`` alone leaves an already set plant_robot as it was: the plant stays true.
    """

    name: str = 'paper_milling'
    robot: RobotParams = field(default_factory=RobotParams)
    plant_robot: RobotParams = None
    controller: ControllerParams = field(default_factory=ControllerParams)
    correction: CorrectionParams = field(default_factory=CorrectionParams)
    damping: DampingParams = field(default_factory=DampingParams)
    observer: ObserverParams = field(default_factory=ObserverParams)
    observer_robot: RobotParams = field(default_factory=RobotParams)
    path: LinePath = field(default_factory=LinePath)
    workpiece: Workpiece = field(default_factory=Workpiece)
    milling: MillingParams = field(default_factory=MillingParams)
    fsw: FswParams = field(default_factory=FswParams)
    excitation: ExcitationParams = field(default_factory=ExcitationParams)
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
    # the real actuator, each off by default: the paper's ideal one
    computation_delay_steps: int = check.param(
        0, 'control periods between the measurement and the torque it gives (0 | 1)',
        minimum=0, maximum=1)
    current_loop_bandwidth_rad_s: float = check.param(
        0.0, 'first-order current loop of the amplifier; 0: ideal (the torque as commanded)',
        'rad/s', minimum=0.0)

    def __post_init__(self):
        if self.plant_robot is None:
            object.__setattr__(self, 'plant_robot', self.robot)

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
        for part in (self.robot, self.plant_robot, self.controller, self.correction,
                     self.damping, self.observer, self.observer_robot,
                     self.path, self.workpiece, self.milling, self.fsw, self.excitation):
            part.validate()
        self.loop_correction.validate()     # a combination that cannot help is refused here
        if self.excitation.enabled:
            # the identification run: the arm free of any process, the paper loop alone
            if self.process_model != 'none':
                raise ValueError('excitation.enabled needs process_model none, got '
                                 f'{self.process_model!r}')
            if self.correction.mode != 'none':
                raise ValueError('excitation.enabled needs correction.mode none, got '
                                 f'{self.correction.mode!r}')
        if self.process_model == 'fsw':
            # a weld the robot cannot hold is refused here, naming the motor limit
            check_holdable(FswModel(self.fsw, self.path), self.plant_robot)
        # an estimator RK4 cannot integrate at the control period is refused here, with
        # the limit of its discretisation (core/bounds.py)
        try:
            check_integrable(self.observer, RobotModel(self.observer_robot),
                             self.control_period_s)
        except ValueError as error:
            raise ValueError(f'observer: {error}') from None
        return self

    @property
    def loop_correction(self) -> CorrectionParams:
        """
        The correction as the loop runs it: with this scenario's estimator and speed source.

        The axis controller cannot see the observer's or the encoder's parameters; the
        commands pass them (``correction.estimator``, ``correction.speed_source``), and the
        in-process loop takes them from here. ValueError if the combination is refused.
        """
        return replace(self.correction, estimator=self.observer.method,
                       speed_source=ENCODER_CASES[self.encoder_case][1]).validate()

    @property
    def run_duration_s(self) -> float:
        """Simulated time of the run: ``duration_s`` if set, else the whole path (or poses)."""
        if self.duration_s > 0.0:
            return self.duration_s
        return self.excitation.duration_s if self.excitation.enabled else self.path.duration_s


def scenario_from_parameters(params: dict, name: str = None, overrides: dict = None) -> Scenario:
    """Build a :class:`Scenario` from per-node parameter dicts (files, or a bag's run_info)."""
    plant = params['plant_simulator']
    observer = params['observer']
    controller = params['axis_controller']
    force = params['process_force']
    encoder = params['encoder_quantizer']
    values = dict(
        name=str(name or plant.get('scenario.name', 'scenario')),
        # each node's robot.* is the robot it assumes: the controller's is the model,
        # the plant's the true robot (the same unless a true robot is given)
        robot=build_group('axis_controller', controller, 'robot', RobotParams),
        plant_robot=build_group('plant_simulator', plant, 'robot', RobotParams),
        controller=build_group('axis_controller', controller, 'controller', ControllerParams),
        correction=build_group('axis_controller', controller, 'correction', CorrectionParams),
        damping=build_group('axis_controller', controller, 'damping', DampingParams),
        observer=build_group('observer', observer, 'observer', ObserverParams),
        observer_robot=build_group('observer', observer, 'robot', RobotParams),
        path=build_group('axis_controller', controller, 'path', LinePath),
        workpiece=build_group('process_force', force, 'workpiece', Workpiece),
        milling=build_group('process_force', force, 'milling', MillingParams),
        fsw=build_group('process_force', force, 'fsw', FswParams),
        excitation=build_group('axis_controller', controller, 'excitation', ExcitationParams),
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
