"""The :class:`~payload_id.ros.runtime.Runtime` on rclpy (ROS 2 Humble or newer).

Thin by design: rclpy does the ROS work (``--ros-args`` namespaces, remappings, ``--params-file``
and ``-p`` overrides, topic name resolution, QoS, logging), this module only

- declares every :class:`~payload_id.nodes.params.ParameterSpec` of a node with a typed
  ``ParameterDescriptor`` (ranges, choices, read-only) and hands the values to
  :func:`payload_id.nodes.params.resolve` through :attr:`RclpyRuntime.params`;
- converts samples <-> rclpy messages with :mod:`payload_id.ros.convert`;
- applies ``samples.TOPIC_QOS``;
- runs a ``SingleThreadedExecutor`` until :meth:`RclpyRuntime.shutdown`, SIGINT or SIGTERM.

Signals: rclpy's own handlers (Humble ``rclpy/src/rclpy/signal_handler.cpp``) shut the context
down on SIGINT/SIGTERM, after which nothing can be published; the identifier publishes its
final results *after* ``spin()`` returns. So the context is initialised with
``SignalHandlerOptions.NO`` and :meth:`RclpyRuntime.spin` installs Python handlers that only stop
the loop: Ctrl-C or ``ros2 launch`` stopping the node exits 0 and loses no result. Call
:meth:`RclpyRuntime.close` (or use the runtime as a context manager) when the host returns.

rclpy and the message packages are imported lazily, so this module imports on machines without
ROS 2; :func:`rclpy_available` says whether it can be used.
"""
from __future__ import annotations

import array
import importlib
import math
import signal
import sys
import threading
from typing import Any, Callable, Sequence

from payload_id.nodes.params import ParameterError, ParameterSpec
from payload_id.ros.acks import wait_in_slices
from payload_id.nodes.samples import CONTROL_TOPIC_QOS, TOPIC_QOS

__all__ = [
    "SPIN_POLL_S",
    "RclpyRuntime",
    "RclpyPublisher",
    "rclpy_available",
    "parameter_type_name",
    "message_class",
    "qos_profile",
]

#: Longest the executor blocks in one ``spin_once``; bounds how late a signal is noticed
#: (Python runs signal handlers only between bytecodes, not inside ``rcl_wait``).
SPIN_POLL_S = 0.1

#: Parameters rclpy itself declares or consumes; never reported as unknown.
_ROS_PARAMETERS = ("use_sim_time", "start_type_description_service")
_ROS_PARAMETER_PREFIXES = ("qos_overrides.",)

_INT64_MIN, _INT64_MAX = -(2**63), 2**63 - 1
_FLOAT_MAX = sys.float_info.max

_SCALAR_TYPE_NAMES = {bool: "BOOL", int: "INTEGER", float: "DOUBLE", str: "STRING"}


def rclpy_available() -> bool:
    """True if rclpy (with its C extension, i.e. a sourced ROS 2 environment) imports."""
    try:
        importlib.import_module("rclpy.node")
    except Exception:  # ImportError, or a broken/unsourced installation failing to load
        return False
    return True


def parameter_type_name(spec: ParameterSpec) -> str:
    """Name of the ``rclpy.parameter.Parameter.Type`` member a spec is declared with.

    ``float`` -> ``DOUBLE``, ``[1.0]`` -> ``DOUBLE_ARRAY``, ``[]`` with ``list_type=str`` ->
    ``STRING_ARRAY``. (rclpy would infer ``BYTE_ARRAY`` from an empty list, Humble
    ``rclpy/parameter.py:56-58``, which then rejects every real value.)
    """
    if isinstance(spec.default, list):
        element = spec.element_type
        if element not in _SCALAR_TYPE_NAMES:
            raise TypeError(f"{spec.name}: unsupported list element type {element}")
        return _SCALAR_TYPE_NAMES[element] + "_ARRAY"
    if type(spec.default) not in _SCALAR_TYPE_NAMES:
        raise TypeError(f"{spec.name}: unsupported parameter type {type(spec.default)}")
    return _SCALAR_TYPE_NAMES[type(spec.default)]


def _typed_default(spec: ParameterSpec) -> Any:
    """The default, list elements coerced to the element type (``[0, 1]`` -> ``[0.0, 1.0]``)."""
    if isinstance(spec.default, list):
        element = spec.element_type
        return [element(v) for v in spec.default]
    return spec.default


def _constraints_text(spec: ParameterSpec) -> str:
    """Human-readable constraints for ``ParameterDescriptor.additional_constraints``."""
    parts = []
    if spec.choices is not None:
        parts.append("one of: " + ", ".join(spec.choices))
    if spec.minimum is not None or spec.maximum is not None:
        lo = "-inf" if spec.minimum is None else repr(spec.minimum)
        hi = "inf" if spec.maximum is None else repr(spec.maximum)
        what = "each element" if isinstance(spec.default, list) else "value"
        parts.append(f"{what} in [{lo}, {hi}]")
    return "; ".join(parts)


def message_class(msgtype: str) -> type:
    """The rclpy message class of a ROS 2 type name such as ``sensor_msgs/msg/JointState``."""
    try:
        package, kind, name = msgtype.split("/")
    except ValueError:
        raise ValueError(f"expected 'package/msg/Name', got {msgtype!r}") from None
    if kind != "msg":
        raise ValueError(f"expected a message type 'package/msg/Name', got {msgtype!r}")
    module = importlib.import_module(f"{package}.msg")
    return getattr(module, name)


def qos_profile(topic: str) -> Any:
    """``rclpy.qos.QoSProfile`` of a suite topic, from ``samples.TOPIC_QOS`` (or the
    flow-control topics of ``samples.CONTROL_TOPIC_QOS``)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    try:
        reliability, depth, durability = {**TOPIC_QOS, **CONTROL_TOPIC_QOS}[topic]
    except KeyError:
        raise KeyError(f"no QoS defined for topic {topic!r} in samples.TOPIC_QOS") from None
    reliabilities = {"reliable": ReliabilityPolicy.RELIABLE,
                     "best_effort": ReliabilityPolicy.BEST_EFFORT}
    durabilities = {"volatile": DurabilityPolicy.VOLATILE,
                    "transient_local": DurabilityPolicy.TRANSIENT_LOCAL}
    return QoSProfile(
        reliability=reliabilities[reliability],
        history=HistoryPolicy.KEEP_LAST,
        depth=int(depth),
        durability=durabilities[durability],
    )


def _rclpy_byte(value: int) -> bytes:
    """rclpy stores a ``byte`` field as ``bytes`` of length 1."""
    return bytes([value])


def _message_family(convert: Any) -> Any:
    """``convert.MessageFamily`` of the rclpy message classes (the only coupling point)."""
    constructors = {t: message_class(t) for t in convert.REQUIRED_TYPES}
    return convert.MessageFamily("rclpy", constructors, byte=_rclpy_byte)


class RclpyPublisher:
    """:class:`~payload_id.ros.runtime.SamplePublisher` over an ``rclpy.publisher.Publisher``."""

    def __init__(self, runtime: "RclpyRuntime", publisher: Any, msgtype: str):
        self._runtime = runtime
        self.publisher = publisher
        self.msgtype = msgtype
        self._acks_unsupported = False

    def publish(self, sample: Any) -> None:
        """Convert ``sample`` with ``convert.to_message`` and publish it."""
        rt = self._runtime
        self.publisher.publish(rt._convert.to_message(self.msgtype, sample, rt._family))

    def matched_subscriptions(self) -> int:
        """``Publisher.get_subscription_count()``: matched subscriptions right now."""
        return int(self.publisher.get_subscription_count())

    def wait_for_acks(self, timeout_s: float) -> bool:
        """``Publisher.wait_for_all_acked`` (Humble ``rclpy/publisher.py:105``), in slices of
        :data:`~payload_id.ros.acks.ACK_WAIT_SLICE_S` while the node spins (the binding waits
        with the GIL held, ``publisher.cpp``, and Python's signal handlers wait for it), giving
        up once SIGINT/SIGTERM or :meth:`RclpyRuntime.shutdown` stopped the spin.

        Returns False (and warns once) if the RMW does not implement it.
        """
        from rclpy.duration import Duration

        if self._acks_unsupported:
            return False
        rt = self._runtime
        try:
            return wait_in_slices(
                lambda s: bool(self.publisher.wait_for_all_acked(Duration(seconds=s))),
                float(timeout_s), lambda: rt._spinning and rt._stop)
        except RuntimeError as exc:  # rclpy's RCLError derives from RuntimeError
            self._acks_unsupported = True
            self._runtime.log("warn", f"wait_for_all_acked failed on {self.msgtype}: {exc}; "
                              "continuing without flow control")
            return False


class RclpyRuntime:
    """Hosts one node on rclpy: ``rclpy.init`` on a private context, one ``rclpy.node.Node``.

    ``args`` are the process arguments (default ``sys.argv``); everything after ``--ros-args``
    is handled by rcl (``-r __ns:=/robot``, ``--params-file f.yaml``, ``-p name:=value``).
    ``parameters`` are the node's ``PARAMETERS``; their values (params file and ``-p``
    overrides applied by rclpy) end up in :attr:`params` for
    :func:`payload_id.nodes.params.resolve`. Raises
    :class:`~payload_id.nodes.params.ParameterError` if rclpy rejects an override (wrong type,
    out of range).
    """

    def __init__(self, node_name: str, parameters: Sequence[ParameterSpec] = (),
                 *, args: list[str] | None = None):
        import rclpy
        from rclpy.clock import Clock, ClockType
        from rclpy.context import Context
        from rclpy.exceptions import ParameterException
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.signals import SignalHandlerOptions

        self._convert = importlib.import_module("payload_id.ros.convert")
        self._context = Context()
        rclpy.init(args=args, context=self._context,
                   signal_handler_options=SignalHandlerOptions.NO)
        self._publishers: list[RclpyPublisher] = []
        self._subscriptions: dict[str, Any] = {}
        self._stop = False
        self._spinning = False
        self._closed = False
        try:
            try:
                self.node = Node(node_name, context=self._context)
            except ParameterException as exc:
                # the one parameter rclpy declares inside Node() (node.py:224 -> TimeSource,
                # time_source.py:83, statically BOOL): -p use_sim_time:=1 lands here
                raise ParameterError("use_sim_time", f"{exc} (use true or false)") from None
            self.node_name: str = self.node.get_name()
            self._logger = self.node.get_logger()
            self._family = _message_family(self._convert)
            # Timers pace the simulator against real time, also under use_sim_time.
            self._timer_clock = Clock(clock_type=ClockType.STEADY_TIME)
            self.params: dict[str, Any] = self._declare_parameters(parameters)
            self._executor = SingleThreadedExecutor(context=self._context)
            self._executor.add_node(self.node)
        except BaseException:
            self._context.try_shutdown()
            raise

    # -- parameters -------------------------------------------------------------------------

    def _descriptor(self, spec: ParameterSpec) -> Any:
        from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

        descriptor = ParameterDescriptor(
            description=spec.description,
            additional_constraints=_constraints_text(spec),
            read_only=spec.read_only,
        )
        bounded = spec.minimum is not None or spec.maximum is not None
        type_name = parameter_type_name(spec)
        if bounded and type_name == "DOUBLE":
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=-_FLOAT_MAX if spec.minimum is None else float(spec.minimum),
                to_value=_FLOAT_MAX if spec.maximum is None else float(spec.maximum),
                step=0.0)]
        elif bounded and type_name == "INTEGER":
            descriptor.integer_range = [IntegerRange(
                from_value=_INT64_MIN if spec.minimum is None else math.ceil(spec.minimum),
                to_value=_INT64_MAX if spec.maximum is None else math.floor(spec.maximum),
                step=1)]
        return descriptor

    def _declare_parameters(self, specs: Sequence[ParameterSpec]) -> dict[str, Any]:
        from rclpy.exceptions import (InvalidParameterTypeException,
                                      InvalidParameterValueException,
                                      ParameterUninitializedException)
        from rclpy.parameter import Parameter

        values: dict[str, Any] = {}
        for spec in specs:
            type_name = parameter_type_name(spec)
            if isinstance(spec.default, list) and not spec.default:
                default: Any = Parameter.Type[type_name]  # typed declaration, no value
            else:
                default = _typed_default(spec)
            try:
                self.node.declare_parameter(spec.name, default, self._descriptor(spec))
            except InvalidParameterTypeException as exc:
                hint = (" (ROS 2 parameters are statically typed: write floats with a decimal "
                        "point, e.g. 1.0 not 1)" if type_name.startswith("DOUBLE") else "")
                raise ParameterError(spec.name, f"{exc}{hint}") from None
            except InvalidParameterValueException as exc:
                raise ParameterError(spec.name, str(exc)) from None
            try:
                value = self.node.get_parameter(spec.name).value
            except ParameterUninitializedException:
                # Statically typed and unset: an empty-list default without override, or an
                # override without value (what rclpy makes of an rcl variant with no value set,
                # e.g. an empty YAML sequence; Humble rclpy/src/rclpy/node.cpp:207-254).
                value = []
            if isinstance(value, (tuple, array.array)):
                value = list(value)
            values[spec.name] = value
        # rcl drops overrides nobody declares; hand them to resolve() so a typo is an error
        # (Node._parameter_overrides: Humble rclpy/node.py:203, private, hence getattr).
        overrides = getattr(self.node, "_parameter_overrides", {}) or {}
        for name, param in overrides.items():
            if (name not in values and name not in _ROS_PARAMETERS
                    and not name.startswith(_ROS_PARAMETER_PREFIXES)):
                values[name] = getattr(param, "value", param)
        return values

    # -- Runtime protocol -------------------------------------------------------------------

    def create_publisher(self, topic: str, msgtype: str) -> RclpyPublisher:
        """Publisher on ``topic`` (relative names resolve against the node namespace)."""
        pub = self.node.create_publisher(message_class(msgtype), topic, qos_profile(topic))
        wrapped = RclpyPublisher(self, pub, msgtype)
        self._publishers.append(wrapped)
        return wrapped

    def create_subscription(self, topic: str, msgtype: str,
                            callback: Callable[[Any], None]) -> Any:
        """Subscription whose callback receives ``convert.to_sample(msgtype, msg)``.

        A message the conversion rejects (``ValueError``/``TypeError``) is logged and dropped.
        """
        convert = self._convert

        def on_message(msg: Any) -> None:
            try:
                sample = convert.to_sample(msgtype, msg)
            except (ValueError, TypeError) as exc:
                self.log("warn", f"dropping malformed {msgtype} on {topic}: {exc}")
                return
            callback(sample)

        sub = self.node.create_subscription(message_class(msgtype), topic, on_message,
                                            qos_profile(topic))
        self._subscriptions[topic] = sub
        return sub

    @property
    def fully_qualified_name(self) -> str:
        """``Node.get_fully_qualified_name()``."""
        return str(self.node.get_fully_qualified_name())

    def count_publishers(self, topic: str) -> int:
        """``Node.count_publishers`` of the topic this node subscribes as ``topic``: the
        subscription's resolved (remapped) ``topic_name``, since ``count_publishers`` does not
        remap."""
        sub = self._subscriptions.get(topic)
        name = getattr(sub, "topic_name", None) or topic
        return int(self.node.count_publishers(name))

    def create_timer(self, period_s: float, callback: Callable[[], None]) -> Any:
        """Timer on a steady (wall) clock: it paces the simulator, which defines sim time."""
        return self.node.create_timer(period_s, callback, clock=self._timer_clock)

    def spin(self) -> None:
        """Execute callbacks until :meth:`shutdown`, SIGINT/SIGTERM, or context shutdown."""
        from rclpy.executors import ExternalShutdownException

        restore = self._install_signal_handlers()
        self._spinning = True
        try:
            while not self._stop and self._context.ok():
                self._executor.spin_once(timeout_sec=SPIN_POLL_S)
        except KeyboardInterrupt:  # second Ctrl-C, or one arriving outside our handler
            pass
        except ExternalShutdownException:  # somebody shut the context down
            pass
        finally:
            self._spinning = False
            restore()

    def shutdown(self) -> None:
        """Make :meth:`spin` return (safe from inside a callback); the node stays usable."""
        self._stop = True
        self._executor.wake()

    def log(self, level: str, message: str) -> None:
        """Log through ``node.get_logger()``; level 'debug' | 'info' | 'warn' | 'error' |
        'fatal'.

        One call site per severity: rclpy keys a logging call by its caller's frame (function,
        file, line, bytecode offset) and raises ``ValueError('Logger severity cannot be changed
        between calls.')`` when one site logs at two severities (rclpy/impl/rcutils_logger.py,
        ``CallerId`` and ``RcutilsLogger.log`` on Humble), so a single
        ``getattr(logger, method)(message)`` would fail on the second message of another
        severity."""
        lg = self._logger
        if level == "debug":
            lg.debug(message)
        elif level == "info":
            lg.info(message)
        elif level in ("warn", "warning"):
            lg.warning(message)
        elif level == "error":
            lg.error(message)
        elif level == "fatal":
            lg.fatal(message)
        else:
            raise ValueError(f"unknown log level {level!r}")

    # -- lifetime ---------------------------------------------------------------------------

    def close(self, ack_timeout_s: float = 1.0) -> None:
        """Wait briefly for readers to acknowledge, destroy the node, shut the context down."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._context.ok():
                for pub in self._publishers:
                    pub.wait_for_acks(ack_timeout_s)
            self._executor.shutdown(timeout_sec=ack_timeout_s)
            self.node.destroy_node()
        finally:
            self._context.try_shutdown()

    def __enter__(self) -> "RclpyRuntime":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _install_signal_handlers(self) -> Callable[[], None]:
        """SIGINT/SIGTERM stop :meth:`spin`; returns a function restoring the old handlers."""
        if threading.current_thread() is not threading.main_thread():
            return lambda: None

        def handler(signum: int, frame: Any) -> None:
            if self._stop and signum == signal.SIGINT:
                raise KeyboardInterrupt  # asked twice: stop right now
            self._stop = True

        old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}

        def restore() -> None:
            for s, h in old.items():
                signal.signal(s, h)

        return restore
