"""Transport-free data that flows between the node logic and a runtime.

A runtime (rclpy, the built-in DDS runtime, or offline bag replay) converts ROS 2 messages to
these samples and back (see :mod:`payload_id.ros.convert`). Stamps are integer nanoseconds of
message (simulation) time, never wall time.
"""
from __future__ import annotations

from dataclasses import dataclass, field

#: Names of the topics, relative so that namespaces and remapping work (docs/ros2.md).
TOPIC_JOINT_STATES = "joint_states"
TOPIC_LINK_STATES = "link_states"
TOPIC_TRUTH = "payload/truth"
TOPIC_ESTIMATE = "payload/estimate"
TOPIC_COVARIANCE = "payload/covariance"
TOPIC_EIGENVALUES = "payload/eigenvalues"
TOPIC_DIAGNOSTICS = "/diagnostics"

#: ROS 2 message type of every topic.
TOPIC_TYPES = {
    TOPIC_JOINT_STATES: "sensor_msgs/msg/JointState",
    TOPIC_LINK_STATES: "sensor_msgs/msg/JointState",
    TOPIC_TRUTH: "geometry_msgs/msg/InertiaStamped",
    TOPIC_ESTIMATE: "geometry_msgs/msg/InertiaStamped",
    TOPIC_COVARIANCE: "std_msgs/msg/Float64MultiArray",
    TOPIC_EIGENVALUES: "std_msgs/msg/Float64MultiArray",
    TOPIC_DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
}
#: Every suite topic (relative names, except the absolute /diagnostics): what ``payload-id
#: record`` and the launch file's ``record:=true`` record by default.
SUITE_TOPICS: tuple[str, ...] = tuple(TOPIC_TYPES)

#: QoS per topic: ("reliable", depth, durability). Measurements: deep queue so a 1 kHz burst is
#: not overwritten; results: depth 1, transient local (latched).
MEASUREMENT_QOS_DEPTH = 1000
TOPIC_QOS = {
    TOPIC_JOINT_STATES: ("reliable", MEASUREMENT_QOS_DEPTH, "volatile"),
    TOPIC_LINK_STATES: ("reliable", MEASUREMENT_QOS_DEPTH, "volatile"),
    TOPIC_TRUTH: ("reliable", 1, "transient_local"),
    TOPIC_ESTIMATE: ("reliable", 1, "transient_local"),
    TOPIC_COVARIANCE: ("reliable", 1, "transient_local"),
    TOPIC_EIGENVALUES: ("reliable", 1, "transient_local"),
    TOPIC_DIAGNOSTICS: ("reliable", 1, "transient_local"),
}

#: Flow control between the nodes (not a measurement or result topic, so not in TOPIC_TYPES:
#: the launch file and recorders leave it out). The identifier's host publishes on
#: ``payload/progress`` a std_msgs/Header whose stamp says "every joint_states / link_states
#: sample stamped before this has been consumed" (0 = ready, nothing consumed yet) and whose
#: frame_id is the identifier's fully qualified node name; a simulator bounds how far it runs
#: ahead of the slowest such consumer (:func:`payload_id.ros.runtime.host_simulator`). Reliable,
#: transient local (a simulator that matches later still gets the latest values), depth 20: the
#: topic is keyless, so with depth 1 one consumer's report could overwrite another's in a
#: reader's queue (consumers also repeat their report every 0.5 s).
TOPIC_PROGRESS = "payload/progress"
CONTROL_TOPIC_TYPES = {TOPIC_PROGRESS: "std_msgs/msg/Header"}
CONTROL_TOPIC_QOS = {TOPIC_PROGRESS: ("reliable", 20, "transient_local")}


@dataclass(frozen=True)
class HeaderSample:
    """One std_msgs/Header: a stamp [ns] and a frame_id (used by ``payload/progress``)."""

    stamp_ns: int
    frame_id: str = ""


@dataclass(frozen=True)
class StateSample:
    """One sensor_msgs/JointState: named channels at one stamp.

    ``position``/``velocity``/``effort`` may be empty (ROS 2 convention for "not provided").
    """

    stamp_ns: int
    names: tuple[str, ...]
    position: tuple[float, ...] = ()
    velocity: tuple[float, ...] = ()
    effort: tuple[float, ...] = ()
    frame_id: str = ""


@dataclass(frozen=True)
class InertiaSample:
    """One geometry_msgs/InertiaStamped: payload mass [kg] and izz [kg m^2] about its CoM."""

    stamp_ns: int
    mass: float
    izz: float
    frame_id: str = ""
    ixx: float = 0.0
    iyy: float = 0.0
    ixy: float = 0.0
    ixz: float = 0.0
    iyz: float = 0.0
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class LabelledMatrix:
    """One std_msgs/Float64MultiArray with a 2-D layout: ``rows`` x ``cols`` labelled.

    Layout: dim[0] = (label=";".join(row_labels) or "rows", size=rows, stride=rows*cols),
    dim[1] = (label=";".join(col_labels), size=cols, stride=cols), data row-major.
    """

    row_labels: tuple[str, ...]
    col_labels: tuple[str, ...]
    data: tuple[float, ...]


@dataclass(frozen=True)
class DiagnosticSample:
    """One diagnostic_msgs/DiagnosticStatus inside a DiagnosticArray."""

    stamp_ns: int
    level: int  # 0 OK, 1 WARN, 2 ERROR, 3 STALE
    name: str
    message: str
    hardware_id: str = ""
    values: tuple[tuple[str, str], ...] = field(default_factory=tuple)


@dataclass(frozen=True)
class Publication:
    """What a node asks its runtime to publish: ``topic`` relative name and a sample."""

    topic: str
    sample: StateSample | InertiaSample | LabelledMatrix | DiagnosticSample
