"""
Runtime parameter changes of a run: refused for the whole run, or each one recorded.

One rule, :func:`refusal`, says whether a run takes retunes (``flexjoint run
--no-retune``, ``--allow-retune``, ``--discovery``): off on anything reachable
from the network unless allowed. The runner gives its reason to the
run's processes in ``FLEXJOINT_RETUNE_REFUSED``; :func:`guard`, called on every
node once it has declared its parameters, then refuses every
``set_parameters`` with that reason, ``use_sim_time`` included. Otherwise it
records every accepted change, whatever the parameter (tunable groups, the
plant's timeouts, ``use_sim_time``), on ``flexjoint/parameter_changes`` with
the node that applied it (ros/param_log.py).
"""

import os

from rcl_interfaces.msg import SetParametersResult

from .param_log import ParameterChangeLog

ENV = 'FLEXJOINT_RETUNE_REFUSED'
LOCALHOST = 'localhost'


def refusal(discovery: str = LOCALHOST, no_retune: bool = False,
            allow_retune: bool = False, certs: bool = False) -> str:
    """
    Return why a run refuses runtime parameter changes ('' if it takes them).

    ``--no-retune`` always refuses; a run whose discovery is not ``localhost``, or a
    part of a graph split over hosts on TLS (``certs``), is reachable from the network
    and refuses unless ``--allow-retune``.
    """
    if no_retune and allow_retune:
        raise ValueError('--no-retune and --allow-retune contradict each other: give one')
    if no_retune:
        return 'runtime parameter changes are off for this run (--no-retune)'
    if (discovery != LOCALHOST or certs) and not allow_retune:
        how = '--certs' if certs else f'--discovery {discovery}'
        return (f'runtime parameter changes are off for a run reachable from the network '
                f'({how}); --allow-retune takes them')
    return ''


def environment(reason: str) -> dict:
    """Return the variables that give a run's processes the refusal ``reason``."""
    return {ENV: reason} if reason else {}


def guard(node, environ=None) -> None:
    """
    Refuse every runtime change of ``node`` for this run, or record each accepted one.

    Call it after the node's declarations: rclpy runs set-parameter callbacks for a
    declaration too. A change is recorded by ``node.param_log`` (its step stamps), else
    by a log stamped by ``node.change_stamp_ns()`` (None: no such method).
    """
    reason = (os.environ if environ is None else environ).get(ENV, '')
    if reason:
        node.add_on_set_parameters_callback(
            lambda params: SetParametersResult(successful=False, reason=reason))
        return
    log = getattr(node, 'param_log', None)
    if log is None:
        log = node.param_log = ParameterChangeLog(
            node, getattr(node, 'change_stamp_ns', lambda: None))
    node.add_post_set_parameters_callback(
        lambda params: log.on_applied({p.name: p.value for p in params}))
