"""Node `gaze_sim`: the simulated motor/encoder driver of both joints, and the sim clock.

Per tick k (t_k = k T) it publishes /head/joint_states (measured positions, and the current
applied over the interval up to t_k), and /clock every `clock_period` (the loop runs on stamps;
the clock only drives the nodes' timers and timeouts), then applies the commands over
(t_k, t_k+1] after the actuation delay. Lockstep: the tick advances when the command stamped t_k
arrives, so a run is deterministic and as fast as the loop allows. Real time: tick k is due at
k T of wall time after tick 0 (a schedule that does not drift with the timer that wakes it); the
tick advances with whatever command is latest, and counts ticks whose command came late; ticks
behind the schedule are made up as their commands come.

/diagnostics carries the loop's timing (gaze_msgs_py.loop_timing on the driver's own publish and
arrival times): its running totals since the first command (judged ticks, late commands, the
judged span, binned latencies: any stretch between two reports is their difference, so a lost
report loses nothing), and ticks per second, late rate, latency percentiles over the last
diagnostics period. Timeouts and late commands are logged one line a second, with a count.

Safety, whatever the controller does: current saturation, a command timeout (0 A), position
limits (current pushing further out is cut; hard end stops there, each hit an ERROR diagnostic),
0 A on shutdown. Lockstep: every recorder that acknowledges on /head/recorded holds the loop back,
a tick advances only while each has written the samples up to `RECORDER_WINDOW` ticks before it
(a recorder silent for `stall_resync` is no longer waited for). Commands stamped for a tick not
yet published, repeated or older than the one held are refused and counted. The driver watches
the graph: while more than one node publishes its current_command it holds 0 A (ERROR diagnostic);
another driver on its joint_states is an ERROR, and a driver that finds one within
`driver_check_time` of its start refuses to run.

Its topics are relative: it runs in the head's namespace (/head by default, `-r __ns:=/left_head`
moves it). /clock is global: one simulator per ROS domain owns it, and another node publishing
/clock is an ERROR (two sim clocks would make every node's time jump). Several heads on one domain
in lockstep run in one process on one clock (gaze_sim.heads: a TickGroup of their drivers).
"""

from __future__ import annotations

import sys
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import partial
from typing import Unpack

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock as RclClock
from rclpy.clock import ClockType
from rclpy.event_handler import QoSSubscriptionMatchedInfo, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.timer import Timer
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from gaze_msgs_py import cdr, contract
from gaze_msgs_py.contract import JOINTS
from gaze_msgs_py.errors import GazeError, InvalidMessage
from gaze_msgs_py.loop_timing import TimingCounters, TimingTally
from gaze_msgs_py.node_options import NodeOptions, in_head_namespace
from gaze_msgs_py.parameters import Value, declare_schema
from gaze_msgs_py.runtime import ThrottledWarning, matched_publishers, raw_publish, run_nodes
from gaze_msgs_py.side_work import DiagnosticsOut, Status, StatusSource
from gaze_sim.axis import SimulatedAxis
from gaze_sim.schema import NODE_NAME, SCHEMA, axis_config, cross_check
from gaze_sim.tick_group import TickGroup

_OVERRUN_WINDOW = 50  # ticks
_GRAPH_CHECK_PERIOD = 0.25  # [s] wall time between looks at who publishes the loop's topics
_START_GRACE = 0.5  # [s] of the first commands in real time before the overrun watch starts
# Real time: up to _PACED_BEHIND ticks behind the schedule, the ticks behind are made up only as
# their commands come; further behind, a wake-up makes up _MAX_TICKS_PER_WAKE ticks whatever the
# loop answered (a slow loop, and the timer's dropped periods, must not cost the plant its 1 kHz);
# further behind than _MAX_BEHIND ticks, the schedule starts again from now (counted).
_PACED_BEHIND = 3
_MAX_TICKS_PER_WAKE = 2
_MAX_BEHIND = 20
# Lockstep: how far the loop may run ahead of a recorder's acknowledgement [ticks]. Below the
# loop writers' lockstep history depth (contract.LOCKSTEP_LOOP_QOS): every sample a recorder has
# not yet received is still there for DDS to resend, so none is lost however long the recorder
# stalls. Wide enough that a recorder's scheduling hiccups (a few ms) do not hold the loop.
RECORDER_WINDOW = contract.LOCKSTEP_LOOP_QOS.depth - 8
# A sample's timing is judged this many ticks after it went out (more than 1 + delay), so that a
# command that came later than its deadline still counts in the latency percentiles.
_JUDGE_LAG = 100
_NOT_HEARD = -1  # the acknowledged stamp of a matched recorder that has not acknowledged yet
_DROPPED = 2**63  # that of a recorder no longer waited for (silent for stall_resync)


@dataclass
class _Command:
    current: float  # [A]
    sample: int  # the tick it was computed from (its stamp; the arrival tick for a stamp of 0)


class GazeSim(Node):
    """The simulated motor/encoder driver node: ticks the axes, publishes joint_states, applies current_command."""

    def __init__(self, *, tick_group: TickGroup | None = None, **kwargs: Unpack[NodeOptions]) -> None:
        super().__init__(NODE_NAME, **in_head_namespace(kwargs))
        values = declare_schema(self, SCHEMA, self._apply_parameters, cross_check)
        self._values = values
        self._sample_ns = round(float(values["sample_time"]) * 1e9)
        self._read_values()
        self._lockstep = bool(values["lockstep"])
        if tick_group is not None and not self._lockstep:
            raise GazeError("a tick group drives heads in lockstep only (lockstep:=true); in real time each head's "
                            "simulator owns the clock of its own ROS domain")
        self._group = tick_group
        owns_clock = tick_group is None or tick_group.join(self)
        self._axes = {
            joint: SimulatedAxis(
                axis_config(values, joint),
                sample_time=self._sample_ns * 1e-9,
                delay_samples=int(values["actuation_delay"]),
                seed=int(values["seed"]) + index,
                position=float(values[f"{joint}.initial_position"]),
                substeps=int(values["substeps"]),
            )
            for index, joint in enumerate(JOINTS)
        }
        self._delay = int(values["actuation_delay"])
        # Real time: per joint, the commands not yet due, by the sample they were computed from.
        self._commands = {joint: _Command(0.0, -1) for joint in JOINTS}
        self._queued: dict[str, dict[int, _Command]] = {joint: {} for joint in JOINTS}
        self._tick = 0
        self._answered_tick = -1  # the latest tick at which a command arrived
        self._refused_commands = 0
        self._refused_stamps = {"future": 0, "stale": 0, "not_this_tick": 0}
        self._commanders: list[str] = []  # the nodes of the current_command publishers, when more than one
        self._graph_counts: tuple[int, ...] = ()  # publishers of current_command, joint_states, /clock at the last look
        self._held_tick = False  # lockstep: the tick's command came while two commanders were there
        self._resynced_ticks = 0  # lockstep: ticks advanced without their command (stall_resync)
        self._other_drivers: list[str] = []
        self._other_clocks: list[str] = []  # nodes publishing /clock besides this driver's clock
        self._timed_out: set[str] = set()
        self._at_stop: set[str] = set()  # joints that ran into an end stop on the last tick
        self._recent_timeouts: deque[bool] = deque(maxlen=_OVERRUN_WINDOW)
        self._overrun = False  # real time: the loop missed too many deadlines, 0 A
        self._on_time_ticks = 0
        self._first_answer_tick: int | None = None  # real time: the tick the overrun watch counts from
        self._stopped = False
        self._schedule_ns = 0  # real time: the monotonic time tick 0 was due (moved on by a resync)
        self._dropped_ticks = 0  # real time: ticks given up by resyncs of the schedule
        self._last_advance_wall = time.monotonic()
        self._started_wall = time.monotonic()  # for driver_check_time and the wait for the readers
        self._start_wait_reported = -1.0  # [s] after _started_wall: the last report of that wait
        # The publish times of the samples not yet judged and the arrival times of their commands
        # [monotonic ns]; the tally of the samples judged since the first command, and its totals at the last report.
        self._published_ns: dict[int, int] = {}
        self._arrived_ns: dict[int, int] = {}
        self._tally = TimingTally()
        self._reported = TimingCounters()
        self._warn_timeout = ThrottledWarning(self.get_logger())
        self._warn_late = ThrottledWarning(self.get_logger())

        # In a tick group the first head's driver publishes the one /clock of all.
        self._clock_pub = self.create_publisher(Clock, contract.CLOCK, contract.clock_writer_qos(self._lockstep)) \
            if owns_clock else None
        self._state_pub = self.create_publisher(JointState, contract.JOINT_STATES,
                                                contract.loop_writer_qos(self._lockstep))
        self._publish_state = raw_publish(self._state_pub)
        self._diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS, contract.DIAGNOSTICS_QOS)
        self._diagnostics = DiagnosticsOut(self._diag_pub, spread=not self._lockstep)
        self._status_names = {item: contract.status_name(self, item) for item in (*JOINTS, "driver")}
        commands = self.create_subscription(
            JointState, contract.CURRENT_COMMAND, self._on_command, contract.LOOP_QOS, raw=True)
        self._command_publishers = matched_publishers(commands)
        # The names as resolved in this node's namespace, remaps included: for the graph and the messages.
        self._states_topic, self._command_topic = self._state_pub.topic_name, commands.topic_name
        self._wait_for = int(values["wait_for_subscribers"])
        # Lockstep: the recorders holding the loop back, by name: the stamp each has written up to.
        self._recorded_ns: dict[str, int] = {}
        self._recorders_matched = 0
        self._held_for_recorder = False  # the tick's command is in; a recorder is behind
        if self._lockstep:
            self.create_subscription(Header, contract.RECORDED, self._on_recorded, contract.RECORDED_QOS,
                                     event_callbacks=SubscriptionEventCallbacks(matched=self._on_recorder_matched))
        self._start_timer: Timer | None = self.create_timer(0.02, self._start)
        self.create_timer(_GRAPH_CHECK_PERIOD, self._check_graph, clock=RclClock(clock_type=ClockType.STEADY_TIME))
        self._start()

    def _start(self) -> None:
        """Tick 0, once the awaited readers are there; then the ticking itself."""
        if self._start_timer is None:
            return
        if self._state_pub.get_subscription_count() < self._wait_for or self._recorders_missing():
            self._report_start_wait()
            return
        self.destroy_timer(self._start_timer)
        self._start_timer = None
        if self._lockstep:
            period = min(float(self._values["stall_warning"]), float(self._values["stall_resync"])) / 2.0
            self.create_timer(period, self._check_stall, clock=RclClock(clock_type=ClockType.STEADY_TIME))
        else:
            # The timer only wakes the schedule: rclpy's timer drops a period whenever its
            # callback runs late (an idle 1 kHz events-executor timer fires 940-990 times a second).
            self.create_timer(self._sample_ns * 1e-9, self._on_tick_timer,
                              clock=RclClock(clock_type=ClockType.STEADY_TIME))
            self._schedule_ns = time.monotonic_ns()
        self._last_advance_wall = time.monotonic()
        self._publish_sample()

    def _recorders_missing(self) -> bool:
        """Lockstep: fewer recorders matched than `wait_for_recorders`; real time waits for none (none acknowledge)."""
        return self._lockstep and self._recorders_matched < int(self._values["wait_for_recorders"])

    def _awaited_readers(self) -> str:
        return (f"{self._state_pub.get_subscription_count()} of {self._wait_for} readers of {self._states_topic}, "
                f"{self._recorders_matched} of {int(self._values['wait_for_recorders'])} recorders")

    def _report_start_wait(self) -> None:
        """Past `stall_warning` without its readers, tick 0 says what it waits for (once a second).

        A reader that never comes holds the loop (and every head of its tick group) at tick 0.
        """
        waited = time.monotonic() - self._started_wall
        if waited < float(self._values["stall_warning"]) or waited < self._start_wait_reported + 1.0:
            return
        self._start_wait_reported = waited
        self._publish_diagnostics(stalled_for=waited)
        self.get_logger().warning(f"tick 0 has waited {waited:.1f} s for its readers: {self._awaited_readers()}")

    def _on_tick_timer(self) -> None:
        """Real time: the tick the wall clock says is due; a few ticks behind it are made up as their commands come.

        The first due tick goes ahead with whatever command is there (the plant does not wait).
        Up to _PACED_BEHIND ticks behind the schedule (a late wake-up, a slow tick), the ticks
        behind only once the command each needs is in (_catch_up, here and on each command's
        arrival): made up two a wake-up without it, each was late in turn until the loop had
        caught up, 50-600 ms at a time. Further behind, _MAX_TICKS_PER_WAKE a wake-up regardless
        (with commands paced alone, a loop slower than the clock lost the isolated layout 40 % of
        its ticks); more than _MAX_BEHIND ticks behind, the ticks missed are given up (counted in
        the diagnostics) and the schedule goes on from now. Past `end_time` nothing is due: no
        tick is given up (a recorder places the schedule by the count).
        """
        if self._ended():
            return
        due = self._due_tick()
        if due - self._tick > _MAX_BEHIND:
            self._dropped_ticks += due - self._tick - 1
            self._schedule_ns += (due - self._tick - 1) * self._sample_ns
            due = self._tick + 1
        wake_ticks = _MAX_TICKS_PER_WAKE if due - self._tick > _PACED_BEHIND else 1
        for _ in range(min(due - self._tick, wake_ticks)):
            self._advance()
        self._catch_up()

    def _due_tick(self) -> int:
        """Real time: the tick the wall-clock schedule is at."""
        return (time.monotonic_ns() - self._schedule_ns) // self._sample_ns

    def _catch_up(self) -> None:
        """Real time, behind the schedule: the next ticks while the command each needs is in."""
        while self._due_tick() > self._tick and not self._ended() and self._next_command_in():
            self._advance()

    def _next_command_in(self) -> bool:
        """Whether every joint has the command the next tick applies (that of sample tick - delay)."""
        due_sample = self._tick - self._delay
        return all(due_sample in self._queued[joint] or self._commands[joint].sample == due_sample
                   for joint in self._axes)

    # --- time ---------------------------------------------------------------------------------

    @property
    def tick(self) -> int:
        """The number of the present sample."""
        return self._tick

    @property
    def now_ns(self) -> int:
        """Sim time of the present sample [ns]."""
        return self._tick * self._sample_ns

    @property
    def axes(self) -> Mapping[str, SimulatedAxis]:
        """The simulated axes by joint."""
        return self._axes

    # --- commands -----------------------------------------------------------------------------

    def _on_command(self, msg: bytes) -> None:
        if self._stopped or self._start_timer is not None:
            return  # not started: no tick is waiting for a command
        if not self._commanders and self._command_publishers() > 1:
            self._check_graph()  # a second commander, discovered before its first command: hold 0 A now
        try:
            fields = cdr.decode_joint_state(msg, contract.CURRENT_COMMAND)
            currents = contract.parse_current_command(fields)
        except InvalidMessage as error:
            self._refused_commands += 1
            self.get_logger().warning(f"command refused, the joints keep their last command: {error}")
            return
        stamp = fields.stamp_ns
        sample = contract.sample_index(stamp, self._sample_ns)
        self._arrived_ns.setdefault(sample, time.monotonic_ns())
        if self._lockstep:
            self._lockstep_command(stamp, sample, currents)
        else:
            self._queue_command(stamp, sample, currents)

    def _lockstep_command(self, stamp: int, sample: int, currents: Mapping[str, float]) -> None:
        """The command the present tick waits for, if it is (stamped now, one commander): the tick advances."""
        if stamp != self.now_ns:
            self._refused_stamps["not_this_tick"] += 1  # a repeat, or one from outside the loop
            return
        if self._commanders:
            # Whose is it? Either way the tick waits (0 A) until one commander is left: the
            # loop must not run ahead of its readers at an intruder's pace.
            self._held_tick = True
            return
        for joint, current in currents.items():
            self._commands[joint] = _Command(current, sample)
        self._answered_tick = self._tick
        self._held_for_recorder = self._waits_for_recorders()
        if not self._held_for_recorder:
            self._lockstep_advance()

    def _queue_command(self, stamp: int, sample: int, currents: Mapping[str, float]) -> None:
        """Real time: a command queued for the tick it is due at (stamp 0: by hand, from now), unless stale or early."""
        if stamp == 0:
            sample = self._tick  # by hand: due after the delay from now
        elif sample > self._tick:
            self._refused_stamps["future"] += 1  # computed from a sample not yet published: another clock
            return
        fresh = {joint: current for joint, current in currents.items()
                 if sample > max([self._commands[joint].sample, *self._queued[joint]])}
        if len(fresh) < len(currents):
            self._refused_stamps["stale"] += 1  # a repeat, or older than what the joint has
        for joint, current in fresh.items():
            self._queued[joint][sample] = _Command(current, sample)
        self._answered_tick = self._tick
        self._catch_up()

    # --- recorders (lockstep) --------------------------------------------------------------------

    def _on_recorder_matched(self, info: QoSSubscriptionMatchedInfo) -> None:
        # One that went unacknowledged holds the loop until stall_resync: which one went, the count does not tell.
        self._recorders_matched = info.current_count
        self._start()

    def _on_recorded(self, msg: Header) -> None:
        name = msg.frame_id or "(unnamed recorder)"
        stamp = contract.stamp_to_ns(msg.stamp)
        if self._recorded_ns.get(name) == _DROPPED:
            self.get_logger().info(f"recorder {name} acknowledges again: the loop waits for it again")
        self._recorded_ns[name] = stamp
        if self._held_for_recorder and not self._waits_for_recorders():
            self._held_for_recorder = False
            self._lockstep_advance()

    def _waits_for_recorders(self) -> bool:
        """Whether `_recorders_behind` names any: every tick asks, without building the list."""
        if not self._recorders_matched:
            return False
        due_ns = (self._tick + 1 - RECORDER_WINDOW) * self._sample_ns
        recorded = self._recorded_ns
        if len(recorded) < self._recorders_matched and due_ns > _NOT_HEARD:
            return True
        return bool(recorded) and min(recorded.values()) < due_ns

    def _recorders_behind(self) -> list[str]:
        """The recorders that have not written every sample up to RECORDER_WINDOW ticks before the next."""
        if not self._recorders_matched:
            return []
        due_ns = (self._tick + 1 - RECORDER_WINDOW) * self._sample_ns
        behind = [name for name, stamp in self._recorded_ns.items() if stamp < due_ns]
        unheard = self._recorders_matched - len(self._recorded_ns)
        return behind + ["(a recorder not heard from yet)"] * (unheard > 0 and due_ns > _NOT_HEARD)

    def _drop_silent_recorders(self, waited: float) -> None:
        """Past stall_resync, the recorders still behind are no longer waited for: a dead one must not stop the loop."""
        behind = self._recorders_behind()
        self.get_logger().error(f"recorder(s) {', '.join(behind)} silent for {waited:.1f} s at tick {self._tick}: "
                                "going on without waiting for them (their bags will lack samples)")
        for name in behind:
            self._recorded_ns[name] = _DROPPED
        self._recorders_matched = len(self._recorded_ns)  # the unheard ones too, until the graph tells again
        self._held_for_recorder = False
        self._lockstep_advance()

    def _due_current(self, joint: str, due_sample: int) -> float:
        """The joint's command, or 0 A once it is `command_timeout` older than the one now due."""
        command = self._commands[joint]
        age = (due_sample - command.sample) * self._sample_ns * 1e-9
        if age > self._command_timeout:
            if joint not in self._timed_out:
                self._timed_out.add(joint)
                if self._warn_timeout(f"{joint}: no fresh command for {age:.3f} s, current set to 0 A"):
                    self._publish_diagnostics(spread=True)
            return 0.0
        self._timed_out.discard(joint)
        return command.current

    # --- the tick -----------------------------------------------------------------------------

    def _lockstep_advance(self) -> None:
        """The tick's command is there: advance, or in a tick group once every head has its command."""
        if self._group is None:
            self._advance()
        else:
            self._group.ready(self)

    def advance(self) -> None:
        """The next tick, with the commands this driver holds (its tick group calls it)."""
        self._advance()

    def _ended(self) -> bool:
        """Stopped, or at `end_time`: no tick comes any more."""
        return self._stopped or 0 < self._end_ns <= self._tick * self._sample_ns

    def _advance(self) -> None:
        if self._ended():
            return
        if self._lockstep:
            for joint, axis in self._axes.items():
                axis.advance(0.0 if self._commanders else self._due_current(joint, self._tick))
        else:
            self._advance_real_time()
        self._tick += 1
        self._last_advance_wall = time.monotonic()
        self._publish_sample()
        self._diagnostics.step()
        at_stop = {joint for joint, axis in self._axes.items() if axis.end_stop_hit}
        new_hit, self._at_stop = bool(at_stop - self._at_stop), at_stop
        ended = self._ended()  # the last tick: its report at once, no later tick would send it
        if new_hit or ended or self._tick % self._diagnostics_every == 0:
            self._publish_diagnostics(spread=not ended)

    def _advance_real_time(self) -> None:
        """Over (t_k, t_k+1] the command computed from sample k - delay acts, chosen by its stamp.

        So the loop has until this tick (delay + 1 samples after its sample) to deliver it. A
        command still missing is late: the newest earlier one holds, and the tick is counted.
        """
        due_sample = self._tick - self._delay
        late = False
        for joint, axis in self._axes.items():
            queued = self._queued[joint]
            ready = [sample for sample in queued if sample <= due_sample]
            if ready:
                self._commands[joint] = queued[max(ready)]
                for sample in ready:
                    del queued[sample]
            late = late or self._commands[joint].sample != due_sample
        currents = {joint: 0.0 if self._commanders else self._due_current(joint, due_sample) for joint in self._axes}
        active = self._answered_tick >= 0  # a controller has answered at all
        if late and active:
            self._warn_late(f"the command of sample {due_sample} is late: the last one before it acts")
        self._watch_overrun(active and bool(self._timed_out), late)
        for joint, axis in self._axes.items():
            axis.apply(0.0 if self._overrun else currents[joint])

    def _watch_overrun(self, timed_out: bool, late: bool) -> None:
        """Hold 0 A while the loop keeps missing its deadlines.

        Such a loop would let single stale bangs through and no braking after them: past
        `overrun_fault_ratio` of timed-out ticks (over the last 50) the driver holds 0 A until
        commands have come on time for `overrun_recovery` seconds. The watch starts
        _START_GRACE after the first command: while the nodes start (first callbacks, matching)
        the per-joint command timeout alone gives 0 A.
        """
        if self._answered_tick < 0:
            return  # no controller yet
        if self._first_answer_tick is None:
            self._first_answer_tick = self._tick
        if (self._tick - self._first_answer_tick) * self._sample_ns * 1e-9 < _START_GRACE:
            return
        self._recent_timeouts.append(timed_out)
        if not self._overrun:
            if sum(self._recent_timeouts) > float(self._values["overrun_fault_ratio"]) * _OVERRUN_WINDOW:
                self._overrun, self._on_time_ticks = True, 0
                self.get_logger().error("the loop misses its deadlines: 0 A until commands come on time again")
                self._publish_diagnostics(spread=True)
            return
        self._on_time_ticks = 0 if late else self._on_time_ticks + 1
        if self._on_time_ticks * self._sample_ns * 1e-9 >= float(self._values["overrun_recovery"]):
            self._overrun = False
            self._recent_timeouts.clear()
            self.get_logger().info("commands on time again: driving resumed")

    def _publish_sample(self) -> None:
        stamp = self.now_ns
        samples = {
            joint: contract.JointSample(axis.measure(), axis.applied_current) for joint, axis in self._axes.items()
        }
        if self._clock_pub is not None and self._tick % self._clock_every == 0:
            self._clock_pub.publish(contract.clock_message(stamp))
        self._publish_state(contract.joint_states_cdr(stamp, samples))
        if self._answered_tick >= 0:  # before any controller answers there is nothing to time
            self._published_ns[self._tick] = time.monotonic_ns()
            self._judge(self._tick - _JUDGE_LAG)
            if self._ended():  # the last tick (end_time): no later one judges the rest, whose deadlines are out
                for sample in sorted(self._published_ns):
                    self._judge(sample)

    def _judge(self, sample: int) -> None:
        """Sample `sample`'s command on time or late (by the publish of sample + 1 + delay), and its latency."""
        published = self._published_ns.pop(sample, None)
        deadline = self._published_ns.get(sample + 1 + self._delay)
        if published is None or deadline is None:
            return
        self._tally.judge(published, deadline, self._arrived_ns.pop(sample, None))
        following = self._published_ns.get(sample + 1)
        if following is not None:
            self._tally.span(published, following, 1)

    def _check_graph(self) -> None:
        """Who else publishes the loop's topics.

        A second commander means 0 A until it is gone; another driver is an ERROR, and a reason
        not to start at all for a driver just started. The names are looked up only when a
        topic's count of publishers changed: in the suite the lookups held the loop's thread 0.3 ms
        every _GRAPH_CHECK_PERIOD; the three counts take about 20 us.
        """
        topics = (self._command_topic, self._states_topic, contract.CLOCK)
        counts = tuple(self.count_publishers(name) for name in topics)
        if counts == self._graph_counts:
            return
        self._graph_counts = counts
        commanders, others, clocks = self._other_publishers()
        changed = (commanders, others, clocks) != (self._commanders, self._other_drivers, self._other_clocks)
        clocks_changed = clocks != self._other_clocks
        self._commanders, self._other_drivers, self._other_clocks = commanders, others, clocks
        self._report_graph(changed, clocks_changed)
        if changed:
            self._publish_diagnostics()
        if self._held_tick and not commanders:
            self._held_tick = False
            for joint in JOINTS:
                self._commands[joint] = _Command(0.0, self._tick)
            self._lockstep_advance()  # the held tick, at 0 A

    def _other_publishers(self) -> tuple[list[str], list[str], list[str]]:
        """The commanders (when more than one), the other drivers and the other clocks, by name."""
        commanders = _publisher_names(self, self._command_topic)
        others = _publisher_names(self, self._states_topic)
        if self.get_fully_qualified_name() in others:
            others.remove(self.get_fully_qualified_name())  # this driver itself
        own_clock = (self if self._group is None else self._group.clock_owner).get_fully_qualified_name()
        clocks = [name for name in _publisher_names(self, contract.CLOCK) if name != own_clock]
        return commanders if len(commanders) > 1 else [], others, clocks

    def _report_graph(self, changed: bool, clocks_changed: bool) -> None:
        """The errors of _check_graph; GazeError for a second driver while this one is just started."""
        commanders, others, clocks = self._commanders, self._other_drivers, self._other_clocks
        if clocks and clocks_changed:
            self.get_logger().error(f"another node publishes {contract.CLOCK} on this domain ({', '.join(clocks)}): "
                                    "two sim clocks make every node's time jump; run one simulator per domain "
                                    "(several heads: gaze_sim.heads, one clock for all)")
        if commanders and changed:
            self.get_logger().error(f"{len(commanders)} publishers on {self._command_topic} "
                                    f"({', '.join(commanders)}): 0 A until one is left")
        if others and time.monotonic() - self._started_wall < float(self._values["driver_check_time"]):
            self.stop()
            raise GazeError(f"another driver publishes {self._states_topic} on this domain and namespace "
                            f"({', '.join(others)}): refusing to run a second one")
        if others and changed:
            self.get_logger().error(f"another driver publishes {self._states_topic}: {', '.join(others)}")

    def _check_stall(self) -> None:
        """Lockstep: warn of a stall; past `stall_resync` the tick goes on without its command.

        Only once the loop has run: a command lost on the way (a flooded reader) must not stop
        the loop for good.
        """
        waited = time.monotonic() - self._last_advance_wall
        if self._ended() or waited < float(self._values["stall_warning"]):
            return
        self._publish_diagnostics(stalled_for=waited)
        if self._held_for_recorder:
            if waited >= float(self._values["stall_resync"]):
                self._drop_silent_recorders(waited)
            return
        if self._group is not None and self._group.waiting_for(self):
            return  # its command is in: each head the tick waits for resyncs itself (or is still starting)
        if self._answered_tick >= 0 and not self._commanders and waited >= float(self._values["stall_resync"]):
            self._resynced_ticks += 1
            self.get_logger().error(f"no command for tick {self._tick} in {waited:.1f} s: going on without it")
            self._lockstep_advance()

    # --- parameters and diagnostics -------------------------------------------------------------

    def _read_values(self) -> None:
        """What each tick needs of the parameters, read once, not per tick."""
        values = self._values
        self._end_ns = round(float(values["end_time"]) * 1e9)
        self._command_timeout = float(values["command_timeout"])
        self._clock_every = contract.samples_per(float(values["clock_period"]), self._sample_ns)
        self._diagnostics_every = contract.samples_per(float(values["diagnostics_period"]), self._sample_ns)

    def _apply_parameters(self, values: Mapping[str, Value], changed: set[str]) -> None:
        self._values = dict(values)
        self._read_values()
        for joint, axis in self._axes.items():
            if any(name.startswith(f"{joint}.") for name in changed):
                axis.reconfigure(axis_config(values, joint))
                self.get_logger().info(f"{joint}: plant parameters changed at tick {self._tick}")

    def _judge_timing(self) -> tuple[TimingCounters, TimingCounters]:
        """The totals of the samples judged (each _JUDGE_LAG ticks after it went out) at the last report and now.

        Arrivals of commands stamped for samples no longer waiting (foreign or refused stamps) are dropped.
        """
        previous, self._reported = self._reported, self._tally.counters()
        first_unjudged = self._tick - _JUDGE_LAG
        if len(self._arrived_ns) > _JUDGE_LAG + 1:
            self._arrived_ns = {k: t for k, t in self._arrived_ns.items() if k >= first_unjudged}
        return previous, self._reported

    def _publish_diagnostics(self, stalled_for: float = 0.0, *, spread: bool = False) -> None:
        """The driver's diagnostics; `spread` over the next ticks (real time) when published from a tick."""
        statuses: list[StatusSource] = [self._joint_status(joint, axis) for joint, axis in self._axes.items()]
        statuses.append(self._driver_status(stalled_for))
        self._diagnostics.publish(self.now_ns, statuses, spread=spread)

    def _joint_status(self, joint: str, axis: SimulatedAxis) -> Status:
        if self._stopped:
            level, message = DiagnosticStatus.OK, "stopped, 0 A"
        elif self._overrun:
            level, message = DiagnosticStatus.ERROR, "loop misses its deadlines, 0 A"
        elif joint in self._timed_out:
            level, message = DiagnosticStatus.ERROR, "command timeout, 0 A"
        elif axis.end_stop_hit:
            level, message = DiagnosticStatus.ERROR, f"hit the end stop at {axis.position:.4f} rad"
        elif axis.limit_active:
            level, message = DiagnosticStatus.WARN, "at a position limit, current cut"
        elif axis.saturated:
            level, message = DiagnosticStatus.OK, "current saturated"
        else:
            level, message = DiagnosticStatus.OK, "ok"
        values = {
            "applied_current": f"{axis.applied_current:.4f}",
            "command_timeout": joint in self._timed_out,
            "limit_active": axis.limit_active,
            "end_stop_hit": axis.end_stop_hit,
            "saturated": axis.saturated,
        }
        return self._status_names[joint], level, message, values

    def _driver_status(self, stalled_for: float) -> Callable[[], Status]:
        """The driver's status; its timing's figures (totals as texts, the period's percentiles) come later."""
        previous, totals = self._judge_timing()
        values = {
            "mode": "lockstep" if self._lockstep else "real time",
            "tick": self._tick,
            "late_rate": f"{totals.late / max(totals.ticks, 1):.5f}",
            "overrun_fault": self._overrun,
            "refused_commands": self._refused_commands,
            "resynced_ticks": self._resynced_ticks,
            "dropped_ticks": self._dropped_ticks,
            **{f"refused_stamps.{reason}": count for reason, count in self._refused_stamps.items()},
            "commanders": ", ".join(self._commanders),
            "other_drivers": ", ".join(self._other_drivers),
            "other_clocks": ", ".join(self._other_clocks),
        }
        if self._other_drivers:
            level, message = DiagnosticStatus.ERROR, f"another driver publishes {self._states_topic}"
        elif self._other_clocks:
            level = DiagnosticStatus.ERROR
            message = f"another node publishes {contract.CLOCK}: {', '.join(self._other_clocks)}"
        elif self._commanders:
            level = DiagnosticStatus.ERROR
            message = f"{len(self._commanders)} publishers on {self._command_topic}: 0 A"
        elif stalled_for and self._start_timer is not None:
            level = DiagnosticStatus.WARN
            message = f"waiting {stalled_for:.1f} s to start (tick 0): {self._awaited_readers()}"
        elif stalled_for and self._group is not None and self._group.waiting_for(self):
            level = DiagnosticStatus.WARN
            message = f"waiting {stalled_for:.1f} s for the tick group: {', '.join(self._group.waiting_for(self))}"
        elif stalled_for and self._held_for_recorder:
            level = DiagnosticStatus.WARN
            message = f"waiting {stalled_for:.1f} s for recorder(s) {', '.join(self._recorders_behind())}"
        elif stalled_for:
            level = DiagnosticStatus.WARN
            message = f"waiting {stalled_for:.1f} s for the current command of tick {self._tick}"
        else:
            level, message = DiagnosticStatus.OK, "running"
        return partial(_with_timing, (self._status_names["driver"], level, message, values), previous, totals)

    def stop(self) -> None:
        """Zero current from now on: nothing queued or received later acts any more."""
        if self._stopped:
            return
        for joint, axis in self._axes.items():
            axis.clear_pending()
            self._queued[joint].clear()
            self._commands[joint] = _Command(0.0, self._tick)
        self._stopped = True
        self._publish_diagnostics()
        self.get_logger().info(f"stopped at tick {self._tick}: current 0 A on every joint")

    def destroy_node(self) -> None:
        """The diagnostics queued go out first."""
        self._diagnostics.flush()
        super().destroy_node()


def _with_timing(status: Status, previous: TimingCounters, totals: TimingCounters) -> Status:
    """`status` with the loop's timing: the running `totals`, and the figures of the period since `previous`."""
    window = totals.since(previous)
    name, level, message, values = status
    return name, level, message, {
        **values,
        **totals.as_values(),
        "ticks_per_second": f"{window.ticks_per_second:.1f}",
        "window_late_rate": f"{window.late_rate:.5f}",
        "latency_p50_ms": f"{window.latency_p50 * 1e3:.3f}",
        "latency_p99_ms": f"{window.latency_p99 * 1e3:.3f}",
        "latency_max_ms": f"{window.latency_max * 1e3:.3f}",
    }


def _publisher_names(node: Node, topic: str) -> list[str]:
    """The fully qualified names of the nodes publishing `topic`, one entry per publisher."""
    return [f"{info.node_namespace.rstrip('/')}/{info.node_name}" for info in node.get_publishers_info_by_topic(topic)]


def main(args: list[str] | None = None) -> None:
    """Run the simulated driver node (`gaze_sim`)."""
    sys.exit(run_nodes([GazeSim], args=args, description=__doc__.splitlines()[0]))


if __name__ == "__main__":
    main()
