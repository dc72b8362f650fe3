"""`gaze-target` into a live subscriber, and `gaze-estimate` on a bag of the real simulator."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from gaze_control.io.bags import BagRecorder
from gaze_msgs_py import contract
from gaze_msgs_py.runtime import make_executor
from gaze_sim.node import GazeSim
from gaze_sim.schema import load_axis_configs

from conftest import CONFIG
from rostest_helpers import Commander, spin_until

BIN = Path(sys.executable).parent


def test_gaze_target_delivers_one_target_in_radians(ros_context: Context, child_env: dict[str, str]) -> None:
    listener = Node("controller_stand_in", context=ros_context, namespace=contract.DEFAULT_NAMESPACE)
    received: list[JointState] = []
    listener.create_subscription(JointState, contract.GAZE_TARGET, received.append, contract.TARGET_QOS)
    executor = make_executor("events", ros_context)
    executor.add_node(listener)
    sender = subprocess.Popen([str(BIN / "gaze-target"), "--pan", "10", "--tilt", "-5", "--pan-rate", "20",
                               "--wait", "20"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=child_env)
    try:
        spin_until(executor, lambda: bool(received), timeout=25.0)
        stdout, stderr = sender.communicate(timeout=20)
    finally:
        sender.kill()
        executor.shutdown()
        listener.destroy_node()
    assert sender.returncode == 0, stderr
    assert "to 1 subscriber(s)" in stdout
    assert len(received) == 1
    target = received[0]
    assert list(target.name) == ["pan", "tilt"]
    assert list(target.position) == pytest.approx([0.17453292519943295, -0.08726646259971647], abs=1e-15)
    assert list(target.velocity) == pytest.approx([0.3490658503988659, 0.0], abs=1e-15)


def test_gaze_target_says_so_when_nobody_listens(child_env: dict[str, str]) -> None:
    result = subprocess.run([str(BIN / "gaze-target"), "--pan", "1", "--wait", "0.3"],
                            capture_output=True, text=True, env=child_env, timeout=30)
    assert result.returncode == 1
    assert "nobody subscribes /head/gaze_target (waited 0.3 s)" in result.stderr and "Traceback" not in result.stderr


def saccades(t: float, states: dict) -> dict:
    """Bang-bang between +-0.4 rad: the square-wave currents of saccades excite every parameter."""
    target = 0.4 if (t % 0.4) < 0.2 else -0.4
    return {joint: (10.0 if s.position < target else -10.0) for joint, s in states.items()}


def record_simulator(context: Context, bag: Path, samples: int) -> None:
    sim = GazeSim(context=context, cli_args=["--ros-args", "--params-file", str(CONFIG / "head_3c.yaml")],
                  parameter_overrides=[Parameter("lockstep", value=True)])
    commander = Commander(context, saccades)
    recorder_node = Node("recorder", context=context, namespace=contract.DEFAULT_NAMESPACE)
    executor = make_executor("events", context)
    try:
        with BagRecorder(recorder_node, bag, topics=[contract.JOINT_STATES, contract.CURRENT_COMMAND]) as recorder:
            for node in (sim, commander.node, recorder_node):
                executor.add_node(node)
            states = contract.topic(contract.JOINT_STATES)
            spin_until(executor, lambda: recorder.counts[states] >= samples, timeout=60.0)
    finally:
        executor.shutdown()
        for node in (sim, commander.node, recorder_node):
            node.destroy_node()


def final_estimates(output: str) -> dict[str, tuple[float, ...]]:
    table = output.split("final estimates after")[1].splitlines()[2:]
    return {row.split()[1]: tuple(float(value) for value in row.split()[2:7]) for row in table if row.strip()}


def test_gaze_estimate_finds_the_true_plant_in_2_s_of_a_recorded_simulator(
        ros_context: Context, tmp_path: Path) -> None:
    bag = tmp_path / "saccades"
    record_simulator(ros_context, bag, samples=2000)
    result = subprocess.run([str(BIN / "gaze-estimate"), str(bag), "--params", str(CONFIG / "suite.yaml")],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert "final estimates after 2000 samples" in result.stdout
    estimates = final_estimates(result.stdout)
    for joint, config in load_axis_configs(CONFIG / "head_3c.yaml").items():
        p = config.plant
        inertia, viscous, spring, coulomb, unbalance = estimates[joint]
        assert inertia == pytest.approx(p.inertia, rel=0.03), (joint, estimates[joint])
        assert viscous == pytest.approx(p.viscous_friction, abs=0.005), (joint, estimates[joint])
        assert spring == pytest.approx(p.spring, abs=0.02), (joint, estimates[joint])
        assert coulomb == pytest.approx(p.coulomb_friction, abs=0.01), (joint, estimates[joint])
        assert unbalance == pytest.approx(p.unbalance_torque, abs=0.01), (joint, estimates[joint])


def test_every_target_sent_reaches_the_recorder_too(ros_context, child_env, tmp_path: Path) -> None:  # noqa: ANN001
    """Issue 10 item 7: five targets sent while a recorder runs are five targets in the bag."""
    import signal

    from gaze_control.io.bags import read_ros_messages

    listener = Node("controller_stand_in", context=ros_context, namespace=contract.DEFAULT_NAMESPACE)
    received: list[JointState] = []
    listener.create_subscription(JointState, contract.GAZE_TARGET, received.append, contract.TARGET_QOS)
    executor = make_executor("events", ros_context)
    executor.add_node(listener)
    bag = tmp_path / "session"
    recorder = subprocess.Popen([str(BIN / "gaze-bag"), "record", "--out", str(bag), "--topics", contract.GAZE_TARGET],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=child_env)
    try:
        spin_until(executor, lambda: listener.count_subscribers(contract.GAZE_TARGET) >= 2, timeout=25.0)
        for k in range(5):
            sent = subprocess.run([str(BIN / "gaze-target"), "--pan", str(k), "--wait", "20", "--readers", "2"],
                                  capture_output=True, text=True, env=child_env, timeout=60)
            assert sent.returncode == 0, sent.stderr
            assert "to 2 subscriber(s)" in sent.stdout
        spin_until(executor, lambda: len(received) == 5, timeout=10.0)
        recorder.send_signal(signal.SIGINT)
        stdout, stderr = recorder.communicate(timeout=30)
    finally:
        recorder.kill()
        executor.shutdown()
        listener.destroy_node()
    assert recorder.returncode == 0, stderr
    recorded = [msg for topic, _, msg in read_ros_messages(bag) if topic == contract.topic(contract.GAZE_TARGET)]
    assert [round(math.degrees(m.position[0])) for m in recorded] == [0, 1, 2, 3, 4]
