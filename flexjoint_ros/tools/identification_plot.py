"""
The identification figure of a report: measured and fitted responses per pose, residuals.

One column per held pose: |q_m,i / gamma_j| at the lines of axis j (measured: dots;
the fitted model's, taken the same way: lines), then the line residuals
|Q - G Gamma| / |G Gamma| of both motors (tools/identify.frf_curves).
"""

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402

from .identify import frf_curves  # noqa: E402
from .plots import _finish  # noqa: E402

FIGURE = 'identification.png'
COLOURS = {(0, 0): 'C0', (1, 1): 'C1', (1, 0): 'C2', (0, 1): 'C3'}


def write_identification_figure(result, out_dir) -> list:
    """Draw the figure of an :class:`~flexjoint_ros.core.identification.Identification`."""
    curves = frf_curves(result)
    fig, axes = plt.subplots(2, len(curves), figsize=(4.2 * len(curves), 6.5), squeeze=False,
                             sharex=True)
    for col, c in enumerate(curves):
        ax = axes[0, col]
        for (i, j), colour in COLOURS.items():
            mine = c['axis'] == j
            f = c['f_hz'][mine]
            ax.loglog(f, abs(c['measured'][mine, i, j]), '.', color=colour,
                      label=f'q_m{i + 1} / gamma{j + 1} measured')
            ax.loglog(f, abs(c['fitted'][mine, i, j]), '-', color=colour, lw=0.9,
                      label='fitted model')
        ax.set_title(f'pose q = ({c["pose"][0]:.2f}, {c["pose"][1]:.2f}) rad', fontsize=9)
        ax.set_ylabel('|q_m / gamma_m|, rad/(N m)')
        ax.grid(True, which='both', alpha=0.3)
        res = axes[1, col]
        for i in range(2):
            res.loglog(c['f_hz'], c['residual'][:, i], '.', color=f'C{i}',
                       label=f'motor {i + 1}')
        res.set_xlabel('line frequency, Hz')
        res.set_ylabel('|Q - G Gamma| / |G Gamma|')
        res.grid(True, which='both', alpha=0.3)
    axes[0, 0].legend(fontsize=6, ncol=2)
    axes[1, 0].legend(fontsize=7)
    fig.suptitle('Identification: measured lines and the fitted model, per pose', fontsize=10)
    return [_finish(fig, out_dir, FIGURE)]
