"""`gaze-experiment visual-pursuit`: a closed visual loop on the simulated head.

    gaze-experiment visual-pursuit [--params FILE ...] [--cameras FILE] [--latency 0.04] [--noise 0.5]
                                   [--frame-rate 30] [--uncompensated] [--segments new,sweep,sine,walk]
                                   [--bag DIR] [--out DIR]

A simulated object moves in the world (scripted segments: a new object appearing, a sweep at
constant angular rate, a sine, a random walk); a simulated tracker projects it into the cameras
from the head's pose (its joint states, 17-bit encoders) at `frame_rate`, adds Gaussian pixel noise
and publishes /head/image_target `latency` after the capture, stamped with the capture time: in the
tele camera while it sees the object, else in the first wide camera that does (with the depth along
the optical axis, as a stereo tracker gives it); an object out of every image is a lost frame. The
suite (all nodes of the bring-up, gaze_vision included) runs in this process on the lockstep
simulator, after the warm-up saccades of gaze-experiment; every contract topic goes into a bag.

The report, per segment: the object's image error in the tele camera at every sample (RMS and max,
in pixels and degrees; for a moving object after the segment's first second), the time from a new
object's first detection (its arrival at gaze_vision) to gaze_settled, frames lost and by camera;
a figure of the image error over time.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Unpack

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from gaze_control.core.analysis.minimum_time import minimum_time
from gaze_control.core.vision.kinematics import HeadGeometry, KinematicsError, camera_pose, look_at, project
from gaze_control.io.bags import BagRecorder, spin_until_quiet
from gaze_control.io.target_script import TargetScheduler
from gaze_control.nodes.vision_schema import load_cameras
from gaze_control.tools.config_files import config_file
from gaze_control.tools.experiments.plan import warm_up
from gaze_control.tools.suite_nodes import in_process_nodes
from gaze_control.tools.true_plant import true_model
from gaze_msgs_py import contract, vision_contract
from gaze_msgs_py.errors import GazeError
from gaze_msgs_py.node_options import NodeOptions, in_head_namespace
from gaze_msgs_py.runtime import make_executor
from gaze_sim.axis import AxisConfig
from gaze_sim.schema import load_axis_configs

SEGMENT_KINDS = ("new", "sweep", "sine", "walk")
OBJECT_DISTANCE = 2.5  # [m] from the tilt axis
SETTLE_GRACE = 1.0  # [s] a moving object's error counts after the first second of its segment


class VisualPursuitError(GazeError):
    """The experiment could not run."""


# --- the simulated object --------------------------------------------------------------------

@dataclass(frozen=True)
class Segment:
    """One part of the object's motion; directions (azimuth, elevation) [rad] from the tilt axis.

    A sine or a random walk starts where the previous segment ended (its azimuth and elevation are
    offsets from there), so that the object stays in view.
    """

    name: str
    kind: str  # one of SEGMENT_KINDS
    duration: float  # [s]
    azimuth: float  # at the segment's start (a new object appears there)
    elevation: float = 0.0
    rate: float = 0.0  # sweep [rad/s] in azimuth
    amplitude: float = 0.0  # sine [rad] in azimuth (half in elevation)
    frequency: float = 0.0  # sine [Hz]
    seed: int = 0  # random walk

    @property
    def moving(self) -> bool:
        """Whether the object moves during the segment."""
        return self.kind != "new"


def default_segments(kinds: Sequence[str] = SEGMENT_KINDS) -> list[Segment]:
    """The report's scenario: a new object 15 deg away; a sweep at 20 deg/s; a sine; a random walk."""
    catalogue = {
        "new": [Segment("new object 15 deg", "new", 0.8, math.radians(15.0))],
        "sweep": [Segment("new object -10 deg", "new", 0.6, math.radians(-10.0)),
                  Segment("sweep 20 deg/s", "sweep", 2.5, math.radians(-10.0), rate=math.radians(20.0))],
        "sine": [Segment("sine 10 deg 0.5 Hz", "sine", 4.0, 0.0, amplitude=math.radians(10.0), frequency=0.5)],
        "walk": [Segment("random walk", "walk", 3.0, 0.0, seed=13)],
    }
    return [segment for kind in kinds for segment in catalogue[kind]]


class ObjectPath:
    """The object's direction over sim time; the segments follow each other from `start` [s]."""

    def __init__(self, segments: Sequence[Segment], start: float, sample_time: float = 0.001) -> None:
        self.segments = list(segments)
        self.starts = list(start + np.cumsum([0.0] + [s.duration for s in segments[:-1]]))
        self.end = start + sum(s.duration for s in segments)
        self._walks = {i: self._walk(s, sample_time) for i, s in enumerate(segments) if s.kind == "walk"}
        self._sample_time = sample_time
        self._bases: list[tuple[float, float]] = []
        for index, segment in enumerate(self.segments):
            base = (0.0, 0.0)
            if segment.kind in ("sine", "walk") and index > 0:
                base = self._local(index - 1, self.segments[index - 1].duration)
            self._bases.append(base)

    @staticmethod
    def _walk(segment: Segment, sample_time: float) -> np.ndarray:
        """A smooth random walk: angular rates from filtered white noise, about 6 deg/s RMS."""
        rng = np.random.default_rng(segment.seed)
        count = round(segment.duration / sample_time) + 1
        rate = np.zeros((count, 2))
        for k in range(1, count):  # first order, time constant 0.3 s
            rate[k] = rate[k - 1] * (1 - sample_time / 0.3) + rng.normal(0.0, math.radians(0.5), 2)
        return np.cumsum(rate * sample_time, axis=0) * np.array([1.0, 0.5])

    def segment_at(self, t: float) -> int | None:
        """The index of the segment running at sim time `t`, None outside the path."""
        if t < self.starts[0] or t >= self.end:
            return None
        return int(np.searchsorted(self.starts, t, side="right") - 1)

    def direction(self, t: float) -> tuple[float, float] | None:
        """(azimuth, elevation) [rad] at sim time `t`; None while there is no object."""
        index = self.segment_at(t)
        if index is None:
            return None
        return self._local(index, t - self.starts[index])

    def _local(self, index: int, tau: float) -> tuple[float, float]:
        s = self.segments[index]
        base_azimuth, base_elevation = self._bases[index] if index < len(self._bases) else (0.0, 0.0)
        if s.kind == "sweep":
            return s.azimuth + s.rate * tau, s.elevation
        if s.kind == "sine":
            phase = math.sin(2 * math.pi * s.frequency * tau)
            return (base_azimuth + s.azimuth + s.amplitude * phase,
                    base_elevation + s.elevation + 0.5 * s.amplitude * phase)
        if s.kind == "walk":
            walk = self._walks[index][min(round(tau / self._sample_time), len(self._walks[index]) - 1)]
            return base_azimuth + s.azimuth + float(walk[0]), base_elevation + s.elevation + float(walk[1])
        return s.azimuth, s.elevation

    def point(self, geometry: HeadGeometry, t: float) -> np.ndarray | None:
        """The object in head_base at sim time `t`."""
        direction = self.direction(t)
        if direction is None:
            return None
        azimuth, elevation = direction
        unit = np.array([math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth),
                         math.sin(elevation)])
        return np.array(geometry.tilt_axis) + OBJECT_DISTANCE * unit


# --- the simulated tracker and the log -------------------------------------------------------

@dataclass(frozen=True)
class TrackerConfig:
    """The simulated tracker: frame rate, capture-to-publish latency, pixel noise, random seed."""

    frame_rate: float = 30.0  # [Hz]
    latency: float = 0.04  # [s] capture to publish
    pixel_noise: float = 0.5  # [px] std
    seed: int = 1


@dataclass
class VisualLog:
    """Per sample: the tele camera's image error of the object; per frame: the detections."""

    times: list[float] = field(default_factory=list)  # [s]
    errors_px: list[float] = field(default_factory=list)  # distance of the object from the principal point
    errors_rad: list[float] = field(default_factory=list)  # angle of the object from the optical axis
    offsets_px: list[tuple[float, float]] = field(default_factory=list)  # (u - cx, v - cy)
    frames: list[tuple[float, str]] = field(default_factory=list)  # (capture time, camera or "" if lost)
    arrivals: list[tuple[float, float]] = field(default_factory=list)  # (capture time, publish time)
    settled: list[tuple[float, bool]] = field(default_factory=list)  # (sample when seen, value)
    events: list[vision_contract.GazeEventRecord] = field(default_factory=list)


class SimulatedTracker(Node):
    """Sees the object from the head's joint states and publishes its detections late, as a camera would."""

    def __init__(self, geometry: HeadGeometry, path: ObjectPath, config: TrackerConfig, log: VisualLog,
                 **kwargs: Unpack[NodeOptions]) -> None:
        super().__init__("gaze_simulated_tracker", **in_head_namespace(kwargs))
        self._geometry = geometry
        self._path = path
        self._config = config
        self._log = log
        self._rng = np.random.default_rng(config.seed)
        self._next_frame = path.starts[0]
        self._queue: deque[tuple[float, float, PointStamped]] = deque()  # (publish at, capture, message)
        tele = geometry.default_camera
        self._order = [tele, *sorted(name for name in geometry.cameras if name != tele)]
        self._pub = self.create_publisher(PointStamped, contract.IMAGE_TARGET, contract.TARGET_QOS)
        self.create_subscription(JointState, contract.JOINT_STATES, self._on_sample, contract.LOOP_QOS)
        self.create_subscription(DiagnosticArray, contract.GAZE_EVENTS,
                                 lambda m: log.events.extend(vision_contract.parse_gaze_events(m)), contract.EVENTS_QOS)
        self.create_subscription(Bool, contract.GAZE_SETTLED, self._on_settled, contract.LATCHED_QOS)
        self._now = 0.0

    def _on_settled(self, msg: Bool) -> None:
        self._log.settled.append((self._now, msg.data))

    def _on_sample(self, msg: JointState) -> None:
        samples = contract.parse_joint_states(msg)
        self._now = t = contract.stamp_to_ns(msg.header.stamp) * 1e-9
        pan, tilt = samples["pan"].position, samples["tilt"].position
        point = self._path.point(self._geometry, t)
        if point is not None:
            self._log_error(t, pan, tilt, point)
            if t >= self._next_frame - 1e-9:
                self._capture(t, pan, tilt, point)
                self._next_frame += 1.0 / self._config.frame_rate
        while self._queue and self._queue[0][0] <= t + 1e-9:
            _, capture, message = self._queue.popleft()
            self._pub.publish(message)
            self._log.arrivals.append((capture, t))

    def _log_error(self, t: float, pan: float, tilt: float, point: np.ndarray) -> None:
        tele = self._geometry.camera(self._geometry.default_camera)
        local = camera_pose(self._geometry, tele.name, pan, tilt).inverse_apply(point)
        angle = math.atan2(math.hypot(local[0], local[1]), local[2])
        self._log.times.append(t)
        self._log.errors_rad.append(angle)
        offset = tuple(np.subtract(project(tele, local), tele.principal_point)) if local[2] > 0 else (math.inf,) * 2
        self._log.offsets_px.append(offset)
        self._log.errors_px.append(math.hypot(*offset))

    def _capture(self, t: float, pan: float, tilt: float, point: np.ndarray) -> None:
        for name in self._order:
            camera = self._geometry.camera(name)
            local = camera_pose(self._geometry, name, pan, tilt).inverse_apply(point)
            if local[2] <= 0.0:
                continue
            u, v = np.add(project(camera, local), self._rng.normal(0.0, self._config.pixel_noise, 2))
            if camera.in_image(u, v):
                message = vision_contract.point_target_message(name, (u, v, local[2]), round(t * 1e9))
                self._queue.append((t + self._config.latency, t, message))
                self._log.frames.append((t, name))
                return
        self._log.frames.append((t, ""))


# --- running -------------------------------------------------------------------------------

@dataclass(frozen=True)
class VisualRun:
    """One run: the suite's files, the cameras, the object's segments, tracker and gaze_vision settings."""

    params: tuple[Path, ...]
    cameras: Path
    segments: tuple[Segment, ...]
    tracker: TrackerConfig = TrackerConfig()
    compensate_latency: bool = True
    vision_parameters: tuple[tuple[str, float], ...] = ()  # further overrides of gaze_vision


def suite_nodes(context: Context, params: Sequence[Path], vision: Sequence[Parameter], js_readers: int) -> list[Node]:
    """Every node of the bring-up's suite in this process, lockstep, with `vision` overrides for gaze_vision.

    The simulator holds tick 0 for `js_readers` readers of the joint states.
    """
    overrides = {"gaze_sim": [Parameter("wait_for_subscribers", value=js_readers)], "gaze_vision": list(vision)}
    return list(in_process_nodes(context, params, overrides=overrides).values())


def _suite_readers() -> int:
    """The suite's own readers of the joint states: both estimators and gaze_vision."""
    return 3


def run_loop(context: Context, nodes: Sequence[Node], *, end_time: float, done: Callable[[], bool] = lambda: False,
             wall_timeout: float = 900.0) -> None:
    """Spin `nodes` (the suite's included) until sim time `end_time` or `done()`; then stop the simulator."""
    executor = make_executor("events", context)
    simulator = next(node for node in nodes if node.get_name() == "gaze_sim")
    try:
        for node in nodes:
            executor.add_node(node)
        deadline = time.monotonic() + wall_timeout
        end_ns = round(end_time * 1e9)
        while simulator.now_ns < end_ns and not done():  # type: ignore[attr-defined]
            if time.monotonic() > deadline:
                raise VisualPursuitError(f"no progress within {wall_timeout} s "
                                         f"(sim time {simulator.now_ns * 1e-9:.2f} s)")  # type: ignore[attr-defined]
            executor.spin_once(timeout_sec=0.5)
        simulator.stop()  # type: ignore[attr-defined]
        for node in nodes:
            recorder = getattr(node, "bag_recorder", None)
            if recorder is not None:
                spin_until_quiet(executor, recorder)
    finally:
        executor.shutdown()


def execute(run: VisualRun, bag: Path | None, *, wall_timeout: float = 900.0) -> tuple[VisualLog, ObjectPath]:
    """The suite, the warm-up, then the object's path seen by the tracker; the log of it all."""
    script = warm_up()
    path = ObjectPath(run.segments, script.duration)
    geometry = load_cameras(run.cameras)
    log = VisualLog()
    context = Context()
    rclpy.init(context=context)
    nodes: list[Node] = []
    recorder: BagRecorder | None = None
    try:
        nodes += [TargetScheduler(script, context=context), SimulatedTracker(geometry, path, run.tracker, log,
                                                                             context=context)]
        if bag is not None:
            nodes.append(Node("gaze_visual_pursuit_recorder", context=context, namespace=contract.DEFAULT_NAMESPACE))
            recorder = BagRecorder(nodes[-1], bag)
            nodes[-1].bag_recorder = recorder  # type: ignore[attr-defined]
        vision = [Parameter("cameras_file", value=str(run.cameras)),
                  Parameter("pixel_noise", value=run.tracker.pixel_noise),
                  Parameter("compensate_latency", value=run.compensate_latency),
                  *[Parameter(name, value=value) for name, value in run.vision_parameters]]
        nodes += suite_nodes(context, run.params, vision, _suite_readers() + 2 + (recorder is not None))
        run_loop(context, nodes, end_time=path.end, wall_timeout=wall_timeout)
    finally:
        if recorder is not None:
            recorder.close()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    return log, path


# --- the report ----------------------------------------------------------------------------

@dataclass(frozen=True)
class SegmentReport:
    """The numbers of one segment (SI units but pixels and degrees, which say so)."""

    name: str
    start: float  # [s] sim time
    duration: float
    from_time: float  # [s] the error counts from here
    rms_px: float
    max_px: float
    rms_deg: float
    max_deg: float
    frames: int
    frames_lost: int
    frames_by_camera: dict[str, int]
    first_detection: float | None = None  # new object: arrival of its first detection [s]
    settled_after: float | None = None  # new object: from the first detection to gaze_settled [s]
    saccade_minimum: float | None = None  # minimum time of the saccade of the pan joint [s]
    settle_bound: float | None = None  # 1.3 x minimum time + one frame [s]
    error_at_settled_px: float | None = None


def _settled_after(log: VisualLog, since: float, until: float) -> float | None:
    """The first rise of gaze_settled after the fall that follows `since`, before `until`.

    The fall is the saccade to the new object; the rise, its end.
    """
    fallen = False
    for when, value in log.settled:
        if since - 1e-9 <= when < until:
            fallen = fallen or not value
            if fallen and value:
                return when
    return None


def analyse(log: VisualLog, path: ObjectPath, run: VisualRun) -> list[SegmentReport]:
    """One report per segment of the path."""
    times, px, rad = np.array(log.times), np.array(log.errors_px), np.array(log.errors_rad)
    frame = 1.0 / run.tracker.frame_rate
    pan = load_axis_configs(*[p for p in run.params if "head" in p.name])["pan"]
    geometry = load_cameras(run.cameras)
    reports = []
    for segment, start in zip(path.segments, path.starts):
        end = start + segment.duration
        counted_from = start + (SETTLE_GRACE if segment.moving else 0.0)
        keep = (times >= counted_from - 1e-9) & (times < end - 1e-9)
        frames = [camera for t, camera in log.frames if start - 1e-9 <= t < end - 1e-9]
        by_camera = {name: frames.count(name) for name in sorted(set(frames)) if name}
        report = SegmentReport(
            segment.name, start, segment.duration, counted_from,
            float(np.sqrt(np.mean(px[keep] ** 2))) if keep.any() else math.nan,
            float(np.max(px[keep])) if keep.any() else math.nan,
            math.degrees(float(np.sqrt(np.mean(rad[keep] ** 2)))) if keep.any() else math.nan,
            math.degrees(float(np.max(rad[keep]))) if keep.any() else math.nan,
            len(frames), frames.count(""), by_camera)
        if segment.kind == "new":
            report = _new_object(report, log, path, geometry, pan, start, end, frame, times, px)
        reports.append(report)
    return reports


def _new_object(report: SegmentReport, log: VisualLog, path: ObjectPath, geometry: HeadGeometry, pan: AxisConfig,
                start: float, end: float, frame: float, times: np.ndarray, px: np.ndarray) -> SegmentReport:
    arrivals = [arrived for capture, arrived in log.arrivals if start - 1e-9 <= capture < end]
    if not arrivals:
        return report
    first = arrivals[0]
    settled = _settled_after(log, first, end)
    previous, new = path.point(geometry, start - 1e-3), path.point(geometry, start)
    assert new is not None  # the segment runs at its start
    goal = look_at(geometry, geometry.default_camera, new)[0]
    origin = 0.0 if previous is None else look_at(geometry, geometry.default_camera, previous)[0]
    bound = minimum_time(true_model(pan.plant), pan.plant.torque_constant, pan.max_current, origin, goal)
    error = None
    if settled is not None:
        error = float(px[int(np.searchsorted(times, settled))])
    return SegmentReport(**{**asdict(report), "first_detection": first,
                            "settled_after": None if settled is None else settled - first,
                            "saccade_minimum": bound, "settle_bound": 1.3 * bound + frame,
                            "error_at_settled_px": error})


def markdown(reports: Sequence[SegmentReport], run: VisualRun) -> str:
    """The report's table."""
    t = run.tracker
    lines = [f"tracker {t.frame_rate:g} Hz, latency {t.latency * 1e3:.0f} ms, noise {t.pixel_noise:g} px; "
             f"latency compensation {'on' if run.compensate_latency else 'off'}; cameras {run.cameras.name}", "",
             "| segment | counted from [s] | RMS [px] | max [px] | RMS [deg] | max [deg] | frames | lost | "
             "by camera | first detection -> settled [ms] | bound 1.3 T_min + frame [ms] |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in reports:
        settle = "" if r.first_detection is None else (
            "not settled" if r.settled_after is None else f"{r.settled_after * 1e3:.0f}")
        bound = "" if r.settle_bound is None else f"{r.settle_bound * 1e3:.0f}"
        cameras = ", ".join(f"{k} {v}" for k, v in r.frames_by_camera.items())
        lines.append(f"| {r.name} | {r.from_time:.2f} | {r.rms_px:.2f} | {r.max_px:.1f} | {r.rms_deg:.4f} | "
                     f"{r.max_deg:.3f} | {r.frames} | {r.frames_lost} | {cameras} | {settle} | {bound} |")
    return "\n".join(lines) + "\n"


def write_figure(log: VisualLog, path: ObjectPath, out: Path) -> Path:
    """The tele camera's image error over time, segments marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(10, 4))
    axis.semilogy(log.times, np.maximum(np.array(log.errors_px), 1e-3), linewidth=0.8)
    for start, segment in zip(path.starts, path.segments):
        axis.axvline(start, color="grey", linewidth=0.5)
        axis.text(start, 1e4, segment.name, fontsize=7, rotation=90, va="top")
    axis.set_xlabel("sim time [s]")
    axis.set_ylabel("tele image error [px]")
    axis.set_ylim(1e-2, 1e4)
    axis.grid(True, which="both", linewidth=0.3)
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out, dpi=120, bbox_inches="tight")
    plt.close(figure)
    return out


# --- command line --------------------------------------------------------------------------

def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The options, checked; the cameras file follows the plant unless given."""
    parser = argparse.ArgumentParser(prog="gaze-experiment visual-pursuit", description=__doc__.splitlines()[0])
    parser.add_argument("--params", action="append", type=Path, metavar="FILE",
                        help="parameter files (default config/suite.yaml config/head_3c.yaml)")
    parser.add_argument("--cameras", type=Path, default=None,
                        help="cameras file (default config/cameras_3c.yaml, or _5c for a head_5c plant)")
    parser.add_argument("--latency", type=float, default=0.04, help="capture to publish [s] (default 0.04)")
    parser.add_argument("--noise", type=float, default=0.5, help="pixel noise std [px] (default 0.5)")
    parser.add_argument("--frame-rate", type=float, default=30.0, help="[Hz] (default 30)")
    parser.add_argument("--uncompensated", action="store_true",
                        help="gaze_vision uses the angles at arrival, not at capture (compensate_latency false)")
    parser.add_argument("--segments", default=",".join(SEGMENT_KINDS),
                        help=f"comma separated, of {', '.join(SEGMENT_KINDS)}")
    parser.add_argument("--bag", type=Path, default=Path("out/bags"), help="directory for the bag")
    parser.add_argument("--out", type=Path, default=Path("out/report"), help="directory for the report")
    options = parser.parse_args(argv)
    try:
        defaults = [config_file("suite.yaml"), config_file("head_3c.yaml")]
    except GazeError as error:
        parser.error(str(error))
    options.params = [p.resolve() for p in (options.params or defaults)]
    for p in options.params:
        if not p.is_file():
            parser.error(f"{p}: no such file")
    if options.cameras is None:
        options.cameras = defaults[0].parent / ("cameras_5c.yaml" if "5c" in options.params[-1].name
                                                else "cameras_3c.yaml")
    for name, low, high in (("latency", 0.0, 1.0), ("noise", 0.0, 100.0), ("frame_rate", 1.0, 1000.0)):
        value = getattr(options, name)
        if not (math.isfinite(value) and low <= value <= high):
            parser.error(f"--{name.replace('_', '-')} {value}: allowed [{low:g}, {high:g}]")
    options.segments = options.segments.split(",")
    if any(kind not in SEGMENT_KINDS for kind in options.segments):
        parser.error(f"--segments {','.join(options.segments)}: each one of {', '.join(SEGMENT_KINDS)}")
    return options


def main(argv: Sequence[str] | None = None) -> int:
    """Run the experiment, print and write the report."""
    options = parse_args(argv)
    try:
        load_cameras(options.cameras)  # a bad file fails here, before the suite starts
        tracker = TrackerConfig(options.frame_rate, options.latency, max(options.noise, 1e-6))
        run = VisualRun(tuple(options.params), options.cameras.resolve(), tuple(default_segments(options.segments)),
                        tracker, not options.uncompensated)
        label = f"visual-pursuit-{options.params[-1].stem}{'-uncompensated' if options.uncompensated else ''}"
        bag = options.bag / label
        if bag.exists():
            raise VisualPursuitError(f"{bag}: exists already; choose another --bag directory or remove it")
        log, path = execute(run, bag)
    except (GazeError, KinematicsError) as error:
        print(f"gaze-experiment visual-pursuit: {error}", file=sys.stderr)
        return 2
    reports = analyse(log, path, run)
    options.out.mkdir(parents=True, exist_ok=True)
    figure = write_figure(log, path, options.out / "figures" / f"{label}.png")
    text = markdown(reports, run)
    report = options.out / f"{label}.md"
    report.write_text(f"# gaze-experiment visual-pursuit\n\n{text}\nbag {bag}; figure {figure}\n")
    (options.out / f"{label}.json").write_text(json.dumps([asdict(r) for r in reports], indent=2))
    print(text)
    print(f"report: {options.out / (label + '.md')}; bag {bag}; figure {figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
