"""
Robot files: a model (``--model FILE``) or a true robot (``--true-robot FILE``).

Beside param_files (the file layout and node names, no rclpy), not in the core.

A robot file has the layout and keys of config/robot.yaml (``/**: ros__parameters:
robot: ...``); a key it leaves out keeps the value of the robot it is laid over
(robot.yaml for a model, the model for a true robot). For the nodes it is one more
parameter file after robot.yaml: every node gets the model, the plant and the
process (the world: :data:`WORLD_NODES`) get the true robot after it.
"""

from .core.robot import RobotParams
from .core.scenario import build_group, GroupError
from .param_files import flatten, read_parameter_file

# The nodes that stand for the world, not for the controller: the plant integrates the
# true robot and the process acts on the true tool; every other node keeps the model.
WORLD_NODES = ('plant_simulator', 'process_force')
# robot.yaml's keys beside robot.*: accepted in a robot file only with robot.yaml's value,
# so that a copy of robot.yaml is a robot file but the graph's period stays one
SHARED_KEYS = ('joint_names', 'control_period_s')


def robot_file_values(path, shared: dict = None) -> dict:
    """
    Return the ``robot.*`` dotted names of a robot file; ValueError (one line) if refused.

    ``shared`` ({key: value}) holds robot.yaml's values of :data:`SHARED_KEYS`: a
    file may repeat them, not change them. Every other key is refused, naming it
    and the file.
    """
    values = {}
    for section, body in read_parameter_file(path).items():
        if section != '/**':
            raise ValueError(f'{path}: section {section!r}: a robot file has the layout of '
                             "robot.yaml, one '/**' section")
        if not isinstance(body, dict) or not isinstance(body.get('ros__parameters'), dict):
            raise ValueError(f'{path}: section {section!r} has no ros__parameters')
        values.update(flatten(body['ros__parameters']))
    known = RobotParams.__dataclass_fields__
    for name, value in values.items():
        prefix, _, rest = name.partition('.')
        if prefix == 'robot' and rest in known:
            continue
        if name in SHARED_KEYS and shared is not None and value == shared.get(name):
            continue
        if name in SHARED_KEYS:
            raise ValueError(f"{path}: {name} {value!r} differs from robot.yaml's: a robot "
                             'file changes robot.* only')
        raise ValueError(f'{path}: unknown key {name!r} (a robot file holds robot.<field>: '
                         f'{", ".join(sorted(known))})')
    return {k: v for k, v in values.items() if k.startswith('robot.')}


def robot_file_text(robot: RobotParams, names=None, comment: str = '') -> str:
    """
    Return a robot file (robot.yaml's layout) holding the fields ``names`` of ``robot``.

    ``names`` None: every field that has a value. A field left out keeps the value
    below it where the file is read (:func:`robot_over`); ``comment`` (lines) heads the
    file. Read back with :func:`robot_over` it gives ``robot``.
    """
    import yaml
    values = robot.to_dict()
    names = list(names) if names is not None else [k for k, v in values.items()
                                                   if v is not None]
    unknown = [n for n in names if n not in values]
    if unknown:
        raise ValueError(f'names: {unknown[0]!r} is no robot field')
    body = yaml.safe_dump({'/**': {'ros__parameters': {'robot': {n: values[n] for n in names}}}},
                          sort_keys=False)
    head = ''.join(f'# {line}\n' for line in comment.splitlines())
    return head + body


def robot_over(base: RobotParams, path, shared: dict = None) -> RobotParams:
    """
    Return ``base`` with a robot file's values laid over it, validated.

    A value RobotParams refuses raises ValueError in one line naming the key and the
    file: ``robot.joint_stiffness_nm_per_rad must be ... (in truth.yaml)``.
    """
    values = {f'robot.{k}': v for k, v in base.to_dict().items()}
    values.update(robot_file_values(path, shared))
    try:
        return build_group('robot file', values, 'robot', RobotParams)
    except GroupError as error:
        raise ValueError(f'{error} (in {path})') from None


def differences(model: RobotParams, plant: RobotParams) -> dict:
    """Return {field: (model value, plant value)} of the fields where the two differ."""
    a, b = model.to_dict(), plant.to_dict()
    return {name: (a[name], b[name]) for name in a if a[name] != b[name]}


def describe_differences(diff: dict) -> str:
    """Return 'plant differs from the model: key: model -> plant; ...' of :func:`differences`."""
    if not diff:
        return ''
    return 'plant differs from the model: ' + '; '.join(
        f'{name}: {_text(m)} -> {_text(p)}' for name, (m, p) in diff.items())


def _text(value) -> str:
    if isinstance(value, list):
        return '[' + ', '.join(f'{v:.4g}' for v in value) + ']'
    return f'{value:.4g}' if isinstance(value, float) else str(value)


def check_robot_files(model=None, true_robot=None) -> tuple:
    """
    Return (model, plant) RobotParams of ``--model`` and ``--true-robot`` files, checked.

    The model is robot.yaml with the model file laid over it, the plant the model with
    the true robot's file over it (either file None: nothing laid). ValueError in one
    line naming the key and the file if one is refused.
    """
    from .param_files import config_dir, load_parameter_files
    base_file = config_dir() / 'robot.yaml'
    values = load_parameter_files([base_file], 'robot file')
    shared = {k: values[k] for k in SHARED_KEYS if k in values}
    robot = build_group('robot.yaml', values, 'robot', RobotParams)
    if model:
        robot = robot_over(robot, model, shared)
    plant = robot_over(robot, true_robot, shared) if true_robot else robot
    return robot, plant
