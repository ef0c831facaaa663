"""
markers.png: the visualizer's recorded markers, drawn top-down as Foxglove's 3D panel shows them.

Read back from the bag (visualization/markers, the frames as recorded, not recomputed):
a few frames spread over the run, each with its workpiece, commanded path, tool trace,
the arm at the true pose and, fainter, at the estimate, and the two force arrows at the
stated scale. A bag without markers (``--no-visualizer``) gets no such figure.
"""

from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..bag.reader import open_bag, topic_counts  # noqa: E402
from ..ros import topics  # noqa: E402
from .bagdata import topic_of  # noqa: E402

NAME = 'markers.png'
WHAT = "the visualizer's recorded markers, top-down: arm, estimate, trace, force arrows"
FRAMES_SHOWN = 4
ZOOM_HALF_M = 0.04   # the lower row: 80 mm around the tool


def recorded_frames(bag) -> list:
    """Return [(stamp_ns, {ns: Marker})] of the bag's MarkerArray frames, in log order."""
    from rclpy.serialization import deserialize_message
    from visualization_msgs.msg import MarkerArray

    name = topic_of(bag, topics.VISUALIZATION_MARKERS)
    if not topic_counts(bag).get(name):
        return []
    raw = open_bag(bag).raw_messages(name)
    frames = []
    for i in np.argsort(raw.log_time_ns, kind='stable'):
        array = deserialize_message(raw.message(int(i)), MarkerArray)
        frames.append((int(raw.log_time_ns[i]), {m.ns: m for m in array.markers}))
    return frames


def _xy(marker) -> np.ndarray:
    return np.array([(p.x, p.y) for p in marker.points]).reshape(-1, 2)


def _colour(marker):
    c = marker.color
    return (c.r, c.g, c.b, max(c.a, 0.15))


def _draw(ax, by_ns: dict) -> None:
    """Draw one frame's markers in ``ax``, as the 3D panel shows them from above."""
    tri = _xy(by_ns['workpiece'])
    for k in range(0, len(tri), 3):
        ax.add_patch(plt.Polygon(tri[k:k + 3], color=_colour(by_ns['workpiece']), lw=0,
                                 antialiased=False))
    for ns, label in (('path', 'commanded path'), ('trace', 'tool trace'),
                      ('arm', 'arm (true)'), ('arm_estimated', 'arm (estimated)')):
        xy = _xy(by_ns[ns])
        ax.plot(xy[:, 0], xy[:, 1], color=_colour(by_ns[ns]), label=label,
                lw={'arm': 4.0, 'arm_estimated': 2.5}.get(ns, 1.2))
    joints = _xy(by_ns['joints'])
    ax.plot(joints[:, 0], joints[:, 1], 'o', color=_colour(by_ns['joints']), ms=6)
    for ns, label, style in (('force', 'force (true)', '-'),
                             ('force_estimated', 'force (estimated)', '--')):
        (x0, y0), (x1, y1) = _xy(by_ns[ns])
        ax.annotate('', (x1, y1), (x0, y0), arrowprops={
            'arrowstyle': '->', 'color': _colour(by_ns[ns]), 'lw': 2.0, 'ls': style})
        ax.plot([], [], color=_colour(by_ns[ns]), ls=style, label=label)


def write_figure(bag, out_dir) -> list:
    """Write markers.png from the bag's markers; return [its path], or [] without markers."""
    frames = recorded_frames(bag)
    if not frames:
        return []
    # spread over the run, and the frame with the largest true force (the cut) among them
    picks = set(np.linspace(0, len(frames) - 1, FRAMES_SHOWN - 1).round().astype(int))
    forces = [np.hypot(*np.diff(_xy(f['force']), axis=0)[0]) for _, f in frames]
    picks.add(int(np.argmax(forces)))
    fig, axes = plt.subplots(2, len(picks), figsize=(4.0 * len(picks), 8.0), squeeze=False,
                             gridspec_kw={'height_ratios': (1.0, 1.0)})
    for column, index in enumerate(sorted(picks)):
        stamp_ns, by_ns = frames[index]
        tool = _xy(by_ns['arm'])[-1]
        for ax, half_m in ((axes[0][column], None), (axes[1][column], ZOOM_HALF_M)):
            _draw(ax, by_ns)
            ax.set_aspect('equal')
            if half_m is None:
                ax.set_xlim(-0.1, 0.7)
                ax.set_ylim(-0.45, 0.35)
                ax.set_title(f't = {stamp_ns * 1e-9:.2f} s\n{by_ns["label"].text}', fontsize=8)
            else:
                ax.set_xlim(tool[0] - half_m, tool[0] + half_m)
                ax.set_ylim(tool[1] - half_m, tool[1] + half_m)
                ax.set_title(f'around the tool ({2 * half_m * 1e3:.0f} mm)', fontsize=8)
            ax.set_xlabel('x [m] (base_link)')
            ax.grid(alpha=0.3)
    for row in axes:
        row[0].set_ylabel('y [m]')
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc='lower center', ncol=len(labels), fontsize=8,
               frameon=False)
    fig.suptitle("The visualizer's markers as recorded (visualization/markers, frame base_link)")
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    path = Path(out_dir) / NAME
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]
