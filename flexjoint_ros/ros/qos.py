"""QoS profiles of the graph (docs/interfaces.md): one place, used by every node."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# Lockstep topics: reliable, and the plant never runs more than one step ahead,
# so a short queue is enough on the critical path.
STEP = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)
# Publishers, and the readers off the critical path (observer, recorder): every
# sample must arrive. KEEP_LAST with a depth far beyond any lag (1 s of sim time),
# not KEEP_ALL: a KEEP_ALL endpoint in Fast DDS is bounded by its resource limits
# (400 samples per instance by default), and a writer whose history fills blocks
# and then drops the sample for every reader, the lockstep's included.
DEEP = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)
# Run description and status: late joiners get the last value.
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     history=HistoryPolicy.KEEP_LAST)
# Readiness flags: one latched message per node.
READY = QoSProfile(depth=20, reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL, history=HistoryPolicy.KEEP_LAST)
# Runtime parameter changes: every one must reach the recorder, also one made before
# the recorder matched, so transient-local with a history far beyond any number of
# retunes in a run.
PARAMETER_CHANGES = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.TRANSIENT_LOCAL,
                               history=HistoryPolicy.KEEP_LAST)
# /diagnostics: rclpy's default for a depth of 10 (reliable, volatile), what every node's
# DropCounter has always published with; the gateway repeats it on the network.
DIAGNOSTICS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)
