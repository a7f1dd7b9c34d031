"""The planner node over real DDS: latched plan, re-planning by parameter, refusals, start-up errors."""

from __future__ import annotations

import math
import signal

import numpy as np
import pytest
from _harness import Inbox, Processes, stop, wait_for, wait_for_match
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from trajectory_msgs.msg import JointTrajectory

from exo_core.common.types import Leg
from exo_core.gait.planning import GaitPlanner, GaitRequest
from exo_core.monitor.references import DS_POINTS, ds_points, planned_ds, reference_samples
from exo_nodes.interfaces import walk as wi
from exo_nodes.interfaces.walk_msgs import reference_of, seconds

CORE = GaitPlanner()


def subscribe(ros, name: str) -> tuple[Inbox, Inbox]:
    node = ros.node(name)
    refs, plans = Inbox(), Inbox()
    wait_for_match(node.create_subscription(JointTrajectory, wi.REFERENCE_TOPIC, refs, wi.LATCHED_QOS))
    node.create_subscription(JointTrajectory, wi.DS_PLAN_TOPIC, plans, wi.LATCHED_QOS)
    return refs, plans


def set_remote(ros, **values) -> list[tuple[bool, str]]:
    client = AsyncParameterClient(ros.node("planner_client"), "planner")
    assert client.wait_for_services(timeout_sec=10.0)
    future = client.set_parameters([Parameter(k, value=v) for k, v in values.items()])
    wait_for(future.done, 60.0, "set_parameters reply")
    return [(r.successful, r.reason) for r in future.result().results]


def assert_reference_is(msg: JointTrajectory, request: GaitRequest) -> None:
    _, result = CORE.solve(request)
    want = reference_samples(result, Leg.LEFT)
    got = reference_of(msg)
    assert list(msg.joint_names) == list(wi.JOINT_NAMES)
    assert len(msg.points) == len(want.t)
    assert all(len(p.positions) == len(p.velocities) == 6 for p in msg.points)
    assert np.allclose(got.t, want.t, rtol=0, atol=1e-9) and got.t[-1] == request.step_duration
    for name in wi.JOINT_NAMES:
        assert np.allclose(got.positions[name], want.positions[name], rtol=0, atol=1e-12), name
        assert np.allclose(got.velocities[name], want.velocities[name], rtol=0, atol=1e-9), name


@pytest.fixture
def planner(processes: Processes):
    proc = processes.node("planner", "-p", "use_sim_time:=false")
    proc.wait_for_output("exo plan at L = 0.5 m, T = 0.45 s: W_ss 22.77 J, W_ds 319.77 J, W 342.54 J", 30.0)
    return proc


def test_a_late_subscriber_gets_the_plan(ros, planner) -> None:
    refs, plans = subscribe(ros, "late_subscriber")  # after the plan was published
    assert_reference_is(refs.wait(1, timeout=10.0)[0], GaitRequest())
    ds = plans.wait(1, timeout=10.0)[0]
    _, result = CORE.solve(GaitRequest())
    want = ds_points(planned_ds(result), Leg.LEFT)
    assert list(ds.joint_names) == list(wi.JOINT_NAMES) and len(ds.points) == len(DS_POINTS)
    for point, w in zip(ds.points, want, strict=True):
        assert list(point.velocities) == pytest.approx([w.rates[n] for n in wi.JOINT_NAMES], abs=1e-9)
        assert list(point.effort) == pytest.approx([w.impulses[n] for n in wi.JOINT_NAMES], abs=1e-9)
        assert seconds(point.time_from_start) == 0.0
    assert stop(planner).clean


def test_a_parameter_change_re_plans_and_bad_ones_are_refused(ros, planner) -> None:
    refs, _ = subscribe(ros, "watcher")
    refs.wait(1, timeout=10.0)
    assert set_remote(ros, step_duration=0.5) == [(True, "")]
    assert_reference_is(refs.wait(2, timeout=30.0)[-1], GaitRequest(step_duration=0.5))
    assert "exo plan at L = 0.5 m, T = 0.5 s" in planner.stderr()

    [(ok, reason)] = set_remote(ros, step_length=1.9)  # converges only off the human-like branch
    assert not ok and reason.startswith("no gait at step_length 1.9 m, step_duration 0.5 s (exo): the ")
    assert reason.endswith(".") and "\n" not in reason
    assert set_remote(ros, step_duration=0.0) == [(False, "step_duration must be in (0, 5] s, got 0.0.")]
    for bad in (-1.0, math.nan):  # outside the descriptor's range: rclpy's own sentence names it
        [(ok, reason)] = set_remote(ros, step_duration=bad)
        assert not ok and "step_duration" in reason
    [(ok, reason)] = set_remote(ros, model="/nonexistent.yaml")
    assert (ok, reason) == (False, "model file /nonexistent.yaml cannot be read: No such file or directory.")
    assert len(refs.messages) == 2  # the plan at T = 0.5 s stays in force
    assert_reference_is(refs.messages[-1], GaitRequest(step_duration=0.5))
    late, _ = subscribe(ros, "late_watcher")
    assert_reference_is(late.wait(1, timeout=10.0)[0], GaitRequest(step_duration=0.5))
    assert stop(planner).clean


@pytest.mark.parametrize("override, sentence", [
    ("step_length:=0.0", "step_length must be in (0, 2] m, got 0.0."),
    ("step_length:=1.9", "no gait at step_length 1.9 m, step_duration 0.45 s (exo): the boundary-value "
                         "problem converged only on a branch that is not human-like (swing knee "
                         "hyper-extends by 29.7 deg)."),
    ("trunk_angle:=-3.0", "trunk_angle is no longer a parameter: it is trunk_lean, in SI units (radians, REP "
                          "103): -p trunk_lean:=-0.0523599 for trunk_angle:=-3."),  # degrees before
])
def test_a_bad_start_up_request_is_one_line_and_exit_2(processes: Processes, override: str,
                                                       sentence: str) -> None:
    proc = processes.node("planner", "-p", override, name="bad_planner")
    assert proc.popen.wait(60) == 2
    err = proc.stderr()
    assert "Traceback" not in err and err.strip().splitlines()[-1].endswith(f"error: {sentence}")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signals_exit_0(planner, sig: signal.Signals) -> None:
    report = stop(planner, sig)
    assert report.clean and report.signals == [sig.name], str(report)
