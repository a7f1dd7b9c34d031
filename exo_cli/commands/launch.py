"""``exo launch``: the walking graph as separate processes over DDS, N steps, clean shutdown, energies.

Starts ``energy_monitor`` (recording with ``--bag DIR``), ``planner``, ``brake_logic`` (with the exoskeleton
only) and ``plant`` (paused) as ``python -m exo_nodes.nodes.<name> --ros-args ...``, every node with
``use_sim_time`` on the plant's ``/clock``, in a ROS domain of its own (``ROS_DOMAIN_ID`` if set, else one of
201-232 picked from the pid and held by a lock file) with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``.
Start-up: each node logs what it is doing (``compiling kernels: ...`` when the Numba cache is cold: ``exo
warmup`` builds it) and ``ready`` once it spins; this command shows those lines and waits for every node's
``ready`` as long as each progresses (a log line or CPU time within ``--ready-timeout`` s; at most
:data:`READY_LIMIT` s in all), then for discovery. When it gives up it says which node and why (it exited:
with its last log lines; it made no progress; it did not match). Once the monitor's inputs have matched the
plant's publishers (its ``/diagnostics`` summary says so) and
this command's own subscriptions have matched, the plant is unpaused (``paused:=false`` over its parameter
service): nothing of the walk is published before the monitor and the recorder listen. Then it waits for
N steps on ``exo/energy`` (wall-clock deadline ``--timeout``), stops the plant, the brake logic and the
planner (SIGINT, then SIGTERM, then SIGKILL), then the monitor, so the bag holds everything, and prints the
energy of each step as the monitor measured it next to the plant's own account (``/diagnostics`` step
statuses) and the economy against the other walker.

The other walker (the biped alone, or with ``--no-exo`` the exoskeleton) is computed with
``exo_core.sim.closed_loop.simulate``, not launched: the same plant and brake logic, deterministic, in a few
seconds, where a second graph would double the run time; the graph itself is checked against that
closed loop by the tests. Brake logic: debounce 2 ms (the node's default), the setting of the simulated
contacts (noise-free loads at 1 kHz). With the contact table's 20 ms the walker falls: the trailing knee
is released only after its foot has been seen unloaded for the debounce, the human waits on both braked
knees and cannot push off
(``tests/core/sim/test_plant.py::test_closed_loop_release_delay_costs_the_human``). Even at 2 ms the late
release costs the human ~40 % more than the paper's instantaneous timing (the plan's W).

On a heavily loaded host the brake logic can be starved for more than its 50 ms stale timeout of
simulated time; it then sees stale contacts, locks the swing knee, and the walker falls. The faults are
reported (``brake logic fault: stale ...``) so such a run reads as disturbed by the host, not as a result.
The plant stands :data:`STAND_TIME` s (not 1 s) before the first step, so that the brake logic's restart
recovery has margin; the reference closed loop stands as long.

SIGINT or SIGTERM stops the nodes in the same order, exit status 130; a second one within 1 s is the same
request, a later one leaves at once (``_Interrupt``). Killed (even ``kill -9``), this command's nodes get
SIGTERM (``PR_SET_PDEATHSIG``) and stop as on a signal: the monitor closes the bag complete and indexed.

Exit status: 0 the walk completed; 1 the walker fell (the reason is printed), a node failed, or the
deadline passed; 2 bad input (options, the parameter file, an existing bag, a gait that cannot be solved);
130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from exo_cli.options import add_device_args, add_policy_args
from exo_core.brake.machine import NODE_DEFAULTS, BrakeConfig
from exo_core.brake.policies import Policy, PolicyConfig, PolicyKind
from exo_core.common.errors import ExoError
from exo_core.devices.profiles import (
    BrakeProfile,
    SensorProfile,
    load_brakes,
    load_sensors,
    profile_names,
)
from exo_core.docs import leaves
from exo_core.gait.planning import GaitPlanner, GaitRequest
from exo_core.model.biped import Biped, Case
from exo_core.sim.closed_loop import LoopConfig, simulate
from exo_core.sim.plant import PlantConfig
from exo_nodes.runtime import launch_file, registry
from exo_nodes.runtime.domains import free_domain
from exo_nodes.runtime.processes import REPEAT_WINDOW, Child, spawn, stop

NAMESPACE = "/exo"  # the graph's default namespace: /exo/joint_states, /exo/plant...
NAME_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
DEBOUNCE = NODE_DEFAULTS.debounce  # s: the brake logic's debounce for the simulated contacts (docstring)
DOMAINS = range(201, 233)  # outside the tests' 100-200; Fast DDS accepts up to 232
STOP_TIMEOUT = 5.0  # s after SIGINT before SIGTERM, and after SIGTERM before SIGKILL
STALL_TIMEOUT = 60.0  # s: default --ready-timeout, a starting node without a log line or CPU time has failed
READY_LIMIT = 600.0  # s: the longest start-up of a node, however it progresses
DISCOVERY_TIMEOUT = 30.0  # s from every node ready to the monitor and this command matching the plant
#: The plant's standing time before the first step (its default 1 s leaves the brake logic's restart
#: recovery, 0.5 s of consistent contacts, little margin when the nodes start under load); a --params
#: file may change it. Standing costs no energy; the reference closed loop stands as long.
STAND_TIME = 2.0


def add_parsers(sub: Any) -> None:
    """Register ``exo launch`` on the ``exo`` subparsers object."""
    p = sub.add_parser("launch", help="run the walking graph (planner, plant, brake logic, energy monitor) "
                       "over DDS for N steps", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=10, help="steps to walk (default 10)")
    p.add_argument("--no-exo", action="store_true", help="the biped alone (no brake logic)")
    p.add_argument("--bag", metavar="DIR", help="record every topic into this bag directory (must not exist)")
    p.add_argument("--namespace", default=NAMESPACE, metavar="NS",
                   help=f"ROS namespace of the graph's nodes and topics (default {NAMESPACE}; /clock and "
                   "/diagnostics stay absolute: one simulated exoskeleton per ROS domain)")
    add_device_args(p, None, None, unset="the plant's parameters, ideal; docs/devices.md")
    add_policy_args(p)
    p.add_argument("--brake-delay", type=float, default=None, metavar="S",
                   help="the plant's brake engagement delay, s (default: the --brakes profile's, else the "
                   "plant's, 0)")
    p.add_argument("--params", metavar="FILE",
                   help="ROS parameter file (ros__parameters YAML) for every node; a section by a bare node "
                   "name (plant:) is for that node in --namespace")
    p.add_argument("--real-time-factor", default="1", metavar="X",
                   help="simulated seconds per wall second, or 'max' (default 1)")
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="wall-clock deadline for the walk, s (default 30 + 3 s per step)")
    p.add_argument("--ready-timeout", type=float, default=STALL_TIMEOUT, metavar="S",
                   help="give up on a starting node that shows no progress (no log line, no CPU time) for "
                   f"S s (default {STALL_TIMEOUT:g})")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.set_defaults(func=cmd_launch)


class LaunchInputError(ExoError):
    """Bad input to ``exo launch`` (exit status 2)."""


# ------------------------------------------------------------------------------------------- inputs


@dataclass(frozen=True)
class Options:
    """``exo launch``'s options, checked."""

    steps: int
    exo: bool
    bag: Path | None
    brakes: BrakeProfile | None  # --brakes with --brake-delay applied
    brake_delay: float | None
    params: Path | None
    real_time_factor: str
    timeout: float
    json: bool
    ready_timeout: float = STALL_TIMEOUT
    sensors: SensorProfile | None = None
    policy: PolicyKind = PolicyKind.CONTACT
    seed: int = 0
    namespace: str = NAMESPACE


def options_of(args: argparse.Namespace) -> Options:
    """Check the options (LaunchInputError with one sentence)."""
    if not 1 <= args.steps <= 100000:
        raise LaunchInputError(f"--steps must be in [1, 100000], got {args.steps}.")
    delay = args.brake_delay
    if delay is not None and not (math.isfinite(delay) and 0.0 <= delay <= 0.5):
        raise LaunchInputError(f"--brake-delay must be in [0, 0.5] s, got {args.brake_delay}.")
    rtf = str(args.real_time_factor)
    if rtf != "max":
        try:
            x = float(rtf)
        except ValueError:
            x = math.nan
        if not (math.isfinite(x) and 0.0 < x <= 1000.0):
            raise LaunchInputError(f"--real-time-factor must be in (0, 1000] or 'max', got {rtf!r}.")
    bag = Path(args.bag) if args.bag else None
    if bag is not None and bag.exists() and (not bag.is_dir() or any(bag.iterdir())):
        raise LaunchInputError(f"--bag {bag} already exists (bag directories are never overwritten).")
    params = Path(args.params) if args.params else None
    timeout = 30.0 + 3.0 * args.steps if args.timeout is None else args.timeout
    if not (math.isfinite(timeout) and timeout > 0.0):
        raise LaunchInputError(f"--timeout must be a positive number of seconds, got {args.timeout}.")
    ready = args.ready_timeout
    if not (math.isfinite(ready) and ready > 0.0):
        raise LaunchInputError(f"--ready-timeout must be a positive number of seconds, got {ready}.")
    if not 0 <= args.seed <= 2**31 - 1:
        raise LaunchInputError(f"--seed must be in [0, 2147483647], got {args.seed}.")
    brakes = load_brakes(args.brakes) if args.brakes is not None else None
    if brakes is not None and delay is not None:
        brakes = replace(brakes, engage_delay=delay)
    sensors = load_sensors(args.sensors) if args.sensors is not None else None
    return Options(args.steps, not args.no_exo, bag, brakes, args.brake_delay, params, rtf, timeout,
                   args.json, ready, sensors, PolicyKind(args.policy), args.seed,
                   namespace_of(getattr(args, "namespace", NAMESPACE)))


def namespace_of(text: str) -> str:
    """A ROS namespace, absolute (``exo2`` -> ``/exo2``; ``/`` the root one); LaunchInputError if invalid."""
    ns = "/" + text.strip().strip("/")
    if ns != "/" and not all(NAME_TOKEN.fullmatch(t) for t in ns[1:].split("/")):
        raise LaunchInputError(f"--namespace must be a ROS namespace (tokens of letters, digits and _, not "
                               f"starting with a digit, separated by /), got {text!r}.")
    return ns


def devices(opts: Options) -> tuple[SensorProfile, BrakeProfile]:
    """The plant's sensors and brakes: the options', else the ``--params`` file's ``sensors.*`` and
    ``brakes.*`` (else ideal). The plant's other parameters are the plant's to check."""
    plant = node_parameters(opts.params, "plant")

    def table(cls: type, prefix: str) -> Any:
        return config_of(cls, {k[len(prefix):]: v for k, v in plant.items() if k.startswith(prefix)})

    brakes = opts.brakes or table(BrakeProfile, "brakes.")
    if opts.brakes is None and opts.brake_delay is not None:
        brakes = replace(brakes, engage_delay=opts.brake_delay)
    return opts.sensors or table(SensorProfile, "sensors."), brakes


def brake_policy(opts: Options) -> Policy:
    """The brake logic's policy for the plant's devices (``Policy.for_devices``, as ``exo simulate``): the
    contact logic's settings from ``--params``, a debounce of two insole samples (:data:`DEBOUNCE` at
    the ideal 1 kHz), and for ``predictive`` the brakes' timing and the walker's leg geometry."""
    sensors, brakes = devices(opts)
    request = config_of(GaitRequest, node_parameters(opts.params, "plant"))
    biped = Biped(GaitPlanner().model(request), Case.EXO)
    given = node_parameters(opts.params, "brake_logic")
    base = config_of(BrakeConfig, given)
    policy = Policy.for_devices(opts.policy, sensors, brakes, biped.l_thigh, biped.l_shin, base)
    return policy.with_contact(base) if "debounce" in given else policy  # the file's debounce wins


def node_parameters(path: Path | None, node: str) -> dict[str, Any]:
    """The parameters a ``--params-file`` gives ``node`` (``/**`` sections, then the node's own), dotted
    names flat (``exo_nodes.runtime.launch_file``, as rcl reads the file)."""
    if path is None:
        return {}
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise LaunchInputError(f"--params {path} cannot be read as YAML: {exc}".rstrip(".") + ".") from None
    if not isinstance(doc, dict):
        raise LaunchInputError(f"--params {path} is not a mapping of node names to ros__parameters.")
    out: dict[str, Any] = {}
    for key in launch_file.sections(doc, node):  # wildcards first, then the node in any namespace
        section = doc.get(key)
        if section is None:
            continue
        values = section.get("ros__parameters") if isinstance(section, dict) else None
        if not isinstance(values, dict):
            raise LaunchInputError(f"--params {path}: section {key!r} has no ros__parameters mapping.")
        out.update(launch_file.flat(values))
    return out


def namespaced(path: Path, namespace: str, out: Path) -> Path:
    """The ``--params`` file for nodes in ``namespace``, written to ``out``: a section for a node of the
    graph by its bare name (``plant:`` or ``/plant:``, which rcl matches in the root namespace only) is for
    that node in the graph's namespace (``/exo/plant:``); wildcards and other names stay as written."""
    doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    ns, nodes = ("" if namespace == "/" else namespace), set(registry.names())
    out.write_text(yaml.safe_dump({(f"{ns}/{k.strip('/')}" if isinstance(k, str) and k.strip("/") in nodes
                                    else k): v for k, v in doc.items()}, sort_keys=False), encoding="utf-8")
    return out


def config_of(config_cls: type, values: dict[str, Any]) -> Any:
    """A config table from parameter values (unknown names ignored; LaunchInputError when invalid)."""
    from exo_nodes.runtime.parameters import (  # imports rclpy: not for every `exo`
        build_config,
        to_config_value,
    )

    by_name = {leaf.name: leaf for leaf in leaves(config_cls)}
    try:
        return build_config(config_cls, {k: to_config_value(by_name[k], v) for k, v in values.items()
                                         if k in by_name})
    except ExoError as exc:
        raise LaunchInputError(f"--params: {exc}") from None


def launch_arguments(opts: Options, policy: Policy | None) -> dict[str, str]:
    """The launch file's arguments (``launch/walk.launch.yaml``) for these options."""
    args = {"steps": str(opts.steps), "exo": str(opts.exo).lower(), "real_time_factor": opts.real_time_factor,
            "namespace": opts.namespace, "bag": str(opts.bag.resolve()) if opts.bag else ""}
    if policy is not None:
        args |= {"policy": policy.kind.value, "debounce": repr(policy.contact_config.debounce)}
    for kind, profile in (("sensors", opts.sensors), ("brakes", opts.brakes)):
        if profile is not None and profile.name in profile_names(kind):  # a file's values come as -p
            args[kind] = profile.name
    return args


def parameter_text(value: Any) -> str:
    """A parameter value for ``-p name:=TEXT`` (rcl reads TEXT as YAML: strings quoted, '' included)."""
    if isinstance(value, bool):
        return str(value).lower()
    return json.dumps(value) if isinstance(value, str) else repr(value)


def node_commands(opts: Options) -> dict[str, list[str]]:
    """Each node's command line, in start order (the monitor first: it must hear the whole walk).

    The nodes, their names, namespace and parameters are the launch file's (:data:`launch_file.NAME`, read
    by ``exo_nodes.runtime.launch_file``: what ``ros2 launch exo_nodes walk.launch.yaml`` starts with the
    same arguments). Later ROS arguments win (rcl): the file's parameters and the defaults a ``--params``
    file may change come before it (the brake logic's debounce, the plant's standing time, the monitor's
    summary period), the launch's own settings after it (``use_sim_time``, ``exo``, ``steps``, ``paused``,
    the real-time factor, the devices, ``--bag``, ``autostart``).
    """
    policy = brake_policy(opts) if opts.exo else None
    graph = launch_file.read(launch_file.installed(), launch_arguments(opts, policy))

    def ros(node: launch_file.LaunchNode, defaults: list[str], own: list[str]) -> list[str]:
        given = [a for k, v in node.parameters.items() for a in ("-p", f"{k}:={parameter_text(v)}")]
        file = ["--params-file", str(opts.params)] if opts.params is not None else []
        first = [a for d in defaults for a in ("-p", d)]
        last = [a for o in ["use_sim_time:=true", *own] for a in ("-p", o)]
        return ["--ros-args", "-r", f"__node:={node.name}", "-r", f"__ns:={node.namespace}", *given, *first,
                *file, *last]

    exo = f"exo:={str(opts.exo).lower()}"
    plant = [exo, f"steps:={opts.steps}", "paused:=true", f"real_time_factor:={opts.real_time_factor}",
             f"seed:={opts.seed}"]
    if opts.sensors is not None:
        plant += [f"{leaf.name}:={leaf.default!r}" for leaf in leaves(opts.sensors, "sensors")
                  if leaf.name != "sensors.name"]
    if policy is not None and policy.uses_joints:
        plant.append("encoders:=true")
    if opts.brakes is not None:
        b = opts.brakes
        plant += [f"brakes.engage_delay:={b.engage_delay!r}", f"brakes.release_delay:={b.release_delay!r}",
                  f"brakes.jitter:={b.jitter!r}", f"brakes.holding_torque:={b.holding_torque!r}"]
    elif opts.brake_delay is not None:
        plant.append(f"brakes.engage_delay:={opts.brake_delay!r}")
    bag = [f"bag:={opts.bag.resolve()}"] if opts.bag else []
    extra: dict[str, tuple[list[str], list[str]]] = {
        "energy_monitor": (["summary_period:=0.25"], bag), "planner": ([], [exo]),
        "plant": ([f"stand_time:={STAND_TIME!r}"], plant)}
    if policy is not None:
        settings = [f"debounce:={policy.contact_config.debounce!r}"]
        if policy.uses_joints:
            own = PolicyConfig.of(policy).predictive
            settings += [f"{leaf.name}:={leaf.default!r}" for leaf in leaves(own, "predictive")]
        extra["brake_logic"] = (settings, [f"policy:={policy.kind.value}", "autostart:=true"])
    commands = {}
    for node in graph:
        if node.package != registry.PACKAGE or node.name not in extra:
            raise LaunchInputError(f"{launch_file.installed()}: a node exo launch does not know: "
                                   f"{node.package}/{node.executable} as {node.name}.")
        commands[node.name] = [sys.executable, "-m", registry.lookup(node.executable).qualified_module,
                               *ros(node, *extra[node.name])]
    return commands


def pick_domain() -> int:
    """``ROS_DOMAIN_ID`` if set, else a free one of :data:`DOMAINS` (held by a lock file while we run)."""
    if os.environ.get("ROS_DOMAIN_ID"):
        return int(os.environ["ROS_DOMAIN_ID"])
    return free_domain(DOMAINS, "exo-launch-domain")


# ------------------------------------------------------------------------------------------ watching


@dataclass
class Seen:
    """What this command heard from the graph (filled by the watcher's callbacks)."""

    energies: list[dict[str, float]] = field(default_factory=list)
    plant_steps: dict[int, dict[str, str]] = field(default_factory=dict)  # step number -> values
    monitor: dict[str, str] = field(default_factory=dict)  # the monitor's latest summary values
    monitor_message: str = ""
    fall: str | None = None
    fall_time: float | None = None  # s of simulated time (the plant's fall event)
    plant_summary: str = ""
    brake_faults: list[str] = field(default_factory=list)  # "<fault> at <t> s: <reason>", restarts excluded
    startup: dict[str, float] = field(default_factory=dict)  # node -> s from its start to its "ready"


class Watcher:
    """An rclpy context of this process: ``exo/energy`` and ``/diagnostics`` in, the plant's unpause out."""

    def __init__(self, namespace: str = NAMESPACE) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.signals import SignalHandlerOptions
        from std_msgs.msg import Float64MultiArray

        from exo_nodes.interfaces import brake as bi
        from exo_nodes.interfaces import walk as wi
        from exo_nodes.runtime.lifecycle import spin_in_background

        self.seen = Seen()
        self.lock = threading.Lock()
        self.context = Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node("exo_launch", namespace=namespace, context=self.context)
        self.ns = "" if namespace == "/" else namespace
        self.energy = self.node.create_subscription(Float64MultiArray, wi.ENERGY_TOPIC, self.on_energy,
                                                    wi.EVENT_QOS)
        self.node.create_subscription(DiagnosticArray, bi.DIAGNOSTICS_TOPIC, self.on_diagnostics,
                                      bi.DIAGNOSTICS_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = spin_in_background(self.executor, "exo-launch-spin")

    def on_energy(self, msg: Any) -> None:
        from exo_nodes.nodes.energy_monitor import energy_of

        with self.lock:
            self.seen.energies.append(energy_of(msg))

    def on_diagnostics(self, msg: Any) -> None:
        from exo_nodes.interfaces.brake import status_values

        with self.lock:
            s = self.seen
            for status in msg.status:
                who, _, kind = status.name.partition(": ")
                values = status_values(status)
                if who.endswith("brake_logic") and kind == "event" and values.get("fault") not in (
                        None, "none", "restart"):
                    t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
                    s.brake_faults.append(f"{values['fault']} at {t:.3f} s: {status.message}")
                elif who.endswith("energy_monitor") and kind == "summary":
                    s.monitor, s.monitor_message = values, status.message
                elif who.endswith("plant"):
                    if kind == "step":
                        s.plant_steps[int(float(values["step"]))] = values
                    elif kind == "event" and values.get("kind") == "fall" and s.fall is None:
                        s.fall, s.fall_time = status.message, float(values["time"])
                    elif kind == "summary":
                        s.plant_summary = status.message
                        if values.get("fallen") and s.fall is None:
                            s.fall = values["fallen"]

    def inputs_matched(self) -> bool:
        """The monitor hears the plant (joint states, double supports) and we hear the monitor."""
        with self.lock:
            m = self.seen.monitor
            heard = all(int(m.get(f"publishers.{self.ns}/{t}", "0")) >= 1
                        for t in ("joint_states", "double_support"))
        return heard and self.energy.get_publisher_count() >= 1

    def matching(self) -> str:
        """What has matched so far, for a give-up message."""
        with self.lock:
            m = dict(self.seen.monitor)
        heard = ", ".join(f"{self.ns}/{t} from {m.get(f'publishers.{self.ns}/{t}', '?')}"
                          for t in ("joint_states", "double_support"))
        return (f"the energy monitor hears {heard} publishers" if m else "no summary from the energy monitor"
                ) + f"; this command hears {self.energy.get_publisher_count()} on {self.energy.topic_name}"

    def unpause(self, node: str = "plant", timeout: float = 10.0) -> str | None:
        """``paused:=false`` on ``node`` (relative to the namespace); None on success, else why not."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        node = f"{self.ns}/{node}"
        client = self.node.create_client(SetParameters, f"{node}/set_parameters")
        if not client.wait_for_service(timeout_sec=timeout):
            return f"no parameter service {node}/set_parameters"
        future = client.call_async(SetParameters.Request(parameters=[Parameter("paused", value=False)
                                                                     .to_parameter_msg()]))
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        if not future.done():
            return f"{node} did not answer the unpause"
        result = future.result().results[0]
        return None if result.successful else f"{node} refused to start: {result.reason}"

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.thread.join(5.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


# ----------------------------------------------------------------------------------------- processes


def start(commands: dict[str, list[str]], env: dict[str, str], log_dir: Path) -> dict[str, Child]:
    """Start the nodes, each in a session of its own (a Ctrl-C reaches this command only, which stops them
    in order: the monitor last, so the bag gets everything) and with SIGTERM when this command dies (no
    node outlives a killed launch; started before this process has threads).

    The monitor keeps the default priority: niced (tried: +5) it fell behind the plant under load and lost
    joint states from the plant's 100-deep writer history."""
    return {name: spawn(argv, name, log_dir, env=env, own_session=True, die_with_parent=True)
            for name, argv in commands.items()}


class _Interrupt:
    """SIGINT or SIGTERM to this command. The first raises KeyboardInterrupt: the nodes are stopped in order,
    the monitor last (its bag ends complete and indexed), exit status 130. A repeat within
    :data:`~exo_nodes.runtime.processes.REPEAT_WINDOW` s (1 s) of the first is the same request (Ctrl-C
    pressed twice, a CI's SIGTERM then SIGINT) and is ignored; a later one leaves at once, status 130,
    without waiting for the nodes: each gets its parent-death SIGTERM and ends on its own, a node already
    stopping with its cleanup (``exo_nodes.runtime.lifecycle``)."""

    def __init__(self) -> None:
        self.first = 0.0  # time.monotonic() at the first signal (0: none yet)

    def __call__(self, signum: int, frame: Any) -> None:
        now = time.monotonic()
        if not self.first:
            self.first = now
            raise KeyboardInterrupt
        if now - self.first < REPEAT_WINDOW:
            return
        name = signal.Signals(signum).name
        os.write(2, f"exo launch: {name} again {now - self.first:.1f} s after the first: leaving now; the "
                 "nodes end on their own (SIGTERM at this process's exit)\n".encode())
        os._exit(130)


def stop_all(procs: list[Child]) -> list[str]:
    """SIGINT to all at once, then SIGTERM, then SIGKILL to the stragglers; returns what went wrong."""
    reports = stop(procs, [(signal.SIGINT, STOP_TIMEOUT), (signal.SIGTERM, STOP_TIMEOUT),
                           (signal.SIGKILL, STOP_TIMEOUT)])
    problems = [f"{r.name} ignored {r.signals[k - 1]}" for k in (1, 2) for r in reports if len(r.signals) > k]
    return problems + [f"{r.name} exited with status {r.returncode}" for r in reports
                       if r.returncode not in (0, None)]


def wait_started(procs: dict[str, Child], stall: float, say: Callable[..., None]) -> dict[str, float]:
    """Wait until every node has logged that it is ready, showing each status line it logs (``say``);
    returns the seconds each took. NodeExited if one exits, StartFailed (naming the node and why) if one
    makes no progress for ``stall`` s or is not ready after :data:`READY_LIMIT` s
    (``exo_nodes.runtime.startup.StartWatch``)."""
    from exo_nodes.runtime.startup import StartWatch

    watch = StartWatch(procs, stall=stall, limit=READY_LIMIT)
    while True:
        for name, status in watch.poll():
            say(f"exo launch: {name}: {status}")
        if watch.all_ready():
            return watch.ready_after()
        for name, p in procs.items():
            if p.popen.poll() is not None:
                raise NodeExited(p, f" while starting (last status: {watch.nodes[name].status})")
        why = watch.problem()
        if why is not None:
            raise StartFailed(why)
        time.sleep(0.1)


class StartFailed(TimeoutError):
    """A node did not get ready (the message names it and says why)."""


def wait_until(predicate: Callable[[], Any], deadline: float, procs: dict[str, Child]) -> Any:
    """Poll ``predicate`` until truthy (returned) or the deadline (None); RuntimeError if a node exits."""
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        for p in procs.values():
            if p.popen.poll() is not None:
                raise NodeExited(p)
        time.sleep(0.02)
    return None


class NodeExited(RuntimeError):
    """A node process ended before it was stopped (``when``: appended to the message)."""

    def __init__(self, proc: Child, when: str = "") -> None:
        super().__init__(f"{proc.name} exited with status {proc.popen.returncode}{when}")
        self.proc = proc


# ------------------------------------------------------------------------------------------- report


@dataclass(frozen=True)
class Reference:
    """The walks this run is compared with: the plans (the paper's instantaneous brake timing) of both
    walkers, and the other walker's closed loop (``exo_core.sim.closed_loop.simulate``, the same steps)."""

    other: str  # "alone" or "exo"
    W_other: float  # mean W per step of the other walker's closed loop, J
    fallen_other: str | None
    W_planned: float  # this walker's plan, J per step
    W_planned_other: float


def reference(opts: Options) -> Reference:
    """The plans and the other walker's closed loop for the gait and plant of the run (``--params``)."""
    plant_values = node_parameters(opts.params, "plant")
    request = config_of(GaitRequest, plant_values)
    sensors, brakes = devices(opts)
    plant_cfg = config_of(PlantConfig, {"stand_time": STAND_TIME, **plant_values})  # as node_commands
    plant_cfg = replace(plant_cfg, brakes=brakes, seed=opts.seed)
    planner = GaitPlanner()
    _, mine = planner.solve(replace(request, exo=opts.exo), plant_cfg.friction)
    solver, plan = planner.solve(replace(request, exo=not opts.exo), plant_cfg.friction)
    duration = plant_cfg.stand_time + 3.0 * opts.steps * request.step_duration + 5.0
    loop = LoopConfig(steps=opts.steps, duration=duration, seed=opts.seed)
    result = simulate(solver, plan, plant_cfg, config=loop, sensors=sensors, policy=brake_policy(opts))
    return Reference(plan.case.value, result.mean("W"), result.fallen, mine.W, plan.W)


def cmd_launch(args: argparse.Namespace) -> int:
    """``exo launch`` (module docstring)."""
    opts = options_of(args)
    for node in ("plant", "planner", "brake_logic", "energy_monitor"):
        node_parameters(opts.params, node)  # a bad file is exit 2 before anything starts
    request = config_of(GaitRequest, node_parameters(opts.params, "plant"))
    domain = pick_domain()
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_STATIC_PEERS", None)
    os.environ.setdefault("HOME", tempfile.mkdtemp(prefix="exo-launch-home-"))
    os.environ["PYTHONUNBUFFERED"] = "1"
    env = node_env()
    log_dir = Path(tempfile.mkdtemp(prefix="exo-launch-"))
    if opts.params is not None:
        opts = replace(opts, params=namespaced(opts.params, opts.namespace, log_dir / "params.yaml"))
    case = "exo" if opts.exo else "alone"
    say = (lambda *a, **k: None) if opts.json else print
    say(f"exo launch: {case}, {opts.steps} steps at L = {request.step_length:g} m, T = "
        f"{request.step_duration:g} s, real-time factor {opts.real_time_factor}; ROS domain {domain}; "
        f"node logs in {log_dir}")
    if opts.exo:
        policy = brake_policy(opts)
        say(f"brake logic: {policy.kind.value} policy, debounce {policy.contact_config.debounce:g} s "
            f"(two insole samples); sensors {devices(opts)[0].name}, brakes {devices(opts)[1].name}")
    handler = _Interrupt()  # SIGINT too, unless ignored (a background job of a non-interactive shell)
    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)
                if s == signal.SIGTERM or signal.getsignal(s) is signal.default_int_handler}
    try:
        procs = start(node_commands(opts), env, log_dir)
        return run(opts, procs, log_dir)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def node_env() -> dict[str, str]:
    """The nodes' environment: this process's, with the log format the start-up watch reads, and the same
    copy of ``exo_nodes`` (and so the same Numba cache) as this command, whatever the working directory
    (``exo_nodes.runtime.startup.node_environment``)."""
    import site

    import exo_nodes
    from exo_nodes.runtime.startup import node_environment

    root = str(Path(exo_nodes.__file__).resolve().parents[1])
    sites = [str(Path(d).resolve()) for d in [*site.getsitepackages(), site.getusersitepackages()]]
    return node_environment(os.environ, root, sites)


def run(opts: Options, procs: dict[str, Child], log_dir: Path) -> int:
    """Watch the started nodes through the walk, stop them, report (module docstring)."""
    try:
        watcher = Watcher(opts.namespace)
    except BaseException:
        stop_all(list(procs.values()))
        raise
    order = [procs[n] for n in ("plant", "brake_logic", "planner") if n in procs]
    outcome, why = "ok", ""
    t0 = time.monotonic()
    say = (lambda *a, **k: None) if opts.json else print
    try:
        try:
            watcher.seen.startup = wait_started(procs, opts.ready_timeout, say)
            say(f"exo launch: every node ready after {time.monotonic() - t0:.1f} s; waiting for discovery")
            if not wait_until(watcher.inputs_matched, time.monotonic() + DISCOVERY_TIMEOUT, procs):
                raise TimeoutError(f"every node was ready, but the graph did not match within "
                                   f"{DISCOVERY_TIMEOUT:g} s: {watcher.matching()}")
            time.sleep(0.5)  # the recorder's discovery of the remaining topics (one period = 0.25 s)
            problem = watcher.unpause()
            if problem:
                raise TimeoutError(problem)
            t_walk = time.monotonic()

            def walked() -> bool:
                with watcher.lock:
                    return len(watcher.seen.energies) >= opts.steps or watcher.seen.fall is not None
            if not wait_until(walked, t_walk + opts.timeout, procs):
                outcome, why = "timeout", f"no {opts.steps} steps within {opts.timeout:g} s of wall time"
            elif watcher.seen.fall is not None:
                outcome, why = "fell", watcher.seen.fall
                time.sleep(0.5)  # the fall's last messages reach the recorder
            wall = time.monotonic() - t_walk
        except NodeExited as exc:
            outcome, why = "node", f"{exc}:\n{exc.proc.tail()}"
            wall = time.monotonic() - t0
            if exc.proc.popen.returncode == 2:
                outcome = "input"
        except TimeoutError as exc:
            outcome, why, wall = "node", str(exc), time.monotonic() - t0
        problems = stop_all(order)
        problems += stop_all([procs["energy_monitor"]])
        problems = [p for p in problems if not why.startswith(p)]  # a node's exit already is the reason
    except KeyboardInterrupt:
        stop_all(order)
        stop_all([procs["energy_monitor"]])
        watcher.close()
        print("exo launch: interrupted; the nodes were stopped", file=sys.stderr)
        return 130
    watcher.close()
    return report(opts, watcher.seen, outcome, why, wall, problems, log_dir)


def _economy(exo: float, alone: float) -> float:
    return (alone - exo) / alone


def report(opts: Options, seen: Seen, outcome: str, why: str, wall: float, problems: list[str],
           log_dir: Path) -> int:
    """Print the result (table or JSON) and return the exit status."""
    rows = []
    for e in seen.energies[:opts.steps]:
        n = int(e["step"])
        w_plant = float(seen.plant_steps.get(n, {}).get("W", math.nan))
        rows.append({"step": n, "W_ss": e["W_ss"], "W_ds": e["W_ds"], "W": e["W"], "W_plant": w_plant,
                     "relative_difference": (e["W"] - w_plant) / w_plant, "t_start": e["t_start"],
                     "t_end": e["t_end"]})
    mean = sum(r["W"] for r in rows) / len(rows) if rows else math.nan
    ref = reference(opts) if rows and outcome == "ok" else None
    monitor = {k: v for k, v in seen.monitor.items() if not k.startswith("publishers.")}
    doc: dict[str, Any] = {"case": "exo" if opts.exo else "alone", "outcome": outcome, "reason": why or None,
                           "fell_at": seen.fall_time if outcome == "fell" else None, "steps": rows,
                           "W_mean": _num(mean), "wall_time": wall, "problems": problems,
                           "brake_faults": seen.brake_faults, "startup": seen.startup,
                           "monitor": monitor, "bag": str(opts.bag) if opts.bag else None,
                           "logs": str(log_dir)}
    if ref is not None:
        mine, other = (mean, ref.W_other), (ref.W_planned, ref.W_planned_other)
        walked, planned = (mine, other) if opts.exo else (mine[::-1], other[::-1])
        doc.update(W_planned=ref.W_planned, economy=_economy(*walked), economy_planned=_economy(*planned),
                   other={"case": ref.other, "W_mean": _num(ref.W_other), "W_planned": ref.W_planned_other,
                          "fallen": ref.fallen_other, "source": "exo_core.sim.closed_loop.simulate"})
    if opts.json:
        print(json.dumps(doc))
    else:
        print_table(doc, seen.monitor_message)
    for p in problems:
        print(f"exo launch: {p}", file=sys.stderr)
    if outcome == "fell":
        print(f"exo launch: the walker fell after {len(rows)} steps: {why}", file=sys.stderr)
        return 1
    if outcome in ("node", "timeout", "input"):
        print(f"exo launch: {why}\n(node logs in {log_dir})", file=sys.stderr)
        return 2 if outcome == "input" else 1
    return 1 if problems else 0


def print_table(doc: dict[str, Any], monitor: str) -> None:
    """The human-readable report of :func:`report`."""
    rows = doc["steps"]
    if rows:
        print(f"{'step':>4} {'W_ss [J]':>10} {'W_ds [J]':>10} {'W [J]':>10} {'plant W [J]':>12} {'diff':>9}")
    for r in rows:
        print(f"{r['step']:4d} {r['W_ss']:10.3f} {r['W_ds']:10.3f} {r['W']:10.3f} {r['W_plant']:12.3f} "
              f"{r['relative_difference']:+9.1e}")
    if rows:
        print(f"mean W {doc['W_mean']:.2f} J per step over {len(rows)} steps ({doc['wall_time']:.1f} s "
              f"of wall time); monitor: {monitor or 'no summary'}")
    if "other" in doc:
        o = doc["other"]
        print(f"planned (the paper's instantaneous brake timing): W {doc['W_planned']:.2f} J per step; "
              f"walked: {100 * (doc['W_mean'] / doc['W_planned'] - 1):+.1f} %")
        print(f"{o['case']} (exo_core.sim.closed_loop.simulate, same walk): "
              f"mean W {o['W_mean']:.2f} J per step"
              + (f" (fell: {o['fallen']})" if o["fallen"] else "") + f"; planned {o['W_planned']:.2f} J")
        print(f"economy (W_alone - W_exo) / W_alone: {100 * doc['economy']:.1f} % walked, "
              f"{100 * doc['economy_planned']:.1f} % planned")
    for fault in doc["brake_faults"]:
        print(f"brake logic fault: {fault}")
    if doc["outcome"] == "fell":
        print(f"FELL after {len(rows)} steps: {doc['reason']}")
    if any(f.startswith("stale") for f in doc["brake_faults"]):
        print("(stale contacts in a simulation mean the host starved the brake logic of CPU: the run was "
              "disturbed; retry on a quieter machine or with a lower --real-time-factor)")
    if doc["bag"]:
        print(f"bag: {doc['bag']}")


def _num(x: float) -> float | None:
    return None if not math.isfinite(x) else x
