"""
Checks of a node's parameter sources: the ``--params-file`` arguments and ``-p`` overrides.

rcl reads the files itself, at ``rclpy.init``; a file it cannot open or parse
ends there in a traceback. :func:`init_process` reads them first and stops the
process with one fatal line naming the file (exit status 2, as for any bad
parameter).
"""

import re
import sys

import rclpy
import rclpy.logging

from ..core.scenario import read_parameter_file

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
