"""Gaze events of the controller in the full lockstep loop.

One saccade_started and one saccade_done per saccade, with the settle time of the saccade
analysis; gaze_settled true between saccades.
"""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from gaze_control.io.bags import read_ros_messages
from gaze_control.io.target_script import TargetScript, TargetStep, saccade_script
from gaze_control.tools import experiments
from gaze_control.tools.config_files import config_file
from gaze_msgs_py import contract, vision_contract
from gaze_msgs_py.contract import GazeTarget
from gaze_sim.schema import load_axis_configs

from closed_loop import InProcessHead, saccade_rows
from conftest import CONFIG

PARAMS = [CONFIG / "suite.yaml", CONFIG / "head_3c.yaml"]


class EventListener(Node):
    """Every gaze event and settled flag; a joint-states reader so the simulator waits for it."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("gaze_event_listener", namespace=contract.DEFAULT_NAMESPACE, **kwargs)
        self.events: list[vision_contract.GazeEventRecord] = []
        self.settled: list[tuple[int, bool]] = []  # (last sample seen, value)
        self._last_ns = 0
        self.create_subscription(DiagnosticArray, contract.GAZE_EVENTS,
                                 lambda m: self.events.extend(vision_contract.parse_gaze_events(m)),
                                 contract.EVENTS_QOS)
        self.create_subscription(Bool, contract.GAZE_SETTLED, lambda m: self.settled.append((self._last_ns, m.data)),
                                 contract.LATCHED_QOS)
        self.create_subscription(JointState, contract.JOINT_STATES, self._on_sample, contract.LOOP_QOS)

    def _on_sample(self, msg: JointState) -> None:
        self._last_ns = contract.stamp_to_ns(msg.header.stamp)

    def of_kind(self, kind: str, joint: str = "pan") -> list[vision_contract.GazeEventRecord]:
        return [e for e in self.events if e.kind == kind and e.joint == joint]


def test_every_saccade_has_one_start_and_one_done_with_the_reports_settle_time(ros_context) -> None:  # noqa: ANN001
    saccades = saccade_script("pan", [math.radians(a) for a in (10.0, 20.0)], start=0.1, dwell=0.4)
    script = TargetScript((*saccades.steps, TargetStep(saccades.duration, {"pan": GazeTarget(0.0)})),
                          saccades.duration + 0.4)
    listener = EventListener(context=ros_context)
    head = InProcessHead(ros_context, PARAMS, script, extra_readers=1)  # the listener
    head.executor.add_node(listener)
    try:
        recording = head.run()
    finally:
        head.close()
        listener.destroy_node()
    pan = load_axis_configs(CONFIG / "head_3c.yaml")["pan"]
    rows = saccade_rows(recording, script, "pan", pan)
    started, done = listener.of_kind("saccade_started"), listener.of_kind("saccade_done")
    assert len(rows) == 4  # the saccades between -A and +A: -10 -> +10 -> -10, -20 -> +20 -> -20
    assert [round(e.stamp_ns * 1e-6) for e in started] == [round(s.time * 1e3) for s in script.steps]
    assert len(done) == len(started)
    for row in rows:
        (event,) = [e for e in done if abs(e.stamp_ns * 1e-9 - row.time - row.settle_ms * 1e-3) < 0.02]
        # the same sample (settle times are whole samples; the two sums differ in the last bit)
        assert abs(event.number("settle_time") * 1e3 - row.settle_ms) < 1e-6, row
        assert math.isclose(math.degrees(event.number("overshoot")), row.overshoot_deg, abs_tol=0.01), row
    for event in started[1:]:
        assert 0.05 < event.number("minimum_time") < 0.2  # of the estimates of the moment
    assert listener.settled[-1][1] is True
    assert [value for _, value in listener.settled] == [True, False] * len(started) + [True]


def test_gaze_experiment_saccades_records_the_events_with_the_reports_settle_times(
        domain_id: int, tmp_path, monkeypatch) -> None:  # noqa: ANN001
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_id))
    params = [config_file("suite.yaml"), config_file("head_3c.yaml")]
    (report,) = experiments.run_all("saccades", params, [math.radians(10.0)], ["hybrid"],
                                    tmp_path / "bags", tmp_path / "out", in_process=True)
    events = [e for m in read_ros_messages(report.bag, [contract.topic(contract.GAZE_EVENTS)])
              for e in vision_contract.parse_gaze_events(m.message)]
    pan = [e for e in events if e.joint == "pan"]
    started = [e for e in pan if e.kind == "saccade_started"]
    done = [e for e in pan if e.kind == "saccade_done"]
    run = experiments.plan("saccades", params, [math.radians(10.0)], ["hybrid"], None)[0]
    moves = [s for s in run.script.steps if "pan" in s.targets]
    assert [round(e.stamp_ns * 1e-6) for e in started] == [round(s.time * 1e3) for s in moves]
    assert len(done) == len(started)  # every one settled before the next
    assert len(report.saccades) == 2
    for saccade in report.saccades:
        (start,) = [e for e in started if round(e.stamp_ns * 1e-6) == round(saccade.time * 1e3)]
        (end,) = [e for e in done if start.stamp_ns < e.stamp_ns < start.stamp_ns + 0.4e9]
        assert abs(end.number("settle_time") * 1e3 - saccade.settle_ms) < 1e-6, (end, saccade)
