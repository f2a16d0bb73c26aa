"""The loop's output as ROS 2 messages on the graph (besides the bag): a loop sink.

:class:`DdsSink` publishes per frame, on the topics of :class:`LiveTopics`, the gripper
target (PoseStamped, metres), the arm's joint trajectory (gripper-down IK, one point), the
finger command (``finger_joint`` rad, 0.0 open, 0.8 closed) and the flags; a hold step
publishes the flags only. :class:`LiveBagWriter` also logs the robot's joint states.

Method: docs/teleop.md, *The robot side* and *Live safety and latency*.
"""

from __future__ import annotations

import os
import sys
import time
from array import array
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from pipeline import rosmsg
from pipeline.live.dds import Graph, RawReader, RawWriter, deserialize
from pipeline.live.source import LiveSource
from pipeline.robot.kinematics import JOINT_NAMES, VP6242, default_robot
from pipeline.teleop.loop import Step
from pipeline.teleop.output import (
    FINGER_CLOSED_RAD,
    FINGER_JOINT,
    FINGER_OPEN_RAD,
    TOPIC_FLAGS,
    TOPIC_GRIPPER,
    TOPIC_TARGET,
    TOPIC_TYPES,
    TeleopBagWriter,
    finger_msg,
    pose_msg,
)
from pipeline.teleop.safety import Flag
from study.atomic import atomic_path

POSE: Final[str] = "geometry_msgs/msg/PoseStamped"
TRAJECTORY: Final[str] = "trajectory_msgs/msg/JointTrajectory"
ARRAY: Final[str] = "std_msgs/msg/Float64MultiArray"
JOINT_STATE: Final[str] = "sensor_msgs/msg/JointState"
UINT8: Final[str] = "std_msgs/msg/UInt8"


@dataclass(frozen=True)
class LiveTopics:
    """Output topic names (ROS 2 names; an empty name turns that output off)."""

    target: str = TOPIC_TARGET
    trajectory: str = "/arm_controller/joint_trajectory"
    finger_array: str = "/gripper_controller/commands"
    finger_state: str = TOPIC_GRIPPER
    flags: str = TOPIC_FLAGS

    def types(self) -> dict[str, str]:
        """topic -> ROS type of the outputs that are on."""
        pairs = ((self.target, POSE), (self.trajectory, TRAJECTORY),
                 (self.finger_array, ARRAY), (self.finger_state, JOINT_STATE),
                 (self.flags, UINT8))
        return {t: m for t, m in pairs if t}


#: the robot's joint states, as a robot driver publishes them (joint_state_broadcaster)
ROBOT_STATE_TOPIC: Final[str] = "/joint_states"


class LiveBagWriter(TeleopBagWriter):
    """The teleop bag (:class:`~pipeline.teleop.output.TeleopBagWriter`) plus the robot's
    joint states as they arrive (``robot_topic``, sensor_msgs/JointState, log time = their
    arrival), beside the commands."""

    def __init__(self, path: str | os.PathLike[str], meta: dict[str, str] | None = None,
                 robot_topic: str = ROBOT_STATE_TOPIC, chunk_size: int = 256 * 1024) -> None:
        super().__init__(path, meta=meta, chunk_size=chunk_size)
        self.robot_topic = robot_topic
        self.n_robot_states = 0

    def __enter__(self) -> LiveBagWriter:
        tmp = self._stack.enter_context(atomic_path(self.path, suffix=".mcap"))
        self._fh = self._stack.enter_context(open(tmp, "wb"))
        topics = {**TOPIC_TYPES, **({self.robot_topic: JOINT_STATE} if self.robot_topic
                                    else {})}
        self._writer = rosmsg.CdrWriter(self._fh, topics, self.chunk_size)
        return self

    def write_robot_state(self, cdr: bytes, arrival_ns: int) -> None:
        """Log one received JointState (its CDR, re-encoded as the bag's other messages)."""
        if self._writer is None or not self.robot_topic:
            return
        msg = deserialize(cdr, JOINT_STATE)
        self._writer.write(self.robot_topic, msg, int(arrival_ns), self.n_robot_states)
        self.n_robot_states += 1


def trajectory_msg(q: np.ndarray, joint_names: tuple[str, ...], dt_ns: int) -> Any:
    """A one-point JointTrajectory to joints ``q`` (rad), ``dt_ns`` from its receipt."""
    t = rosmsg.types()
    sec, nanosec = divmod(int(dt_ns), 1_000_000_000)
    point = t["trajectory_msgs/msg/JointTrajectoryPoint"](
        positions=np.asarray(q, np.float64), velocities=np.zeros(0),
        accelerations=np.zeros(0), effort=np.zeros(0),
        time_from_start=t["builtin_interfaces/msg/Duration"](sec=sec, nanosec=nanosec))
    return t[TRAJECTORY](header=rosmsg.header_msg(0, ""), joint_names=list(joint_names),
                         points=[point])


def finger_array_msg(position: float) -> Any:
    t = rosmsg.types()
    layout = t["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
    return t[ARRAY](layout=layout, data=np.array([position], np.float64))


#: per-frame latency columns of the live line and the summary's ``stages``, in pipeline order
#: (``publish``: this sink's own time; ``arrival_to_publish``: the depth message's arrival
#: to the last of its commands published)
LIVE_STAGES: Final[tuple[str, ...]] = ("transport", "decode", "crop", "classify", "control",
                                       "publish", "arrival_to_publish")


class DdsSink:
    """Loop sink publishing each :class:`~pipeline.teleop.loop.Step` (stage ``publish``)."""

    stage = "publish"

    def __init__(self, graph: Graph, topics: LiveTopics = LiveTopics(), fps: float = 30.0,
                 robot: VP6242 | None = None, source: LiveSource | None = None,
                 status_every_s: float = 0.0, bag: LiveBagWriter | None = None) -> None:
        self.topics = topics
        self.robot = robot if robot is not None else default_robot()
        self.joint_names = JOINT_NAMES
        self.dt_ns = int(round(1e9 / fps))
        self.writers: dict[str, RawWriter] = {
            topic: graph.writer(topic, msgtype, reliable=True, depth=10)
            for topic, msgtype in sorted(topics.types().items())}
        self.n_published = 0
        self.bag = bag  # logs the robot's joint states (its robot_topic) when given
        self.robot_reader: RawReader | None = None
        if bag is not None and bag.robot_topic:
            self.robot_reader = graph.reader(bag.robot_topic, JOINT_STATE, wait=False,
                                             depth=64, reliable=False)
        self.nominal_fps = float(fps)
        self.status_every_s = status_every_s
        self._status_t0: float | None = None
        self._status_n = 0
        self.source = source  # a LiveSource: its last frame's transport time is logged
        self.stage_ns: dict[str, array[int]] = {k: array("q") for k in LIVE_STAGES}
        self.ik_failures = 0  # targets without a gripper-down IK solution
        self.hold_steps = 0  # hold steps published (flags only)

    def _send(self, topic: str, msg: Any, msgtype: str, _stamp_ns: int) -> None:
        if topic:
            self.writers[topic].write(rosmsg.serialize(msg, msgtype))

    def write(self, step: Step) -> None:
        ns, tp = step.stamp_ns, self.topics
        if step.flags & Flag.NO_INPUT:  # a hold step: the flags alone
            self._send(tp.flags, rosmsg.types()[UINT8](data=int(step.flags)), UINT8, ns)
            self.hold_steps += 1
            if self.status_every_s:
                self._status()
            return
        t0 = time.perf_counter_ns()
        if step.target is not None:
            self._send(tp.target, pose_msg(ns, step.target), POSE, ns)
            if tp.trajectory:
                q, ok = self.robot.down_ik(np.asarray(step.target, float)[None])
                if ok[0]:
                    self._send(tp.trajectory, trajectory_msg(q[0], self.joint_names,
                                                             self.dt_ns), TRAJECTORY, ns)
                else:
                    self.ik_failures += 1
        position = FINGER_CLOSED_RAD if step.closed else FINGER_OPEN_RAD
        self._send(tp.finger_array, finger_array_msg(position), ARRAY, ns)
        self._send(tp.finger_state, finger_msg(ns, position), JOINT_STATE, ns)
        self._send(tp.flags, rosmsg.types()[UINT8](data=int(step.flags)), UINT8, ns)
        published = time.time_ns()
        self.n_published += 1
        lat, rec = step.latency_ns, self.stage_ns
        for k in LIVE_STAGES[:-2]:
            if k in lat:
                rec[k].append(lat[k])
        rec["publish"].append(time.perf_counter_ns() - t0)
        if self.source is not None:
            rec["arrival_to_publish"].append(published - int(self.source.last_arrival_ns))
        if self.robot_reader is not None and self.bag is not None:
            for cdr, _src, arrival in self.robot_reader.take():
                self.bag.write_robot_state(cdr, arrival)
        if self.status_every_s:
            self._status()

    def _status(self) -> None:
        """Every ``status_every_s``: one terminal line (frame rate, each stage's median
        latency, drops, holds); a warning on stderr when the rate is below 90 % of the
        nominal one."""
        now = time.monotonic()
        if self._status_t0 is None:
            self._status_t0, self._status_n = now, self.n_published
            return
        dt = now - self._status_t0
        if dt < self.status_every_s:
            return
        fps = (self.n_published - self._status_n) / dt
        k = max(1, self.n_published - self._status_n)
        medians = []
        for stage in LIVE_STAGES:
            recent = np.frombuffer(self.stage_ns[stage], np.int64)[-k:]
            if recent.size:
                medians.append(f"{stage.replace('_', ' ')} {np.median(recent) / 1e6:.2f}")
        dropped = getattr(self.source, "dropped_frames", 0)
        print(f"live: {self.n_published} frames, {fps:.1f} fps; ms (median): "
              f"{', '.join(medians)}; dropped {dropped}, held {self.hold_steps}", flush=True)
        if fps < 0.9 * self.nominal_fps:
            print(f"warning: live: {fps:.1f} fps, below the nominal {self.nominal_fps:g}",
                  file=sys.stderr, flush=True)
        self._status_t0, self._status_n = now, self.n_published

    def summary(self) -> dict[str, Any]:
        """Published frames, hold steps, IK failures; latency (ms: median, p99, max) of each
        stage (:data:`LIVE_STAGES`), with ``transport`` (DDS source time of the depth frame
        to its arrival) and ``arrival_to_publish`` (its arrival to the last of its commands
        published) also at the top level."""
        stages = {k: _stats(v) for k, v in self.stage_ns.items() if len(v)}
        return {"published_frames": self.n_published, "hold_steps": self.hold_steps,
                "ik_failures": self.ik_failures,
                "robot_states_logged": self.bag.n_robot_states if self.bag else 0,
                "topics": self.topics.types(), "transport": stages.get("transport"),
                "arrival_to_publish": stages.get("arrival_to_publish"), "stages": stages}


def _stats(ns: array[int]) -> dict[str, float] | None:
    if not len(ns):
        return None
    ms = np.frombuffer(ns, np.int64) / 1e6
    return {"median_ms": float(np.median(ms)), "p99_ms": float(np.percentile(ms, 99)),
            "max_ms": float(ms.max())}


__all__ = ["FINGER_JOINT", "LIVE_STAGES", "ROBOT_STATE_TOPIC", "DdsSink", "LiveBagWriter",
           "LiveTopics", "finger_array_msg", "trajectory_msg"]
