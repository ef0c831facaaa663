"""
Damping of the joint modes from the estimates: link-speed feedback through the motor reference.

The paper's cascade (eqs. 37-38) makes the motor stiff: its position loop (600 rad/s)
and velocity loop (1800 rad/s) are faster than the joint modes (100-460 rad/s), so
at the joint frequency the motor stands where its reference puts it and the link
rings against the spring K with only the joint friction f_q to damp it (zeta about
0.03-0.15, docs/observer_control.md). A torque added at the rotor is rejected by
that velocity loop; what reaches the link is the spring torque K (q_m - q). So the
damping goes where the motor obeys, its position reference:

    q_m,ref <- q_m,ref - K^-1 C (qd - qd_ref)                                   (D1)

With the motor on its reference the joint torque gains -C (qd - qd_ref): a link-side
damper of C N m s/rad per axis, acting on the link-speed *error* (so it leaves the
reference's motion, and the correction's offset, alone in steady state). It is the
singular-perturbation view (Spong): the fast joint subsystem is damped through the
elastic torque, the slow one keeps the rigid control; and the DLR torque-feedback
controllers' (Albu-Schaffer, Ott, Hirzinger) damping term D_s K^-1 tau_J_dot, the
joint torque's rate, which with the motor held is the link speed times K. qd is the
observer's link-speed estimate (``estimated``) or, as a bound, the true link speed
(``truth``); the reasons and the measured zeta: docs/observer_control.md.
"""

from dataclasses import dataclass

from . import validation as check

DAMPING_MODES = ('none', 'estimated', 'truth')


@dataclass(frozen=True)
class DampingParams(check.ParameterGroup):
    """The joint-mode damping of the axis controller; each field is a ROS parameter."""

    mode: str = check.param('none', 'joint-mode damping (eq. D1): none (the paper loop) | '
                            "estimated (the observer's link speed) | truth (the true link "
                            'speed: a bound for comparison)')
    link_damping_nms_per_rad: tuple = check.param(
        (150.0, 3.0), 'C: link-side damping per axis, through the motor reference (eq. D1)',
        'N m s/rad', minimum=0.0)

    def validate(self) -> 'DampingParams':
        """Raise ValueError naming the first bad field."""
        check.choice('mode', self.mode, DAMPING_MODES)
        check.pair('link_damping_nms_per_rad', self.link_damping_nms_per_rad, nonnegative=True)
        return self


    @property
    def needs_link_speed(self) -> bool:
        """Whether the controller must wait for a link speed (estimate or truth) each step."""
        return self.mode != 'none'


def damped_reference(params: DampingParams, stiffness: tuple, q_mref: tuple,
                     qd_link: tuple, qd_ref: tuple) -> tuple:
    """(D1): the motor position reference, rad, moved by -K^-1 C (qd - qd_ref) per axis."""
    c = params.link_damping_nms_per_rad
    return (q_mref[0] - c[0] / stiffness[0] * (qd_link[0] - qd_ref[0]),
            q_mref[1] - c[1] / stiffness[1] * (qd_link[1] - qd_ref[1]))

