"""The plant node over real DDS, with the brake logic and the planner as separate processes.

The reference is :func:`exo_core.sim.closed_loop.simulate` on the same inputs: the plant waits after every
tick for the brake logic's acknowledgement (exo_core.sim.lockstep), so the graph reproduces it to the last
bit however slow the host; no verdict here depends on how long an acknowledgement took.
"""

from __future__ import annotations

import signal

import pytest
from _harness import Inbox, Processes, stop, wait_for, wait_for_match
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from exo_core.bag.reader import open_bag
from exo_core.brake import machine as bk
from exo_core.common.types import Leg
from exo_core.gait.planning import GaitPlanner, GaitRequest
from exo_core.monitor.references import ds_points
from exo_core.sim.closed_loop import LoopConfig, LoopResult, simulate
from exo_core.sim.plant import PlantConfig
from exo_nodes.interfaces import brake as bi
from exo_nodes.interfaces import walk as wi
from exo_nodes.interfaces.walk_msgs import seconds

BRAKE_ARGS = ("-p", "debounce:=0.002", "-p", "autostart:=true", "-p", "use_sim_time:=true")
FAST = ("-p", "real_time_factor:=max", "-p", "paused:=true")


def reference(exo: bool, steps: int) -> LoopResult:
    solver, plan = GaitPlanner().solve(GaitRequest(exo=exo))
    return simulate(solver, plan, PlantConfig(), bk.BrakeConfig(debounce=0.002), LoopConfig(steps=steps))


class Observer:
    """The test's subscriptions to everything the plant publishes (reliable where the plant is)."""

    def __init__(self, ros) -> None:
        self.node = node = ros.node("observer")
        self.diagnostics, self.ds, self.joints = Inbox(), Inbox(), Inbox()
        self.markers, self.clock = Inbox(), Inbox()
        self.wrenches = {leg: Inbox() for leg in Leg}
        sub = node.create_subscription
        self.subs = [sub(DiagnosticArray, bi.DIAGNOSTICS_TOPIC, self.diagnostics, bi.DIAGNOSTICS_QOS),
                     sub(JointTrajectory, wi.DS_APPLIED_TOPIC, self.ds, wi.EVENT_QOS),
                     sub(JointState, wi.JOINT_STATES_TOPIC, self.joints, wi.STREAM_QOS),
                     sub(MarkerArray, wi.MARKERS_TOPIC, self.markers, wi.STREAM_QOS),
                     sub(Clock, wi.CLOCK_TOPIC, self.clock, wi.CLOCK_QOS)]
        self.subs += [sub(WrenchStamped, bi.wrench_topic(leg), self.wrenches[leg], wi.STREAM_QOS)
                      for leg in Leg]

    def start(self, **values) -> None:
        """Wait until every subscription matches the plant, then un-pause it (and set ``values``)."""
        for sub in self.subs:
            wait_for_match(sub)
        client = AsyncParameterClient(self.node, "plant")
        assert client.wait_for_services(timeout_sec=10.0)
        future = client.set_parameters([Parameter("paused", value=False)]
                                       + [Parameter(k, value=v) for k, v in values.items()])
        wait_for(future.done, 10.0, "set_parameters reply")
        assert all(r.successful for r in future.result().results), future.result().results

    def set(self, **values) -> list[tuple[bool, str]]:
        client = AsyncParameterClient(self.node, "plant")
        future = client.set_parameters([Parameter(k, value=v) for k, v in values.items()])
        wait_for(future.done, 10.0, "set_parameters reply")
        return [(r.successful, r.reason) for r in future.result().results]

    def statuses(self, kind: str) -> list[DiagnosticStatus]:
        return [s for a in self.diagnostics.messages for s in a.status if s.name == f"plant: {kind}"]

    def steps(self, n: int, timeout: float = 60.0) -> list[dict[str, str]]:
        wait_for(lambda: len(self.statuses("step")) >= n, timeout, f"{n} steps")
        return [bi.status_values(s) for s in self.statuses("step")]

    def summary(self, text: str, timeout: float = 30.0) -> dict[str, str]:
        found = wait_for(lambda: [s for s in self.statuses("summary") if text in s.message], timeout, text)
        return bi.status_values(found[0])


def assert_steps_equal(got: list[dict[str, str]], want: LoopResult, rel: float) -> None:
    assert len(got) == len(want.steps)
    for g, w in zip(got, want.steps, strict=True):
        assert g["stance"] == w.stance.value
        assert float(g["t_end"]) == pytest.approx(w.t_end, rel=1e-12)
        for key in ("W_ss", "W_ds", "W"):
            assert float(g[key]) == pytest.approx(getattr(w, key), rel=rel), key


def test_exo_graph_walks_as_the_closed_loop(ros, processes: Processes) -> None:
    want = reference(True, 3)
    obs = Observer(ros)
    processes.node("planner", "-p", "use_sim_time:=true")
    brakes = processes.node("brake_logic", *BRAKE_ARGS)
    plant = processes.node("plant", "-p", "steps:=3", *FAST)
    text = "the planner's reference differs from this plant's plan by "
    plant.wait_for_output(text, timeout=30.0)
    dp, dv = plant.stderr().split(text)[1].split(" at most")[0].split(", ")
    assert float(dp.split()[0]) < 1e-12 and float(dv.split()[0]) < 1e-12, (dp, dv)  # the same solution
    obs.start()
    got = obs.steps(3)
    summary = obs.summary("walked 3 steps")
    assert_steps_equal(got, want, rel=1e-12)
    ds = obs.ds.wait(3 + 1)
    assert want.start is not None
    for msg, rec in zip(ds, [want.start, *want.steps], strict=True):  # the start "from rest" first
        assert rec.applied is not None
        points = ds_points(rec.applied, rec.stance)
        names = wi.JOINT_NAMES
        assert [list(p.velocities) for p in msg.points] == [[pt.rates[n] for n in names] for pt in points]
        assert [list(p.effort) for p in msg.points] == [[pt.impulses[n] for n in names] for pt in points]
        assert seconds(msg.header.stamp) == pytest.approx(rec.applied.t_touchdown, abs=1e-9)
        assert seconds(msg.points[-1].time_from_start) == pytest.approx(
            rec.applied.t_push_off - rec.applied.t_touchdown, abs=1e-9)
    # in lockstep throughout, never released; how many ticks found their acknowledgement not yet there and
    # how long they waited is the host's business (no verdict)
    assert summary["lockstep"] == "True" and summary["lockstep.released"] == "False", summary
    assert "walking (in lockstep with the brake logic)" in plant.stderr()
    falls = [s for s in obs.statuses("event") if s.level == DiagnosticStatus.ERROR]
    assert not falls
    for proc in (plant, brakes):
        assert stop(proc).clean


def test_predictive_policy_with_encoders_walks_as_the_closed_loop(ros, processes: Processes) -> None:
    """The plant publishes the encoders, the brake node runs ``predictive`` on them and the planner's step
    (exo/reference), both are acknowledged: the walk is the closed loop's with the same policy."""
    from exo_core.brake.policies import Policy, PolicyConfig, PolicyKind
    from exo_core.devices.profiles import BrakeProfile, SensorProfile
    from exo_core.docs import leaves

    solver, plan = GaitPlanner().solve(GaitRequest())
    policy = Policy.for_devices(PolicyKind.PREDICTIVE, SensorProfile(), BrakeProfile(), solver.biped.l_thigh,
                                solver.biped.l_shin)
    want = simulate(solver, plan, PlantConfig(), config=LoopConfig(steps=3), policy=policy)
    assert want.success
    own = [a for leaf in leaves(PolicyConfig.of(policy).predictive, "predictive")
           for a in ("-p", f"{leaf.name}:={leaf.default!r}")]
    obs = Observer(ros)
    processes.node("planner", "-p", "use_sim_time:=true")
    brakes = processes.node("brake_logic", *BRAKE_ARGS, "-p", "policy:=predictive", *own)
    plant = processes.node("plant", "-p", "steps:=3", "-p", "encoders:=true", *FAST)
    obs.start()
    assert_steps_equal(obs.steps(3), want, rel=1e-12)
    summary = obs.summary("walked 3 steps")
    assert summary["lockstep"] == "True" and summary["lockstep.released"] == "False", summary
    for proc in (plant, brakes):
        assert stop(proc).clean


def test_biped_alone_walks_without_a_brake_node(ros, processes: Processes) -> None:
    want = reference(False, 3)
    obs = Observer(ros)
    plant = processes.node("plant", "-p", "exo:=false", "-p", "steps:=3", *FAST)
    plant.wait_for_output("alone plan at L = 0.5 m, T = 0.45 s", timeout=30.0)
    obs.start()
    assert_steps_equal(obs.steps(3), want, rel=1e-12)
    obs.summary("walked 3 steps")
    end = want.time
    last = obs.joints.messages
    wait_for(lambda: last and seconds(last[-1].header.stamp) == pytest.approx(end), 10.0, "the last state")
    js = obs.joints.messages
    assert all(list(j.name) == list(wi.JOINT_NAMES) for j in js)
    assert all(len(j.position) == len(j.velocity) == len(j.effort) == 6 for j in js)
    stamps = [seconds(j.header.stamp) for j in js]
    assert stamps == sorted(stamps) and stamps[0] == 0.0
    for leg in Leg:
        w = obs.wrenches[leg].messages
        assert w and {m.header.frame_id for m in w} == {f"{leg.value}_foot"}
        assert max(m.wrench.force.z for m in w) > 500.0  # carrying the walker (~1200 N in single support)
    marker = obs.markers.messages[-1].markers[0]
    assert marker.type == Marker.LINE_LIST and marker.header.frame_id == "world" and len(marker.points) == 12
    assert seconds(obs.clock.messages[-1].clock) == pytest.approx(end)
    # after the walk the state is republished (once a second), simulated time stands still
    n = len(js)
    obs.joints.wait(n + 1, timeout=5.0)
    assert seconds(obs.joints.messages[-1].header.stamp) == pytest.approx(end)
    assert stop(plant).clean


def test_the_plant_follows_a_re_plan_from_its_next_step(ros, processes: Processes) -> None:
    obs = Observer(ros)
    planner = processes.node("planner", "-p", "exo:=false", "-p", "use_sim_time:=true")
    plant = processes.node("plant", "-p", "exo:=false", "-p", "steps:=6", "-p", "paused:=true")
    plant.wait_for_output("the planner's reference differs", timeout=30.0)
    obs.start(real_time_factor=1.0)
    obs.steps(1)
    client = AsyncParameterClient(obs.node, "planner")
    assert client.wait_for_services(timeout_sec=10.0)
    future = client.set_parameters([Parameter("step_duration", value=0.5)])
    wait_for(future.done, 30.0, "the planner's reply")
    assert future.result().results[0].successful
    plant.wait_for_output("from the next step: alone plan at L = 0.5 m, T = 0.5 s", timeout=30.0)
    steps = obs.steps(6)
    durations = [float(s["t_end"]) - float(s["t_start"]) for s in steps]
    assert durations[0] == pytest.approx(0.45, abs=1e-3), durations
    assert durations[-1] == pytest.approx(0.5, abs=1e-3), durations
    assert not [s for s in obs.statuses("event") if s.level == DiagnosticStatus.ERROR]
    for proc in (plant, planner):
        assert stop(proc).clean


def test_no_release_is_a_fall_reported_with_its_reason(ros, processes: Processes) -> None:
    """A brake logic that keeps both knees locked: the first step never starts, the plant says why,
    stops integrating and keeps publishing the last state."""
    obs = Observer(ros)
    holds = {leg: obs.node.create_publisher(Bool, bi.brake_topic(leg), bi.LATCHED_QOS) for leg in Leg}
    for pub in holds.values():
        pub.publish(Bool(data=True))
    plant = processes.node("plant", "-p", "lockstep:=false", *FAST)  # this brake logic acknowledges nothing
    plant.wait_for_output("waits for the brake logic", timeout=30.0)
    obs.start()
    summary = obs.summary("fell: ")
    assert summary["fallen"] == "the right knee was not released within 0.25 s of the impact"
    falls = [s for s in obs.statuses("event") if s.level == DiagnosticStatus.ERROR]
    assert [s.message for s in falls] == [summary["fallen"]]
    assert float(summary["time"]) == pytest.approx(1.25, abs=2e-3)
    # still publishing, the state of the fall: wait for it (the observer may still be taking samples from
    # before the fall out of its 1000-deep queue: once it was at 1.099 s after the fall's summary came)
    n = len(obs.joints.messages)
    wait_for(lambda: len(obs.joints.messages) > n and seconds(obs.joints.messages[-1].header.stamp)
             == pytest.approx(float(summary["time"])), 5.0, "a joint state at the fall's time")
    plant.wait_for_output("fell: ", timeout=5.0)
    lines = plant.stderr().splitlines()
    assert any("[ERROR]" in line and "fell: " + summary["fallen"] in line for line in lines)  # on /rosout
    assert stop(plant).clean


def test_parameters_at_run_time_and_start_up(ros, processes: Processes) -> None:
    obs = Observer(ros)
    plant = processes.node("plant", "-p", "exo:=false", "-p", "paused:=true")
    plant.wait_for_output("alone plan at", timeout=30.0)
    wait_for_match(obs.subs[0])
    fixed = ("{} is read at start-up: restart the plant to change it (its gait follows the planner's "
             "reference topic).")
    assert obs.set(**{"brakes.engage_delay": 0.1}) == [(False, fixed.format("brakes.engage_delay"))]
    assert obs.set(step_duration=0.5) == [(False, fixed.format("step_duration"))]
    assert obs.set(real_time_factor=2.0) == [(True, "")]
    [(ok, reason)] = obs.set(real_time_factor=2000.0)
    assert not ok and "real_time_factor" in reason
    assert stop(plant).clean
    bad = processes.node("plant", "-p", "sensors.insole.rate:=5.0", name="bad_plant")
    assert bad.popen.wait(60) == 2
    err = bad.stderr()
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert last.endswith("error: sensors.insole.rate must be in [10, 20000] Hz, got 5.0.")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signals_exit_0_while_walking(ros, processes: Processes, sig: signal.Signals) -> None:
    obs = Observer(ros)
    plant = processes.node("plant", "-p", "exo:=false", *FAST)
    plant.wait_for_output("alone plan at", timeout=30.0)
    obs.start(real_time_factor=1.0)
    wait_for(lambda: obs.clock.messages and seconds(obs.clock.messages[-1].clock) > 0.2, 10.0, "walking")
    report = stop(plant, sig)
    assert report.clean and report.signals == [sig.name], str(report)
    assert any("walking at t = " in s.message for s in obs.statuses("summary"))



@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=lambda s: s.name)
def test_brake_logic_stopped_mid_walk_is_a_fall_in_the_bag(ros, processes: Processes, tmp_path,
                                                            sig: signal.Signals) -> None:
    """The brake logic stops in the second step (killed: no last word; or SIGTERM: both knees locked on
    the way out). The plant takes it as gone after ``ack_timeout``, walks on with the brakes as last
    commanded, and the fall that follows is reported and recorded."""
    obs = Observer(ros)
    bag = tmp_path / "bag"
    monitor = processes.node("energy_monitor", "-p", f"bag:={bag}", "-p", "use_sim_time:=true")
    brakes = processes.node("brake_logic", *BRAKE_ARGS)
    plant = processes.node("plant", "-p", "steps:=6", "-p", "ack_timeout:=1.0", *FAST)
    plant.wait_for_output("waits for the brake logic", timeout=30.0)
    monitor.wait_for_output("recording", timeout=30.0)
    obs.start()
    obs.steps(1)
    report = stop(brakes, sig)
    assert report.signals[0] == sig.name, str(report)
    summary = obs.summary("fell: ", timeout=30.0)
    assert summary["fallen"] and float(summary["steps"]) < 6 and summary["lockstep.released"] == "True"
    plant.wait_for_output("the brake logic is gone; walking on with the brakes as last commanded", 5.0)
    falls = [s.message for s in obs.statuses("event") if s.level == DiagnosticStatus.ERROR]
    assert falls == [summary["fallen"]]
    assert stop(plant).clean and stop(monitor).clean
    b = open_bag(bag)
    recorded = [s for m in b.messages(["/diagnostics"]) for s in b.decode(m).status
                if s.name == "plant: event"]
    assert [s.message for s in recorded if s.level == 2] == falls  # ERROR (an int in the decoded bag)
    print(f"\nbrake logic stopped by {sig.name} in step 2: {summary['fallen']}")
