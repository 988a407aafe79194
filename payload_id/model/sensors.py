"""Sensors as data: each output channel contributes one row to Cd, Cv, Ca (paper Eq. 13).

y = Cd dq + Cv dq' + Ca dq''  with q = [theta, eta_1..eta_n]. Kinds, their rows and units:

==================  ===============================  =========================  ========
kind                row                              quantity                   unit
==================  ===============================  =========================  ========
encoder             Cd = e_theta                     joint angle theta          rad
gyro                Cv = e_theta                     joint rate theta'          rad/s
modal_displacement  Cd = e_eta_i                     modal coordinate eta_i     m
modal_velocity      Cv = e_eta_i                     modal rate eta_i'          m/s
strain              Cd = [0, -(h/2) phi_i''(x)]      surface strain at x        m/m
deflection          Cd = [0, phi_i(x)]               link deflection w(x)       m
acceleration        Ca = [x, phi_i(x)]               lateral acceleration at x  m/s^2
==================  ===============================  =========================  ========

On the wire (docs/ros2.md, Topics): encoder/gyro are ``joint_states`` entry ``joint_1``
position/velocity (position absolute: theta0 + dtheta); modal kinds are ``link_states`` entry
``eta_<i>`` position/velocity; strain, deflection and acceleration are ``link_states`` entries named
after the channel, value in ``position``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from payload_id.model.manipulator import ManipulatorModel

KINDS = ("encoder", "gyro", "modal_displacement", "modal_velocity", "strain", "deflection",
         "acceleration")
UNITS = {"encoder": "rad", "gyro": "rad/s", "modal_displacement": "m", "modal_velocity": "m/s",
         "strain": "m/m", "deflection": "m", "acceleration": "m/s^2"}
JOINT_NAME = "joint_1"
JOINT_TOPIC = "joint_states"
LINK_TOPIC = "link_states"


class SensorConfigError(ValueError):
    """An invalid sensor configuration; the message names the channel and the problem.

    ``parameter``: the ROS parameter that holds the offending value (``sensors.positions``...).
    """

    def __init__(self, message: str, parameter: str = "sensors"):
        super().__init__(message)
        self.parameter = parameter


@dataclass(frozen=True)
class SensorChannel:
    """One measured output: ``name`` (unique), ``kind`` (see :data:`KINDS`), ``position`` x [m]
    along the link (strain, deflection, acceleration), ``mode`` 1-based (modal kinds)."""

    name: str
    kind: str
    position: float = 0.0
    mode: int = 0

    def __post_init__(self) -> None:
        if not self.name or not isinstance(self.name, str):
            raise SensorConfigError(f"sensor channel name must be a non-empty string: {self!r}",
                                    "sensors.names")
        if self.kind not in KINDS:
            raise SensorConfigError(f"sensor '{self.name}': kind {self.kind!r} is not one of {KINDS}",
                                    "sensors.kinds")
        if self.kind.startswith("modal") and self.mode < 1:
            raise SensorConfigError(f"sensor '{self.name}': modal kinds need mode >= 1, got {self.mode}",
                                    "sensors.modes")

    @property
    def unit(self) -> str:
        return UNITS[self.kind]

    @property
    def message_slot(self) -> tuple[str, str, str]:
        """(topic, JointState entry name, field) carrying this channel."""
        if self.kind == "encoder":
            return JOINT_TOPIC, JOINT_NAME, "position"
        if self.kind == "gyro":
            return JOINT_TOPIC, JOINT_NAME, "velocity"
        if self.kind == "modal_displacement":
            return LINK_TOPIC, f"eta_{self.mode}", "position"
        if self.kind == "modal_velocity":
            return LINK_TOPIC, f"eta_{self.mode}", "velocity"
        return LINK_TOPIC, self.name, "position"


@dataclass(frozen=True)
class SensorSet:
    """The ordered output channels of a plant or an identifier."""

    channels: tuple[SensorChannel, ...]

    def __post_init__(self) -> None:
        if not self.channels:
            raise SensorConfigError("the sensor set is empty: configure at least one channel")
        names = [c.name for c in self.channels]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise SensorConfigError(f"duplicate sensor channel names: {sorted(dup)}", "sensors.names")
        slots = [c.message_slot for c in self.channels]
        dup_slots = {s for s in slots if slots.count(s) > 1}
        if dup_slots:
            raise SensorConfigError(f"two channels map to the same message field: {sorted(dup_slots)}")

    def __len__(self) -> int:
        return len(self.channels)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.channels)

    def validate_for(self, model: ManipulatorModel) -> None:
        """Check every channel fits the model (mode index, position on the link)."""
        n, L = model.params.n_modes, model.params.length
        for c in self.channels:
            if c.kind.startswith("modal") and c.mode > n:
                raise SensorConfigError(
                    f"sensor '{c.name}': mode {c.mode} exceeds the model's n_modes = {n}",
                    "sensors.modes")
            if c.kind in ("strain", "deflection", "acceleration") and not 0.0 <= c.position <= L:
                raise SensorConfigError(
                    f"sensor '{c.name}': position {c.position} m is beyond the link [0, {L}] m",
                    "sensors.positions")

    def output_matrices(self, model: ManipulatorModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Cd, Cv, Ca), each (m, N)."""
        self.validate_for(model)
        N = model.n_dof
        m = len(self.channels)
        cd, cv, ca = np.zeros((m, N)), np.zeros((m, N)), np.zeros((m, N))
        shapes = model.shapes
        h = model.params.thickness
        for k, c in enumerate(self.channels):
            if c.kind == "encoder":
                cd[k, 0] = 1.0
            elif c.kind == "gyro":
                cv[k, 0] = 1.0
            elif c.kind == "modal_displacement":
                cd[k, c.mode] = 1.0
            elif c.kind == "modal_velocity":
                cv[k, c.mode] = 1.0
            elif c.kind == "strain":
                cd[k, 1:] = -(h / 2.0) * shapes.evaluate(c.position, 2)[:, 0]
            elif c.kind == "deflection":
                cd[k, 1:] = shapes.evaluate(c.position)[:, 0]
            elif c.kind == "acceleration":
                ca[k, 0] = c.position
                ca[k, 1:] = shapes.evaluate(c.position)[:, 0]
        return cd, cv, ca

    # --- configuration ---------------------------------------------------------------------
    @classmethod
    def from_lists(cls, names: Sequence[str], kinds: Sequence[str],
                   positions: Sequence[float] | None = None,
                   modes: Sequence[int] | None = None) -> "SensorSet":
        """From the parallel arrays of a ROS 2 params file (``sensors.names`` ...)."""
        m = len(names)
        positions = list(positions) if positions is not None and len(positions) else [0.0] * m
        modes = list(modes) if modes is not None and len(modes) else [0] * m
        for label, arr in (("sensors.kinds", kinds), ("sensors.positions", positions),
                           ("sensors.modes", modes)):
            if len(arr) != m:
                raise SensorConfigError(
                    f"{label} has {len(arr)} entries but sensors.names has {m}: they are parallel arrays",
                    label)
        return cls(tuple(SensorChannel(str(n), str(k), float(x), int(i))
                         for n, k, x, i in zip(names, kinds, positions, modes)))

    @classmethod
    def from_params(cls, params: Mapping[str, Any], prefix: str = "sensors") -> "SensorSet":
        return cls.from_lists(params[f"{prefix}.names"], params[f"{prefix}.kinds"],
                              params.get(f"{prefix}.positions"), params.get(f"{prefix}.modes"))

    def to_params(self, prefix: str = "sensors") -> dict[str, list]:
        return {f"{prefix}.names": list(self.names),
                f"{prefix}.kinds": [c.kind for c in self.channels],
                f"{prefix}.positions": [float(c.position) for c in self.channels],
                f"{prefix}.modes": [int(c.mode) for c in self.channels]}

    def subset(self, names: Iterable[str]) -> "SensorSet":
        by = {c.name: c for c in self.channels}
        missing = [n for n in names if n not in by]
        if missing:
            raise SensorConfigError(f"unknown sensor channels {missing}; configured: {list(by)}")
        return SensorSet(tuple(by[n] for n in names))


def full_state_sensors(n_modes: int) -> SensorSet:
    """All 2N states: theta, eta_1..n, theta', eta_1'..n' (the paper's outputs)."""
    ch = [SensorChannel("theta", "encoder")]
    ch += [SensorChannel(f"eta_{i}", "modal_displacement", mode=i) for i in range(1, n_modes + 1)]
    ch += [SensorChannel("theta_dot", "gyro")]
    ch += [SensorChannel(f"eta_{i}_dot", "modal_velocity", mode=i) for i in range(1, n_modes + 1)]
    return SensorSet(tuple(ch))


def strain_gauge_sensors(positions: Sequence[float] = (0.1, 0.4, 0.7)) -> SensorSet:
    """Joint encoder + rate gyro + strain gauges at ``positions`` [m]."""
    ch = [SensorChannel("theta", "encoder"), SensorChannel("theta_dot", "gyro")]
    ch += [SensorChannel(f"strain_{k}", "strain", position=float(x))
           for k, x in enumerate(positions, start=1)]
    return SensorSet(tuple(ch))
