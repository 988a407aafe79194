"""The simulator node: the flexible manipulator stepped one sample at a time, as ROS 2 samples.

Every :meth:`SimulatorNode.step` advances the plant by one sample dt = 1 / ``sample_rate`` and
returns three publications, all stamped with the simulation time t_k = k dt in integer
nanoseconds (``round(k * 1e9 / sample_rate)``, exact integer arithmetic):

``joint_states``   name ``[joint_1]``; position = theta0 + dtheta [rad] (absolute joint angle),
                   velocity = theta' [rad/s], effort = tau [N m] (the commanded torque, never
                   noisy). Position/velocity are the *measured* channels (encoder / gyro, with
                   noise) when the sensor set has them, else the true state.
``link_states``    one entry per link channel, named and filled by
                   :attr:`payload_id.model.sensors.SensorChannel.message_slot`: modal entries
                   ``eta_<i>`` carry position = eta_i [m] and velocity = eta_i' [m/s] (measured
                   where a channel is configured, else the true state); strain / deflection /
                   acceleration entries carry their value in ``position`` (their ``velocity`` is
                   0.0 when some other entry needs the velocity array, else the array is empty).
``payload/truth``  the simulated payload: mass m_e [kg], izz J_e [kg m^2] (never noisy).

Measurement noise (``noise_level``): zero-mean Gaussian, seeded by ``seed``, added to every
configured sensor channel, with standard deviation ``noise_level`` x RMS of that channel. The
RMS reference is computed once at start from a noise-free simulation of the *linearized* plant
with the *initial* payload, from rest, over one excitation period (``excitation.period``; if 0,
``excitation.duration``; if that is 0 too, 5 s) starting at ``excitation.start``. For the encoder
the RMS is that of the deviation dtheta from the working point, as in the paper. The noise
standard deviations stay fixed afterwards, also across a payload change.

Payload schedule (a capture event): at the first sample with t_k >= ``payload.change_time``
(< 0: never) the payload becomes (``payload.new_mass``, ``payload.new_inertia``); the plant
model is rebuilt with the new payload and continues from the current state (dq, dq').

Excitation: ``excitation.kind`` is one of paper | chirp | multisine | prbs. Each is switched on
for ``excitation.duration`` seconds (0 = always on) of every ``excitation.period`` seconds
(0 = once), from ``excitation.start``. The defaults are the paper's burst tau = 50 sin(3.5 t) on
0 <= t <= 1.8 s, repeated every 5 s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Any, Mapping

import numpy as np

from payload_id.config import (
    PAYLOAD_PARAMETERS,
    PLANT_PARAMETERS,
    SENSOR_PARAMETERS,
    TIME_PARAMETERS,
    plant_from_params,
    sensors_from_params,
)
from payload_id.model.manipulator import ManipulatorModel
from payload_id.model.parameters import PlantParameters
from payload_id.model.sensors import JOINT_NAME, JOINT_TOPIC, SensorSet
from payload_id.nodes.params import ParameterError, ParameterSpec, resolve
from payload_id.nodes.samples import (
    TOPIC_JOINT_STATES,
    TOPIC_LINK_STATES,
    TOPIC_TRUTH,
    InertiaSample,
    Publication,
    StateSample,
)
from payload_id.model.parameters import PAYLOAD_INERTIA_MAX, PAYLOAD_MASS_MAX
from payload_id.simulation.excitation import Chirp, Multisine, PaperBurst, Prbs
from payload_id.simulation.plant import Plant

EXCITATION_KINDS = ("paper", "chirp", "multisine", "prbs")
#: RMS reference duration [s] when the excitation has neither a period nor a duration.
DEFAULT_REFERENCE_DURATION_S = 5.0
_BLOCK = 1024  # samples of torque and noise drawn at once (keeps the per-step cost small)
#: default of ``discovery_quiet`` [s] (see payload_id.ros.runtime.host_simulator)
DEFAULT_DISCOVERY_QUIET_S = 0.1

SIMULATOR_OWN_PARAMETERS = [
    ParameterSpec("real_time_factor", 1.0,
                  "simulation speed: 1.0 = wall clock, > 1 faster, 0 = as fast as the readers "
                  "acknowledge and the identifiers consume (see max_backlog)", 0.0, 1e6),
    ParameterSpec("duration", 0.0, "simulated time [s] after which the node stops (0 = forever)",
                  0.0, 1e9),
    ParameterSpec("linear", False,
                  "true: the linearized plant (Eq. 12, exact ZOH); false: the nonlinear Eq. 9"),
    ParameterSpec("noise_level", 0.0,
                  "Gaussian measurement noise SD as a fraction of each channel's RMS (RMS of a "
                  "noise-free run of one excitation period with the initial payload)", 0.0, 10.0),
    ParameterSpec("seed", 0, "seed of the measurement noise (and of the PRBS)", 0, 2**31 - 1),
    ParameterSpec("excitation.kind", "paper", "joint torque excitation",
                  choices=EXCITATION_KINDS),
    ParameterSpec("excitation.amplitude", 50.0, "torque amplitude [N m] (peak)", 0.0, 1e9),
    ParameterSpec("excitation.frequency", 3.5, "paper: sine frequency [rad/s]", 0.0, 1e6),
    ParameterSpec("excitation.duration", 1.8,
                  "on-time [s] of every period (paper burst length, chirp sweep time); "
                  "0 = always on", 0.0, 1e9),
    ParameterSpec("excitation.period", 5.0,
                  "repeat period [s] of the excitation (0 = once)", 0.0, 1e9),
    ParameterSpec("excitation.start", 0.0, "time [s] the excitation starts", 0.0, 1e9),
    ParameterSpec("excitation.f0", 0.2, "chirp: start frequency [Hz]", 0.0, 1e6),
    ParameterSpec("excitation.f1", 20.0, "chirp: end frequency [Hz]", 0.0, 1e6),
    ParameterSpec("excitation.frequencies", [0.5, 1.0, 2.0, 4.7, 8.0, 15.0],
                  "multisine: frequencies [Hz] (Schroeder phases)", 0.0, 1e6),
    ParameterSpec("excitation.bit_time", 0.05, "prbs: bit duration [s]", 1e-6, 1e6),
    ParameterSpec("payload.change_time", -1.0,
                  "time [s] at which the payload changes (capture event); < 0 = never",
                  -1.0, 1e9),
    ParameterSpec("payload.new_mass", 150.0, "payload mass m_e [kg] after the change", 0.0,
                  PAYLOAD_MASS_MAX),
    ParameterSpec("payload.new_inertia", 300.0,
                  "payload inertia J_e [kg m^2] after the change", 0.0, PAYLOAD_INERTIA_MAX),
    ParameterSpec("frame_id", "", "header.frame_id of every published message"),
    ParameterSpec("ack_every", 100,
                  "real_time_factor 0: steps published between waits for the readers' "
                  "acknowledgements", 1, 1_000_000),
    ParameterSpec("wait_for_subscribers", 0,
                  "before the first step, wait until joint_states and link_states each have "
                  "this many subscribers, and a progress-reporting identifier among them is "
                  "ready, and no output topic's matched-subscriber count has changed for "
                  "discovery_quiet seconds "
                  "(0 = do not wait); set it when the identifier or a recorder must see the "
                  "first sample (demo, tests, launch files)", 0, 1000),
    ParameterSpec("discovery_quiet", DEFAULT_DISCOVERY_QUIET_S,
                  "wait_for_subscribers > 0: the output topics' matched-subscriber counts must "
                  "have been unchanged this long [s] before the first step (a subscriber's "
                  "readers match one by one; raise it on a slow or busy network so that a "
                  "recorder's later readers, e.g. payload/truth, also get the first sample)",
                  0.0, 60.0),
    ParameterSpec("wait_timeout", 30.0,
                  "longest wait [s] for wait_for_subscribers (then start anyway) and for a "
                  "flow-controlled consumer that makes no progress (then stop waiting for it)",
                  0.0, 1e6),
    ParameterSpec("max_backlog", 500,
                  "flow control: never run more than this many samples ahead of the slowest "
                  "identifier reporting on payload/progress (at real_time_factor > 0 the "
                  "simulation then falls behind the wall clock instead of overwriting unread "
                  "samples; the reader queues hold 1000); 0 = off, a free-running sensor",
                  0, 1000),
]


@dataclass(frozen=True)
class _Periodic:
    """``inner`` switched on for ``duration`` s (0 = always) of every ``period`` s (0 = once)."""

    inner: Any
    duration: float
    period: float
    start: float

    def __call__(self, t: np.ndarray) -> np.ndarray:
        s = np.asarray(t, dtype=float) - self.start
        if self.period > 0:
            s = np.where(s >= 0, np.mod(s, self.period), s)
        on = s >= 0
        if self.duration > 0:  # tolerance: t mod period rounds 11.8 mod 5 to 1.8 + 7e-16
            on &= s <= self.duration * (1.0 + 1e-12) + 1e-12
        return np.where(on, self.inner(np.where(on, s, 0.0)), 0.0)


def excitation_from_params(params: Mapping[str, Any]) -> _Periodic:
    """The torque excitation tau(t) [N m] of resolved simulator parameters."""
    g = lambda k: params[f"excitation.{k}"]  # noqa: E731
    kind, amp, duration, period = g("kind"), g("amplitude"), g("duration"), g("period")
    if period > 0 and duration > period:
        raise ParameterError("excitation.duration",
                             f"{duration} s is longer than excitation.period = {period} s")
    if kind == "paper":
        inner: Any = PaperBurst(amplitude=amp, frequency=g("frequency"), duration=math.inf)
    elif kind == "chirp":
        if duration <= 0:
            raise ParameterError("excitation.duration", "a chirp needs a sweep time > 0 s")
        inner = Chirp(amplitude=amp, f0=g("f0"), f1=g("f1"), duration=duration)
    elif kind == "multisine":
        freqs = tuple(g("frequencies"))
        if not freqs:
            raise ParameterError("excitation.frequencies", "a multisine needs >= 1 frequency")
        inner = Multisine(amplitude=amp, frequencies=freqs)
    else:
        inner = Prbs(amplitude=amp, bit_time=g("bit_time"), seed=params["seed"])
    return _Periodic(inner, duration, period, g("start"))


def stamp_ns(k: int, rate: Fraction) -> int:
    """Stamp [ns] of sample k at ``rate`` [Hz]: round(k * 1e9 / rate), exact integer arithmetic."""
    num = k * 1_000_000_000 * rate.denominator
    return (2 * num + rate.numerator) // (2 * rate.numerator)


@dataclass(frozen=True)
class _Layout:
    """Where each published array value comes from in v = [y_measured (m), x (2N)]."""

    index: np.ndarray       # into v, for [joint pos, joint vel, link pos..., link vel...]
    offset: np.ndarray      # added (theta0 for the joint position)
    link_names: tuple[str, ...]
    n_link_pos: int
    n_link_vel: int


def _layout(sensors: SensorSet, n_modes: int, theta0: float) -> _Layout:
    m = len(sensors)
    N = 1 + n_modes
    state_index = {"theta": (0, N)}  # entry -> (dq index, dq' index) in x
    for i in range(1, n_modes + 1):
        state_index[f"eta_{i}"] = (i, N + i)
    # measured slots: (topic, entry, field) -> channel row
    slot_row = {c.message_slot: r for r, c in enumerate(sensors.channels)}
    link_entries: list[str] = []
    for c in sensors.channels:
        topic, entry, _ = c.message_slot
        if topic != JOINT_TOPIC and entry not in link_entries:
            link_entries.append(entry)

    def source(topic: str, entry: str, fld: str, state_entry: str | None) -> int:
        row = slot_row.get((topic, entry, fld))
        if row is not None:
            return row
        if state_entry is None:
            return -1  # no value: 0.0
        return m + state_index[state_entry][0 if fld == "position" else 1]

    idx = [source(JOINT_TOPIC, JOINT_NAME, "position", "theta"),
           source(JOINT_TOPIC, JOINT_NAME, "velocity", "theta")]
    off = [theta0, 0.0]
    link_topic = next((c.message_slot[0] for c in sensors.channels
                       if c.message_slot[0] != JOINT_TOPIC), TOPIC_LINK_STATES)
    modal = [e if e in state_index else None for e in link_entries]
    pos = [source(link_topic, e, "position", s) for e, s in zip(link_entries, modal)]
    has_vel = any((link_topic, e, "velocity") in slot_row or s is not None
                  for e, s in zip(link_entries, modal))
    vel = [source(link_topic, e, "velocity", s) for e, s in zip(link_entries, modal)] \
        if has_vel else []
    idx += pos + vel
    off += [0.0] * (len(pos) + len(vel))
    return _Layout(np.array(idx, dtype=np.intp), np.array(off), tuple(link_entries),
                   len(pos), len(vel))


class SimulatorNode:
    """Node logic of the simulator (no transport): construct from raw parameters, then call
    :meth:`step` every ``period_s / real_time_factor`` seconds of wall time.

    ``params``: flat dotted parameter names -> raw values (params files, ``-p`` overrides);
    validated by :func:`payload_id.nodes.params.resolve` and the model's own checks. Raises
    :class:`~payload_id.nodes.params.ParameterError` naming the offending parameter.
    """

    NAME = "simulator"
    PARAMETERS: list[ParameterSpec] = (PLANT_PARAMETERS + PAYLOAD_PARAMETERS + SENSOR_PARAMETERS
                                       + TIME_PARAMETERS + SIMULATOR_OWN_PARAMETERS)
    OUTPUT_TOPICS = (TOPIC_JOINT_STATES, TOPIC_LINK_STATES, TOPIC_TRUTH)

    def __init__(self, params: Mapping[str, Any] | None = None):
        p = resolve(self.PARAMETERS, dict(params or {}))
        self.params = p
        self.plant_params: PlantParameters = plant_from_params(p)
        self.sensors: SensorSet = sensors_from_params(p, self.plant_params)
        self.excitation = excitation_from_params(p)
        self.new_payload = (p["payload.new_mass"], p["payload.new_inertia"])
        self.rate = Fraction(p["sample_rate"])
        self.dt = 1.0 / p["sample_rate"]
        self.period_s = self.dt
        self.real_time_factor: float = p["real_time_factor"]
        self.ack_every: int = p["ack_every"]
        self.wait_for_subscribers: int = p["wait_for_subscribers"]
        self.wait_timeout: float = p["wait_timeout"]
        self.discovery_quiet: float = p["discovery_quiet"]
        if self.wait_for_subscribers > 0 and self.discovery_quiet >= self.wait_timeout:
            raise ParameterError("discovery_quiet", f"{self.discovery_quiet:g} s is not shorter "
                                 f"than wait_timeout ({self.wait_timeout:g} s): the start-up "
                                 "wait would always run into its timeout")
        self.max_backlog: int = p["max_backlog"]
        self.linear: bool = p["linear"]
        self.frame_id: str = p["frame_id"]
        dur = p["duration"]
        self.n_steps: int | None = int(round(dur * p["sample_rate"])) if dur > 0 else None
        ct = p["payload.change_time"]
        self.change_step: int | None = (max(0, math.ceil(ct * p["sample_rate"] - 1e-9))
                                        if ct >= 0 else None)
        model = ManipulatorModel(self.plant_params)
        self.plant = Plant(model, self.sensors, self.dt, linear=self.linear)
        self.noise_std = p["noise_level"] * self._reference_rms(model)
        self._rng = np.random.default_rng(p["seed"])
        self._layout = _layout(self.sensors, self.plant_params.n_modes,
                               self.plant_params.working_point)
        self._has_noise = bool(np.any(self.noise_std > 0))
        self.payload = (self.plant_params.payload_mass, self.plant_params.payload_inertia)
        self.k = 0
        self._block_start = 0
        self._tau = np.zeros(0)
        self._noise = np.zeros((0, len(self.sensors)))

    # -- set-up ------------------------------------------------------------------------------

    def reference_duration(self) -> float:
        """Length [s] of the noise-free run that defines each channel's RMS."""
        p = self.params
        return (p["excitation.period"] or p["excitation.duration"]
                or DEFAULT_REFERENCE_DURATION_S)

    def _reference_rms(self, model: ManipulatorModel) -> np.ndarray:
        """RMS of every channel in a noise-free linear run of one excitation period."""
        n = max(1, int(round(self.reference_duration() / self.dt)))
        t = self.params["excitation.start"] + np.arange(n) * self.dt
        ref = Plant(model, self.sensors, self.dt, linear=True).simulate(self.excitation(t))
        return np.sqrt(np.mean(ref.y**2, axis=1))

    # -- runtime contract ----------------------------------------------------------------------

    @property
    def done(self) -> bool:
        """True once ``duration`` seconds have been simulated (never when duration is 0)."""
        return self.n_steps is not None and self.k >= self.n_steps

    @property
    def time_s(self) -> float:
        """Simulation time [s] of the next sample."""
        return self.k * self.dt

    def _refill(self) -> None:
        self._block_start = self.k
        t = (self.k + np.arange(_BLOCK)) * self.dt
        self._tau = np.asarray(self.excitation(t), dtype=float)
        if self._has_noise:
            self._noise = self._rng.standard_normal((_BLOCK, len(self.sensors))) * self.noise_std

    def _change_payload(self) -> None:
        mass, inertia = self.new_payload
        params = self.plant_params.with_payload(mass, inertia)
        x = self.plant.x.copy()
        self.plant = Plant(ManipulatorModel(params), self.sensors, self.dt, linear=self.linear,
                           x0=x)
        self.plant_params = params
        self.payload = (mass, inertia)

    def step(self) -> list[Publication]:
        """Simulate sample k (outputs at t_k with tau(t_k) held over [t_k, t_k+1)), advance."""
        k = self.k
        if k == self.change_step:
            self._change_payload()
        j = k - self._block_start
        if j >= self._tau.size or j < 0:
            self._refill()
            j = 0
        tau = float(self._tau[j])
        x = self.plant.x
        y = self.plant.step(tau)
        if self._has_noise:
            y = y + self._noise[j]
        lay = self._layout
        v = np.concatenate((y, x, (0.0,)))  # index -1 -> 0.0
        out = (v[lay.index] + lay.offset).tolist()
        self.k = k + 1
        stamp = stamp_ns(k, self.rate)
        fid = self.frame_id
        npos = lay.n_link_pos
        joint = StateSample(stamp, (JOINT_NAME,), (out[0],), (out[1],), (tau,), fid)
        link = StateSample(stamp, lay.link_names, tuple(out[2:2 + npos]),
                           tuple(out[2 + npos:]), (), fid)
        truth = InertiaSample(stamp, self.payload[0], self.payload[1], fid)
        return [Publication(TOPIC_JOINT_STATES, joint), Publication(TOPIC_LINK_STATES, link),
                Publication(TOPIC_TRUTH, truth)]


__all__ = ["EXCITATION_KINDS", "SIMULATOR_OWN_PARAMETERS", "SimulatorNode",
           "excitation_from_params", "stamp_ns"]
