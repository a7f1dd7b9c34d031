"""planner: solves the gait and publishes it latched (contract: msgs_doc/planner.md).

On start the request of the parameters (:class:`~exo_core.gait.planning.GaitRequest` and ``friction``) is
solved; a request that cannot be walked is one line on stderr and exit status 2. The plan goes out on
``exo/reference`` (the single support on the left foot) and ``exo/double_support_plan`` (the double
support after it), both transient-local, with a one-line log of its energies. A parameter change
(``ros2 param set``, the parameter services) is solved first, warm-started from the plan in force:
accepted, the new plan is published; infeasible, the change is refused with the core's sentence
(``SetParametersResult.reason``) and the previous plan stays in force. The solve runs in the parameter
callback (seconds for a far jump).
"""

from __future__ import annotations

import dataclasses
import sys
import time

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from trajectory_msgs.msg import JointTrajectory

from exo_core.common.errors import ExoError
from exo_core.common.types import Leg
from exo_core.gait.planning import GaitPlanner, GaitRequest, PlannerOptions, plan_summary
from exo_core.gait.solver import GaitResult
from exo_core.monitor.references import ds_points, planned_ds, reference_samples
from exo_nodes.interfaces import walk as wi
from exo_nodes.interfaces.walk_msgs import ds_msg, proposed, reference_msg
from exo_nodes.runtime.lifecycle import run_node
from exo_nodes.runtime.parameters import config_from_node, declare_config
from exo_nodes.runtime.startup import load_kernels

TABLES = (GaitRequest, PlannerOptions)
NAMES = {f.name for table in TABLES for f in dataclasses.fields(table)}


class Planner(Node):
    def __init__(self) -> None:
        super().__init__("planner")
        for table in TABLES:
            declare_config(self, table, validate_changes=False)  # on_set below checks the whole request
        self.reference = self.create_publisher(JointTrajectory, wi.REFERENCE_TOPIC, wi.LATCHED_QOS)
        self.ds_plan = self.create_publisher(JointTrajectory, wi.DS_PLAN_TOPIC, wi.LATCHED_QOS)
        self.planner = GaitPlanner()
        load_kernels(self.get_logger().info, "flow", "double-support")  # status lines (exo launch)
        self.pending: tuple[GaitResult, float] | None = self.solve(config_from_node(self, GaitRequest),
                                                                  config_from_node(self, PlannerOptions))
        self.on_changed([])
        self.add_on_set_parameters_callback(self.on_set)
        self.add_post_set_parameters_callback(self.on_changed)

    def solve(self, request: GaitRequest, options: PlannerOptions) -> tuple[GaitResult, float]:
        t0 = time.monotonic()
        _, result = self.planner.solve(request, options.friction)
        return result, time.monotonic() - t0

    def on_set(self, params: list[Parameter]) -> SetParametersResult:
        if not any(p.name in NAMES for p in params):
            return SetParametersResult(successful=True)
        try:
            request, options = proposed(self, GaitRequest, params), proposed(self, PlannerOptions, params)
            self.pending = self.solve(request, options)
        except ExoError as exc:
            self.get_logger().warning(f"re-plan refused: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def on_changed(self, params: list[Parameter]) -> None:
        if self.pending is None:
            return
        (result, took), self.pending = self.pending, None
        stamp = self.get_clock().now().to_msg()
        self.reference.publish(reference_msg(reference_samples(result, Leg.LEFT), stamp))
        self.ds_plan.publish(ds_msg(ds_points(planned_ds(result), Leg.LEFT), stamp))
        self.get_logger().info(f"{plan_summary(result)} (solved in {took:.2f} s)")


def main(args: list[str] | None = None) -> int:
    return run_node(Planner, args, executor="events")  # see exo_nodes.runtime.lifecycle: /clock at 1 kHz


if __name__ == "__main__":
    sys.exit(main())
