"""
Bag I/O: writing, reading (fast paths to numpy arrays) and recovering rosbag2/MCAP bags.

No rclpy here: the package sits below both the recorder node and the tools. See
``writer``, ``reader``, ``recover`` and ``cdr`` for the formats and their pitfalls.
"""

from .errors import BagError
from .reader import (
    Bag,
    custom_data,
    open_bag,
    read_joint_states,
    read_strings,
    read_wrenches,
    topic_counts,
)
from .recover import recover
from .writer import BagWriter

__all__ = [
    'Bag', 'BagError', 'BagWriter', 'custom_data', 'open_bag', 'read_joint_states',
    'read_strings', 'read_wrenches', 'recover', 'topic_counts',
]
