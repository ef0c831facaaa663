"""
Checks of a node's parameter sources: the ``--params-file`` arguments and ``-p`` overrides.

rcl reads the files itself, at ``rclpy.init``; a file it cannot open or parse
ends there in a traceback. :func:`init_process` reads them first and stops the
process with one fatal line naming the file (exit status 2, as for any bad
parameter). rclpy ignores a given name that no one declares, so a typo would
leave the default in force: :func:`refuse_unknown_parameters`, called once a
node is built, refuses the names that are the node's own but undeclared.
"""

import difflib
import re
import sys

import rclpy
import rclpy.logging

from ..param_files import flatten, read_parameter_file
from .parameters import ParameterError

# ROS arguments that take a value (rcl's arguments.c); the others are flags.
_WITH_VALUE = {'-r', '--remap', '-p', '--param', '--params-file', '-e', '--enclave',
               '--log-level', '--log-file-name', '--log-config-file'}


def ros_arguments(args) -> list:
    """Return the ``(flag, value)`` pairs of the ``--ros-args`` parts of ``args``, in order."""
    out = []
    inside = False
    items = list(args or ())
    i = 0
    while i < len(items):
        item = items[i]
        if item == '--ros-args':
            inside = True
        elif item == '--':
            inside = False
        elif inside and item in _WITH_VALUE:
            out.append((item, items[i + 1] if i + 1 < len(items) else None))
            i += 1
        i += 1
    return out


def params_files(args) -> list:
    """Return the ``--params-file`` paths of ``args``, in order."""
    return [value for flag, value in ros_arguments(args) if flag == '--params-file']


def params_file_error(args):
    """Return one line saying why rcl could not read a ``--params-file`` of ``args``, or None."""
    for path in params_files(args):
        if path is None:
            return '--params-file: expected a file name'
        try:
            document = read_parameter_file(path)
        except OSError as error:
            return f'--params-file {path}: {error.strerror or error}'
        except ValueError as error:
            return f'--params-file {error}'
        for section, body in document.items():
            if not isinstance(body, dict) or 'ros__parameters' not in body:
                return f'--params-file {path}: section {section!r} has no ros__parameters'
    return None


def _rcl_error_line(error: Exception) -> str:
    """Return rcl's init error without its source locations (``, at /project/src/...``)."""
    return re.sub(r', at [^,]*:\d+', '', ' '.join(str(error).split()))


def init_process(node_name: str, args=None, **init_kwargs) -> bool:
    """
    ``rclpy.init`` for a node process; False after a fatal line if its arguments are bad.

    The parameter files are read here first, so that a missing or broken one is
    reported in one line naming it instead of rcl's traceback.
    """
    logger = rclpy.logging.get_logger(node_name)
    error = params_file_error(sys.argv if args is None else args)
    if error is None:
        # rcl logs its own line before it raises: the fatal line below says it all
        rclpy.logging.set_logger_level('rcl', rclpy.logging.LoggingSeverity.FATAL)
        try:
            rclpy.init(args=args, **init_kwargs)
            return True
        except RuntimeError as rcl_error:   # rclpy's RCLError: what rcl refused beyond ours
            error = _rcl_error_line(rcl_error)
        finally:
            rclpy.logging.set_logger_level('rcl', rclpy.logging.LoggingSeverity.UNSET)
    logger.fatal(error)
    return False


# -- unknown names ---------------------------------------------------------------------------

def _matches(pattern: list, tokens: list) -> bool:
    """Match a node name's tokens against a section's (rcl wildcards: ``*``, ``**``)."""
    if not pattern:
        return not tokens
    if pattern[0] == '**':
        return any(_matches(pattern[1:], tokens[i:]) for i in range(len(tokens) + 1))
    return bool(tokens) and pattern[0] in ('*', tokens[0]) and _matches(pattern[1:], tokens[1:])


def section_scope(section: str, node_name: str, fqn: str):
    """
    Tell how a parameter-file section (or ``-p`` node prefix) addresses a node.

    'node': by name (``observer``, ``/observer``, ``/**/observer``); 'shared': by
    wildcards only (``/**``); None: the section is for other nodes.
    """
    tokens = fqn.strip('/').split('/')
    pattern = section.strip('/').split('/')
    if '*' not in section:
        # rcl matches the full name: a bare 'observer' reaches /observer only
        return 'node' if section.strip('/') == fqn.strip('/') else None
    if not _matches(pattern, tokens):
        return None
    return 'node' if pattern[-1] == node_name else 'shared'


def parameter_sources(node, args) -> list:
    """
    Return ``(name, source, scope)`` for every parameter that ``args`` gives ``node``.

    ``source`` is the parameter file, or ``-p NAME:=VALUE`` for an override on the
    command line; ``scope`` as for :func:`section_scope`.
    """
    name, fqn = node.get_name(), node.get_fully_qualified_name()
    out = []
    for flag, value in ros_arguments(args):
        if flag == '--params-file' and value is not None:
            for section, body in read_parameter_file(value).items():
                scope = section_scope(str(section), name, fqn)
                if scope is not None and isinstance(body, dict):
                    out += [(n, value, scope) for n in
                            flatten(body.get('ros__parameters') or {})]
        elif flag in ('-p', '--param') and value is not None:
            target, _, assignment = value.partition(':=')[0].rpartition(':')
            scope = section_scope(target, name, fqn) if target else 'shared'
            if scope is not None:
                out.append((assignment, f'-p {value}', scope))
    return out


def unreached_sections(node, args) -> list:
    """
    Return ``(section, source)`` of each section or ``-p`` prefix that misses this node.

    That is the bare name of a node in a namespace (``observer`` for
    ``/robot1/observer``), which rcl matches to ``/observer`` only and so ignores here.
    """
    name, fqn = node.get_name(), node.get_fully_qualified_name()
    if fqn == '/' + name:
        return []
    out = []
    for flag, value in ros_arguments(args):
        if flag == '--params-file' and value is not None:
            out += [(str(section), value) for section in read_parameter_file(value)
                    if str(section).strip('/') == name]
        elif flag in ('-p', '--param') and value is not None:
            target = value.partition(':=')[0].rpartition(':')[0]
            if target.strip('/') == name:
                out.append((target, f'-p {value}'))
    return out


def describe_unreached(node, unreached: list) -> str:
    """One line naming the first section that misses the namespaced node, and the fix."""
    section, source = unreached[0]
    name, fqn = node.get_name(), node.get_fully_qualified_name()
    # not a plain -p: the node's own file section (config/<node>.yaml) would win over it
    fix = (f"name the section '/**/{name}' (this node in any namespace) or '{fqn}'"
           if not source.startswith('-p ') else
           f"put it in a --params-file section '/**/{name}' instead")
    return (f'{source}: {section!r} addresses /{name}, not this node {fqn}, so rcl ignores '
            f'it: {fix}')


def shadowed_overrides(node, args) -> list:
    """
    Return ``(source, name, file)`` of each plain ``-p NAME:=VALUE`` that cannot apply.

    A plain ``-p`` belongs to ``/**``, and rcl applies a section addressed to the node
    by name (``/**/observer`` of config/observer.yaml) over it, whatever their order:
    ``-p observer.a:=1500`` beside config/observer.yaml left a = 2000, silently.
    """
    sources = parameter_sources(node, args)
    own = {}
    for name, source, scope in sources:
        if scope == 'node' and not source.startswith('-p '):
            own.setdefault(name, source)
    return [(source, name, own[name]) for name, source, scope in sources
            if scope == 'shared' and source.startswith('-p ') and name in own]


def describe_shadowed(node, shadowed: list) -> str:
    """One line naming the first shadowed ``-p``, the file section that wins, and the fix."""
    source, name, path = shadowed[0]
    node_name = node.get_name()
    return (f"{source}: does not apply: {path} sets {name!r} in this node's own section, "
            f"which rcl applies over a plain -p; put it in a --params-file section "
            f"'/**/{node_name}' given after {path}")


def unknown_parameters(node, args) -> list:
    """
    Return ``(name, source)`` of the given parameters that are the node's own but undeclared.

    A name is the node's own if it is given in a section addressed to the node
    by name, or if its first component is the first component of a name the
    node declares (``observer.aa`` for the observer): the shared files
    (robot.yaml, the scenario, under ``/**``) carry names of other nodes too.
    """
    declared = set(node.get_parameters_by_prefix(''))
    prefixes = {n.split('.', 1)[0] for n in declared}
    unknown = {}
    for name, source, scope in parameter_sources(node, args):
        if name in declared:
            continue
        if scope == 'node' or name.split('.', 1)[0] in prefixes:
            unknown.setdefault(name, source)
    return list(unknown.items())


def describe_unknown(node_name: str, declared, unknown: list) -> str:
    """One line naming each unknown parameter, its file and the closest declared name."""
    parts = []
    for name, source in unknown:
        close = difflib.get_close_matches(name, sorted(declared), n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ''
        parts.append(f'{name!r} (in {source}{hint})')
    return f'unknown parameter{"s" if len(parts) > 1 else ""} of {node_name}: ' + \
        ', '.join(parts)


def refuse_unknown_parameters(node, args) -> None:
    """
    Raise ParameterError if ``args`` give ``node`` a parameter it does not declare.

    Called once the node is built (every name declared); the error names each
    parameter and the file (or ``-p``) that gives it.  A section that names the node but does not
    reach it in its namespace is refused first: its values would silently not apply.
    """
    args = sys.argv if args is None else args
    unreached = unreached_sections(node, args)
    if unreached:
        raise ParameterError(describe_unreached(node, unreached))
    shadowed = shadowed_overrides(node, args)
    if shadowed:
        raise ParameterError(describe_shadowed(node, shadowed))
    unknown = unknown_parameters(node, args)
    if unknown:
        raise ParameterError(describe_unknown(
            node.get_name(), node.get_parameters_by_prefix(''), unknown))


def arguments_of(node_kwargs: dict) -> list:
    """Return the ROS arguments a node built with ``node_kwargs`` reads (global, then own)."""
    args = list(node_kwargs.get('cli_args') or ())
    if node_kwargs.get('use_global_arguments', True):
        args = list(sys.argv) + args
    return args
