"""Messages of the walking graph (planner, plant) from and to ``exo_core`` values; see walk_interface.py.

Also the two parameter helpers the planner and plant share (:func:`proposed`, :func:`allow_max`).

Times: simulated seconds (the plant's clock) become ``builtin_interfaces`` times in whole nanoseconds.
Joint vectors follow :data:`~exo_nodes.interfaces.walk.JOINT_NAMES`. Diagnostics statuses are named
``"<node>: event"`` (one plant event: touchdown, impact, knee lock/release, brake impulse, push-off,
fall), ``"<node>: step"`` (a completed step and its energies; values are ``repr`` floats, exact) and
``"<node>: summary"`` (progress, real-time factor, lockstep waits).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from typing import Any, TypeVar

import numpy as np
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, WrenchStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from exo_core.brake.machine import FootSample
from exo_core.common.types import Leg
from exo_core.docs import leaves
from exo_core.monitor.references import DSPoint, ReferenceSamples, stick_segments
from exo_core.sim.lockstep import LockstepPlant, sim_ns
from exo_core.sim.plant import PlantEvent, PlantEventKind, PlantSample, StepRecord
from exo_core.sim.sensors import ENCODERS, Reading, foot_source
from exo_nodes.interfaces.brake import ENCODER_NAMES, encoder_msg, stamp_ns, time_msg
from exo_nodes.interfaces.walk import JOINT_NAMES
from exo_nodes.runtime.parameters import build_config, config_from_node, to_config_value

T = TypeVar("T")
HARDWARE_ID = "exo_simulated_plant"
WORLD_FRAME = "world"
_COLORS = {"left": ColorRGBA(r=0.2, g=0.4, b=1.0, a=1.0), "right": ColorRGBA(r=1.0, g=0.3, b=0.2, a=1.0),
           "trunk": ColorRGBA(r=0.8, g=0.8, b=0.8, a=1.0), "floor": ColorRGBA(r=0.4, g=0.4, b=0.4, a=1.0)}


def sim_time(t: float) -> Time:
    """Simulated seconds as a ROS time (whole nanoseconds: :func:`exo_core.sim.lockstep.sim_ns`)."""
    return time_msg(sim_ns(t))


def duration(t: float) -> Duration:
    """Seconds as a ROS duration (whole nanoseconds; NaN as 0)."""
    ns = 0 if t != t else round(t * 1e9)
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def seconds(d: Duration | Time) -> float:
    """A duration or time in seconds."""
    return stamp_ns(d) * 1e-9


def _vector(values: Mapping[str, Any]) -> list[float]:
    return [float(values[name]) for name in JOINT_NAMES]


def reference_msg(ref: ReferenceSamples, stamp: Time) -> JointTrajectory:
    """``exo/reference``: positions and velocities of the six joints along the single support."""
    points = [JointTrajectoryPoint(positions=_vector({k: v[i] for k, v in ref.positions.items()}),
                                   velocities=_vector({k: v[i] for k, v in ref.velocities.items()}),
                                   time_from_start=duration(float(t))) for i, t in enumerate(ref.t)]
    return JointTrajectory(header=Header(stamp=stamp), joint_names=list(JOINT_NAMES), points=points)


def reference_of(msg: JointTrajectory) -> ReferenceSamples:
    """The samples of an ``exo/reference`` message."""
    t = np.array([seconds(p.time_from_start) for p in msg.points])
    pos = np.array([list(p.positions) for p in msg.points]).reshape(len(t), -1)
    vel = np.array([list(p.velocities) for p in msg.points]).reshape(len(t), -1)
    names = list(msg.joint_names)
    return ReferenceSamples(t, {n: pos[:, i] for i, n in enumerate(names)},
                            {n: vel[:, i] for i, n in enumerate(names)})


def ds_msg(points: Iterable[DSPoint], stamp: Time) -> JointTrajectory:
    """``exo/double_support_plan`` / ``exo/double_support`` (DS_POINTS layout): rates as velocities,
    the human's impulses as effort, the wait as time_from_start; stamp = the touchdown."""
    out = [JointTrajectoryPoint(velocities=_vector(p.rates), effort=_vector(p.impulses),
                                time_from_start=duration(p.time_from_start)) for p in points]
    return JointTrajectory(header=Header(stamp=stamp), joint_names=list(JOINT_NAMES), points=out)


class StateMessages:
    """The plant's per-tick messages, made once and filled in (a publish copies the message, so reusing it
    is safe, and ~10 message objects per tick are not built):

    * ``/clock``: the tick's time (:meth:`fill_clock`);
    * the sensor readings arriving at the tick (:meth:`fill_reading`): ``exo/<leg>/foot_wrench`` (force.z
      the insole's reading of the vertical load, force.x the true horizontal ground force, N; stamped at
      the sampling instant, frame_id ``<leg>_foot``) and ``exo/encoders`` (frame_id ``encoders``);
    * ``exo/joint_states``: angles, rates and torques (brake torques on locked knees, stance ankle).
    """

    def __init__(self) -> None:
        self.clock = Clock()
        self.wrenches = {leg: WrenchStamped(header=Header(frame_id=foot_source(leg)))
                         for leg in Leg}
        self.encoders = JointState(name=list(ENCODER_NAMES))
        self.joints = JointState(name=list(JOINT_NAMES))

    def fill_clock(self, t: float) -> None:
        """``/clock`` at simulated time ``t``."""
        self.clock.clock = sim_time(t)

    def fill_reading(self, r: Reading) -> WrenchStamped | JointState:
        """The message of one sensor reading, filled in."""
        smp = r.sample
        if isinstance(smp, FootSample):
            msg = self.wrenches[smp.leg]
            msg.header.stamp = sim_time(smp.stamp)
            msg.wrench.force.x, msg.wrench.force.z = float(r.shear), float(smp.load or 0.0)
            return msg
        return encoder_msg(smp, ENCODERS, sim_ns(smp.stamp), self.encoders)

    def fill_joints(self, s: PlantSample) -> None:
        """The joint state of the sample."""
        j = self.joints
        j.header.stamp = sim_time(s.time)
        j.position, j.velocity, j.effort = _vector(s.theta), _vector(s.theta_dot), _vector(s.effort)


def joint_state_msg(s: PlantSample) -> JointState:
    """``exo/joint_states`` of one sample, as the plant publishes it (:class:`StateMessages`)."""
    msgs = StateMessages()
    msgs.fill_joints(s)
    return msgs.joints


def markers_msg(s: PlantSample) -> MarkerArray:
    """``exo/markers``: the stick figure (LINE_LIST in ``world``, x forward, z up) and the floor."""
    m = Marker(header=Header(stamp=sim_time(s.time), frame_id=WORLD_FRAME), ns="stick_figure", id=0,
               type=Marker.LINE_LIST, action=Marker.ADD)
    m.pose.orientation.w = 1.0
    m.scale.x = 0.02
    m.color = _COLORS["trunk"]
    x0 = s.points["hip"][0]
    segments = [*stick_segments(s), ("floor", (x0 - 1.0, 0.0), (x0 + 1.0, 0.0))]
    for part, a, b in segments:
        m.points += [Point(x=float(a[0]), z=float(a[1])), Point(x=float(b[0]), z=float(b[1]))]
        m.colors += [_COLORS[part], _COLORS[part]]
    return MarkerArray(markers=[m])


def _values(pairs: Mapping[str, Any]) -> list[KeyValue]:
    return [KeyValue(key=k, value=v if isinstance(v, str) else repr(float(v)) if isinstance(v, float | int)
                     and not isinstance(v, bool) else str(v)) for k, v in pairs.items()]


_LEVEL = {PlantEventKind.FALL: DiagnosticStatus.ERROR, PlantEventKind.BRAKE_IMPULSE: DiagnosticStatus.WARN}


def event_status(node: str, e: PlantEvent) -> DiagnosticStatus:
    """One plant event; level ERROR for a fall, WARN for a brake impulse, else OK."""
    return DiagnosticStatus(level=_LEVEL.get(e.kind, DiagnosticStatus.OK), name=f"{node}: event",
                            message=e.message, hardware_id=HARDWARE_ID,
                            values=_values({"kind": e.kind.value, "leg": e.leg.value if e.leg else "none",
                                            "time": e.time}))


def step_status(node: str, r: StepRecord) -> DiagnosticStatus:
    """A completed step: its energies (J) and times (s), exact."""
    a = r.applied
    values = {"step": r.index + 1, "stance": r.stance.value, "W_ss": r.W_ss, "W_ds": r.W_ds, "W": r.W,
              "t_start": r.t_start, "t_end": r.t_end, "t_push_off": a.t_push_off if a else r.t_end,
              "step_length": r.step_length, "drift": r.drift, "brake_loss": r.brake_loss,
              "ds_status": r.ds_status.value}
    return DiagnosticStatus(level=DiagnosticStatus.OK, name=f"{node}: step", hardware_id=HARDWARE_ID,
                            message=f"step {r.index + 1} on the {r.stance.value} foot: W_ss {r.W_ss:.2f} J, "
                                    f"W_ds {r.W_ds:.2f} J, W {r.W:.2f} J", values=_values(values))


def summary_status(node: str, sim: LockstepPlant, started: bool, wall: float) -> DiagnosticStatus:
    """The plant's progress: state (ERROR after a fall), simulated time, steps, the real-time factor over
    ``wall`` s of walking (waits included), and the lockstep: ticks that waited for their
    acknowledgement, the wall time spent waiting, the slowest acknowledgement, and whether the brake logic
    was taken as gone (``lockstep.released``)."""
    p, st = sim.plant, sim.stats
    rtf = p.time / wall if wall > 0 else 0.0
    state = (f"fell: {p.fallen}" if p.fallen else f"walked {len(p.steps)} steps" if sim.finished
             else "walking" if started else "waiting to start")
    values: dict[str, Any] = {"time": p.time, "steps": len(p.steps), "real_time_factor": rtf,
                              "wall_walking": wall, "wall_waiting": st.waited, "fallen": p.fallen or "",
                              "lockstep": sim.plant.exo and sim.config.lockstep, "lockstep.waits": st.waits,
                              "lockstep.slowest": st.slowest, "lockstep.released": st.released is not None}
    return DiagnosticStatus(level=DiagnosticStatus.ERROR if p.fallen else DiagnosticStatus.OK,
                            name=f"{node}: summary", hardware_id=HARDWARE_ID, values=_values(values),
                            message=f"{state} at t = {p.time:.3f} s (real-time factor {rtf:.2f})")


def diagnostics(t: float, statuses: list[DiagnosticStatus]) -> DiagnosticArray:
    """A ``/diagnostics`` array stamped at simulated time ``t``."""
    return DiagnosticArray(header=Header(stamp=sim_time(t)), status=statuses)


def proposed(node: Node, config_cls: type[T], params: Iterable[Parameter]) -> T:
    """The node's ``config_cls`` table (declared with ``declare_config``) with the proposed values applied;
    ParameterError with the core's sentence if they make it invalid."""
    by_name = {leaf.name: leaf for leaf in leaves(config_cls)}
    changes = {p.name: to_config_value(by_name[p.name], p.value) for p in params if p.name in by_name}
    current = config_from_node(node, config_cls)
    values = {f.name: getattr(current, f.name) for f in dataclasses.fields(current)}  # type: ignore[arg-type]
    return build_config(config_cls, {**values, **changes})


def allow_max(node: Node, name: str) -> None:
    """Read a start-up value ``max`` of the double parameter ``name`` as 0 (as fast as possible)."""
    overrides: dict[str, Parameter] | None = getattr(node, "_parameter_overrides", None)
    if overrides is not None and name in overrides and overrides[name].value == "max":
        overrides[name] = Parameter(name, value=0.0)
