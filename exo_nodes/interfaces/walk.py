"""The walking graph's ROS interface (planner, plant, energy monitor): topic names, types, QoS, joint names.

One module for every node and test, as :mod:`exo_nodes.interfaces.brake` is for the brake logic (whose
contact and brake topics the plant uses from there). ``msgs_doc/`` documents these. Names are relative to
the node's namespace, with no prefix of their own: ``exo launch`` and ``launch/walk.launch.yaml`` put the
graph in ``/exo`` (``/exo/joint_states``...), ``-r __ns:=/exo2`` moves a node to ``/exo2/joint_states``.
``/clock`` and ``/diagnostics`` are absolute, as everywhere in ROS: one simulated exoskeleton per ROS
domain (docs/usage.md).

Messages (common_interfaces only):

=================================  ==================================  =====================================
topic                              type                                 meaning
=================================  ==================================  =====================================
``reference``                      trajectory_msgs/JointTrajectory      planner: the step's joint references
                                                                        (positions rad, velocities rad/s of
                                                                        the six joints of both legs), latched
``double_support_plan``            trajectory_msgs/JointTrajectory      planner: the planned double support,
                                                                        see :data:`DS_POINTS`, latched
``double_support``                 trajectory_msgs/JointTrajectory      plant: the double support applied at
                                                                        each step, same layout
``joint_states``                   sensor_msgs/JointState               plant: joint angles, rates, torques
                                                                        (brake torques, stance ankle torque)
``exo/<leg>/foot_wrench``          geometry_msgs/WrenchStamped          plant: ground force on each foot (N),
                                                                        what the brake logic reads
``markers``                        visualization_msgs/MarkerArray       plant: stick figure (frame ``world``)
``energy``                         std_msgs/Float64MultiArray           energy monitor: per step, see
                                                                        :data:`ENERGY_LABELS`
``/clock``                         rosgraph_msgs/Clock                  plant: simulated time
``/diagnostics``                   diagnostic_msgs/DiagnosticArray      every node: events, falls, faults
=================================  ==================================  =====================================
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from exo_core.common.types import JOINT_NAMES as JOINT_NAMES  # re-exported: part of this interface

REFERENCE_TOPIC = "reference"
DS_PLAN_TOPIC = "double_support_plan"
DS_APPLIED_TOPIC = "double_support"
JOINT_STATES_TOPIC = "joint_states"
MARKERS_TOPIC = "markers"
ENERGY_TOPIC = "energy"
CLOCK_TOPIC = "/clock"

# Joint names of JointState / JointTrajectory: exo_core.common.types.JOINT_NAMES, in that order (angles of
# eq. 4 per side; an ankle angle is the shin's absolute angle, the foot being flat).

#: Points of a double-support trajectory: joint *velocities* (rad/s) before T^-, after T^-, after the
#: passive impact, before T^+ (differs from after the impact when the human waited for the trailing
#: knee's release) and after T^+. ``effort`` of the points "after_T_minus" and "after_T_plus" holds the
#: human's joint impulses of that sub-phase (N*m*s; brake impulses are not the human's and are not in
#: it), zeros elsewhere. header.stamp = touchdown; time_from_start = 0 for the first three points and
#: the wait until the push-off for the last two. Joint names as :data:`JOINT_NAMES`. The energy monitor
#: computes W_ds from these (eqs. 34-38) plus the stance ankle's work during the wait (joint_states).
#: Mirrors :class:`exo_core.sim.plant.AppliedDS`.
DS_POINTS = ("before", "after_T_minus", "after_impact", "before_T_plus", "after_T_plus")

#: Labels of the ``energy``     Float64MultiArray (layout.dim[0].label lists them, comma-separated).
ENERGY_LABELS = ("step", "W_ss", "W_ds", "W", "t_start", "t_end")

# Latched plans: a late subscriber (the plant, the monitor, a recorder) gets the plan in force.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Streams at the plant's rate: reliable (the recorder and the energy monitor must see every sample),
# deep enough for 1 s at 1 kHz (a receiver starved for 0.1 s on a loaded host lost ~1 % with 100).
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
# Per-step results: reliable, a few steps deep.
EVENT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
# /clock as rosbag2's player publishes it.
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)
