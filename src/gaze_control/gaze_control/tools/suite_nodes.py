"""The suite's nodes: which there are, their ROS arguments, and the one builder of them in one process.

`gaze-bringup` starts each entry as its own process with `ros_arguments`; `node_factories` builds
the same nodes with the same arguments in this process (`gaze-bringup --in-process`, the
experiments' --in-process runs, the tests' in-process loop), after `find_driver` found no driver
of the head running on the domain already (two lockstep suites on one domain hold each other's
ticks for good: each driver counts the other's controller as a second commander).
"""

from __future__ import annotations

import importlib
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path

from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from gaze_msgs_py.contract import DEFAULT_NAMESPACE, JOINT_STATES, topic
from gaze_msgs_py.errors import GazeError
from gaze_msgs_py.runtime import NodeFactory
from gaze_sim.schema import load_values

NodeOverrides = Mapping[str, Sequence[Parameter]]  # node name -> parameters that override every file


@dataclass(frozen=True)
class NodeEntry:
    """One node of the suite: its name, the module that runs it alone, its Node class."""

    name: str
    module: str  # runs alone as `python -m module`
    factory: str  # the Node class in that module
    uses_sim_time: bool = True
    has_lockstep: bool = True  # the node waits for its inputs of each sample in lockstep

    def load(self) -> NodeFactory:
        """The Node class."""
        return getattr(importlib.import_module(self.module), self.factory)


DRIVER = "gaze_sim"
# In start order: the driver first (it owns the clock), so it also stops last.
SUITE: tuple[NodeEntry, ...] = (
    NodeEntry("gaze_sim", "gaze_sim.node", "GazeSim", uses_sim_time=False),
    NodeEntry("parameter_estimator", "gaze_control.nodes.parameter_estimator_node", "ParameterEstimatorNode",
              has_lockstep=False),
    NodeEntry("state_estimator", "gaze_control.nodes.state_estimator_node", "StateEstimatorNode"),
    NodeEntry("gaze_controller", "gaze_control.nodes.controller_node", "GazeController"),
    NodeEntry("gaze_vision", "gaze_control.nodes.vision_targets_node", "VisionTargets", has_lockstep=False),
)


def ros_arguments(entry: NodeEntry, params: Sequence[Path], lockstep: bool,
                  namespace: str = DEFAULT_NAMESPACE) -> list[str]:
    """`--ros-args`: the head's namespace, the parameter files in order (later ones override), sim time, lockstep.

    The namespace as any ROS node takes it (`-r __ns:=`), so the command line is the stock one; sim
    time and lockstep where the node takes them.
    """
    arguments = ["--ros-args", "-r", f"__ns:={namespace}"]
    for path in params:
        arguments += ["--params-file", str(path)]
    if entry.uses_sim_time:
        arguments += ["-p", "use_sim_time:=true"]
    if entry.has_lockstep and lockstep:
        arguments += ["-p", "lockstep:=true"]
    return arguments


def node_factories(params: Sequence[Path], *, lockstep: bool, overrides: NodeOverrides | None = None,
                   entries: Sequence[NodeEntry] = SUITE, namespace: str = DEFAULT_NAMESPACE,
                   tick_group: object | None = None) -> list[NodeFactory]:
    """One factory per entry, in start order; each takes the Node's keyword arguments (e.g. `context`).

    `tick_group` (gaze_sim.tick_group.TickGroup) puts the driver on the clock it shares with other heads.
    """
    overrides = overrides or {}
    return [partial(entry.load(), cli_args=ros_arguments(entry, params, lockstep, namespace),
                    parameter_overrides=list(overrides.get(entry.name, ())),
                    **({"tick_group": tick_group} if tick_group is not None and entry.name == DRIVER else {}))
            for entry in entries]


def in_process_nodes(context: Context, params: Sequence[Path], *, lockstep: bool = True,
                     overrides: NodeOverrides | None = None, namespace: str = DEFAULT_NAMESPACE,
                     tick_group: object | None = None) -> dict[str, Node]:
    """Every node of the suite in `context`, in the head's `namespace`, by name in start order.

    The look for a running driver goes on while the nodes' modules are imported (1.6 s of a fresh
    process here): not while any node of the suite exists, which the running suite would see (a
    second controller is a second commander: its driver holds 0 A).
    """
    look = DriverLook(context, float(load_values(*params)["driver_check_time"]), namespace)
    factories = node_factories(params, lockstep=lockstep, overrides=overrides, namespace=namespace,
                               tick_group=tick_group)
    look.refuse()
    return {entry.name: factory(context=context) for entry, factory in zip(SUITE, factories, strict=True)}


class DriverLook:
    """refuse_a_second_driver's look, in a thread of its own from its start on, so that other work overlaps it."""

    def __init__(self, context: Context, check_time: float, namespace: str = DEFAULT_NAMESPACE) -> None:
        self._error: GazeError | None = None

        def look() -> None:
            try:
                refuse_a_second_driver(context, check_time, namespace)
            except GazeError as error:
                self._error = error

        self._thread = threading.Thread(target=look, name="gaze_driver_look", daemon=True)
        self._thread.start()

    def done(self) -> bool:
        """Whether the look is over."""
        return not self._thread.is_alive()

    def refuse(self) -> None:
        """Once the look is over: GazeError naming the domain and topic if it found a driver."""
        self._thread.join()
        if self._error is not None:
            raise self._error


def refuse_a_second_driver(context: Context, check_time: float, namespace: str = DEFAULT_NAMESPACE) -> None:
    """GazeError naming the domain and topic if a driver of the head in `namespace` runs already.

    Looked for over `check_time` s, the driver's `driver_check_time` (0: not at all), as the
    driver itself looks once it runs.
    """
    if check_time > 0 and (driver := find_driver(context, namespace, check_time)) is not None:
        raise GazeError(f"a driver runs already on ROS_DOMAIN_ID {context.get_domain_id()} ({driver} publishes "
                        f"{topic(JOINT_STATES, namespace)}): not starting a second one")


def find_driver(context: Context, namespace: str = DEFAULT_NAMESPACE, timeout: float = 2.0) -> str | None:
    """The node already publishing the joint states of the head in `namespace` on the domain of `context`, if any.

    Discovery takes a moment: the graph is watched for `timeout` s (it fills in without spinning).
    """
    node = Node("gaze_driver_probe", context=context)
    try:
        deadline = time.monotonic() + timeout
        found = False
        while time.monotonic() < deadline:
            publishers = node.get_publishers_info_by_topic(topic(JOINT_STATES, namespace))
            if publishers and not publishers[0].node_name.startswith("_NODE_NAME_UNKNOWN"):
                return f"{publishers[0].node_namespace.rstrip('/')}/{publishers[0].node_name}"
            if publishers and not found:  # its node's name is discovered a moment later: a second more for it
                found, deadline = True, time.monotonic() + 1.0
            time.sleep(0.05)
        return "a node" if found else None
    finally:
        node.destroy_node()
