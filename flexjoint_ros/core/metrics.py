"""
Windows of a cut and the error metrics of the paper table (docs/interfaces.md).

Windows come from the nominal geometry: the engaged arc of the tool along the
reference path, so that every case of a run is measured over the same times.
``entry``: first contact to full engagement plus 20 ms; ``steady_cut``: from
there to the start of the exit; ``whole_cut``: first to last contact;
``before_contact``: from the end of the observers' start-up transient
(:data:`START_TRANSIENT_S`) to first contact, where the true force is zero.
"""

import numpy as np

from .milling import MillingModel
from .robot import forward_kinematics_array, RobotModel

ENTRY_SETTLE_S = 0.020
WINDOWS = ('entry', 'steady_cut', 'whole_cut')
# End of the observers' start-up transient. Both methods start from the exact state of a
# scenario that starts at rest and unloaded; the only start error is the first sample's
# quantum (<= h / 2N = 4.9e-6 rad), decaying with the slowest error pole (hgo: 1 / a =
# 0.5 ms; kalman: 24 ms, docs/estimators.md). 50 ms is two of the slowest time constants
# and the end of the paper path's dwell, so the window holds the whole acceleration ramp.
START_TRANSIENT_S = 0.050
CONTACT_FORCE_N = 10.0      # |F_hat| that a cell controller would take for contact


def before_contact_window(windows: dict, t_s: np.ndarray) -> list:
    """[START_TRANSIENT_S, first contact], or None if contact comes before that."""
    t0 = max(float(t_s[0]), START_TRANSIENT_S)
    if 'whole_cut' not in windows or windows['whole_cut'][0] <= t0:
        return None
    return [t0, float(windows['whole_cut'][0])]


def contact_delay_s(t_s: np.ndarray, f_hat: np.ndarray, t_contact_s: float,
                    threshold_n: float = CONTACT_FORCE_N):
    """Time from first contact to the first estimate with |F_hat| > threshold; None: never."""
    after = np.flatnonzero((t_s >= t_contact_s)
                           & (np.hypot(f_hat[:, 0], f_hat[:, 1]) > threshold_n))
    return float(t_s[after[0]] - t_contact_s) if after.size else None


def engaged_angle_along_path(milling: MillingModel, path, t_s: np.ndarray) -> np.ndarray:
    """Total engaged tooth angle (rad) of the nominal tool centre at each time."""
    out = np.empty(len(t_s))
    for i, t in enumerate(t_s):
        (x, y), _ = path.tool_reference(float(t))
        out[i] = sum(hi - lo for lo, hi in milling.engaged_arcs(x, y))
    return out


def cut_windows(engaged_rad: np.ndarray, t_s: np.ndarray) -> dict:
    """{window: [t0_s, t1_s]} from the engaged angle history; empty dict if nothing is cut."""
    touching = np.flatnonzero(engaged_rad > 0.0)
    if touching.size == 0:
        return {}
    full = engaged_rad.max()
    at_full = np.flatnonzero(engaged_rad >= full * (1.0 - 1e-9))
    t_first, t_last = t_s[touching[0]], t_s[touching[-1]]
    t_full, t_exit = t_s[at_full[0]], t_s[at_full[-1]]
    entry_end = min(t_full + ENTRY_SETTLE_S, t_last)
    return {
        'entry': [float(t_first), float(entry_end)],
        'steady_cut': [float(entry_end), float(max(entry_end, t_exit))],
        'whole_cut': [float(t_first), float(t_last)],
    }


def weld_windows(phase_times: dict, t_s: np.ndarray) -> dict:
    """
    FSW windows: ``plunge``, ``dwell``, ``weld``, ``retract`` (core/fsw.py's phases).

    Each is cut to the time grid ``t_s``; a phase the run does not reach is left
    out, and an empty dict means the run ends before the plunge.
    """
    end = float(t_s[-1])
    return {name: [float(t0), float(min(t1, end))] for name, (t0, t1) in phase_times.items()
            if t0 < end}


def _mask(t_s, window):
    return (t_s >= window[0]) & (t_s <= window[1])


def tool_errors(model: RobotModel, q: np.ndarray, path, t_s: np.ndarray,
                reference_xy: np.ndarray = None) -> tuple:
    """
    Tool error of link angles q against the reference, (along, across) the path, m.

    The reference is the path's tool point at ``t_s``, or ``reference_xy`` (n, 2) where
    the loop follows no tool path (an identification run: where its link reference puts
    the tool).
    """
    tool = forward_kinematics_array(model, q)
    ref = reference_xy if reference_xy is not None else np.array(
        [path.tool_reference(float(t))[0] for t in t_s])
    err = tool - ref
    ex, ey = path.line_direction
    along = err[:, 0] * ex + err[:, 1] * ey
    across = -err[:, 0] * ey + err[:, 1] * ex
    return along, across


def window_metrics(t_s, q_true, qd_true, f_true, q_hat, qd_hat, f_hat, window) -> dict:
    """Observer error metrics over one window (per-axis lists for q, qd; norm for F)."""
    m = _mask(t_s, window)
    q_err = np.abs(q_hat[m] - q_true[m])
    qd_err = np.abs(qd_hat[m] - qd_true[m])
    f_err = np.linalg.norm(f_hat[m] - f_true[m], axis=1)
    return {
        'q_err_max_rad': q_err.max(axis=0).tolist(),
        'q_err_rms_rad': np.sqrt((q_err ** 2).mean(axis=0)).tolist(),
        'qd_err_max_rad_s': qd_err.max(axis=0).tolist(),
        'qd_err_rms_rad_s': np.sqrt((qd_err ** 2).mean(axis=0)).tolist(),
        'force_err_max_n': float(f_err.max()),
        'force_err_rms_n': float(np.sqrt((f_err ** 2).mean())),
    }


def tracking_metrics(t_s, q_true, q_ref, along, across, window) -> dict:
    """Tracking error metrics over one window: joint space (per axis) and tool frame."""
    m = _mask(t_s, window)
    return {
        'q_track_err_max_rad': np.abs(q_ref[m] - q_true[m]).max(axis=0).tolist(),
        'tool_err_along_max_m': float(np.abs(along[m]).max()),
        'tool_err_across_max_m': float(np.abs(across[m]).max()),
        'tool_err_along_rms_m': float(np.sqrt(np.mean(along[m] ** 2))),
        'tool_err_across_rms_m': float(np.sqrt(np.mean(across[m] ** 2))),
        'tool_err_along_mean_m': float(np.mean(along[m])),
        'tool_err_across_mean_m': float(np.mean(across[m])),
    }


def steady_force(t_s, force, windows, window: str = 'steady_cut') -> dict:
    """Mean true force over the steady cut (or another window), N."""
    m = _mask(t_s, windows[window])
    mean = force[m].mean(axis=0)
    return {'x': float(mean[0]), 'y': float(mean[1])}
