"""RclpyRuntime and launch/payload_id.launch.py against fakes of rclpy, launch and launch_ros.

rclpy cannot be installed here, so the fakes below reproduce the *behaviour* of the Humble
sources the runtime relies on, with the same signatures; every fake cites the file:line it
mirrors in ros2/rclpy branch ``humble`` (commit b488272b1ba8), ros2/launch and ros2/launch_ros
branch ``humble``, rosidl_python ``humble`` (generated message classes) and rcl ``humble``.
The real :mod:`payload_id.ros.convert` is used, with fake message classes that check field
types the way rosidl-generated Python classes do.
"""
from __future__ import annotations

import array
import enum
import importlib.util
import math
import os
import py_compile
import re
import signal
import sys
import types
from pathlib import Path
from typing import Any

import pytest

from payload_id.config import DEFAULT_MSG_CONFIG
from payload_id.nodes.params import ParameterError, ParameterSpec, resolve
from payload_id.nodes.samples import (
    TOPIC_COVARIANCE,
    TOPIC_DIAGNOSTICS,
    TOPIC_ESTIMATE,
    TOPIC_JOINT_STATES,
    TOPIC_LINK_STATES,
    TOPIC_QOS,
    TOPIC_TRUTH,
    TOPIC_TYPES,
    DiagnosticSample,
    InertiaSample,
    LabelledMatrix,
    Publication,
    StateSample,
)
from payload_id.ros import runtime as host
from payload_id.ros.rclpy_runtime import SPIN_POLL_S, RclpyRuntime, qos_profile, rclpy_available

REPO = Path(__file__).resolve().parent.parent
LAUNCH_FILE = REPO / "launch" / "payload_id.launch.py"


# =============================================================================================
# fake rclpy


class World:
    """What the fakes record, and the parameter overrides rcl would have parsed from args."""

    def __init__(self) -> None:
        self.overrides: dict[str, Any] = {}  # None = '[]' in a params file (no rcl variant)
        self.init_calls: list[dict] = []
        self.nodes: list[Any] = []
        self.executors: list[Any] = []
        self.ack_result: Any = True
        self.shutdown_during_next_wait = False  # context shut down while rcl_wait blocks


class ParameterType:
    """rcl_interfaces/msg/ParameterType constants (rcl_interfaces humble ParameterType.msg)."""

    PARAMETER_NOT_SET = 0
    PARAMETER_BOOL = 1
    PARAMETER_INTEGER = 2
    PARAMETER_DOUBLE = 3
    PARAMETER_STRING = 4
    PARAMETER_BYTE_ARRAY = 5
    PARAMETER_BOOL_ARRAY = 6
    PARAMETER_INTEGER_ARRAY = 7
    PARAMETER_DOUBLE_ARRAY = 8
    PARAMETER_STRING_ARRAY = 9


class _Msg:
    """Keyword-constructed message; unknown fields rejected (rosidl _msg.py.em __init__)."""

    _fields: dict[str, Any] = {}

    def __init__(self, **kwargs: Any) -> None:
        unknown = set(kwargs) - set(self._fields)
        assert not unknown, f"Invalid arguments passed to constructor: {unknown}"
        for name, default in self._fields.items():
            setattr(self, name, kwargs[name] if name in kwargs else default())


def _ros_msg(cls_name: str, /, **fields: Any) -> type:
    return type(cls_name, (_Msg,), {"_fields": fields})


class ParameterDescriptor(_Msg):
    _fields = {"name": str, "type": int, "description": str, "additional_constraints": str,
               "read_only": bool, "dynamic_typing": bool, "floating_point_range": list,
               "integer_range": list}


FloatingPointRange = _ros_msg("FloatingPointRange", from_value=float, to_value=float, step=float)
IntegerRange = _ros_msg("IntegerRange", from_value=int, to_value=int, step=int)


class Type(enum.Enum):
    """rclpy.parameter.Parameter.Type (rclpy/parameter.py:26-101)."""

    NOT_SET = ParameterType.PARAMETER_NOT_SET
    BOOL = ParameterType.PARAMETER_BOOL
    INTEGER = ParameterType.PARAMETER_INTEGER
    DOUBLE = ParameterType.PARAMETER_DOUBLE
    STRING = ParameterType.PARAMETER_STRING
    BYTE_ARRAY = ParameterType.PARAMETER_BYTE_ARRAY
    BOOL_ARRAY = ParameterType.PARAMETER_BOOL_ARRAY
    INTEGER_ARRAY = ParameterType.PARAMETER_INTEGER_ARRAY
    DOUBLE_ARRAY = ParameterType.PARAMETER_DOUBLE_ARRAY
    STRING_ARRAY = ParameterType.PARAMETER_STRING_ARRAY

    @classmethod
    def from_parameter_value(cls, v: Any) -> "Type":  # parameter.py:39-73
        if v is None:
            return cls.NOT_SET
        if isinstance(v, bool):
            return cls.BOOL
        if isinstance(v, int):
            return cls.INTEGER
        if isinstance(v, float):
            return cls.DOUBLE
        if isinstance(v, str):
            return cls.STRING
        if isinstance(v, (list, tuple, array.array)):
            # an empty list passes the first all(): BYTE_ARRAY (parameter.py:57-58)
            for t, k in ((bytes, cls.BYTE_ARRAY), (bool, cls.BOOL_ARRAY), (int, cls.INTEGER_ARRAY),
                         (float, cls.DOUBLE_ARRAY), (str, cls.STRING_ARRAY)):
                if all(isinstance(x, t) for x in v):
                    return k
            raise TypeError(f"The given value is not a list of one of the allowed types '{v}'.")
        raise TypeError(f"The given value is not one of the allowed types '{v}'.")


class Parameter:
    """rclpy.parameter.Parameter (parameter.py:24-140)."""

    Type = Type

    def __init__(self, name: str, type_: Type | None = None, value: Any = None):
        if type_ is None:
            type_ = Type.from_parameter_value(value)
        self._type_, self._name, self._value = type_, name, value

    name = property(lambda self: self._name)
    type_ = property(lambda self: self._type_)
    value = property(lambda self: self._value)


class ParameterException(Exception):
    pass


class InvalidParameterTypeException(ParameterException):  # rclpy/exceptions.py:103
    def __init__(self, desired_parameter: Parameter, expected_type: str, *args: Any):
        Exception.__init__(
            self, f"Trying to set parameter '{desired_parameter.name}' to "
            f"'{desired_parameter.value}' of type '{desired_parameter.type_.name}', "
            f"expecting type '{expected_type}'", *args)


class InvalidParameterValueException(ParameterException):  # rclpy/exceptions.py:118
    def __init__(self, parameter: str, value: Any, reason: str, *args: Any):
        Exception.__init__(self, f"Invalid parameter value ({value}) for parameter. "
                           f"Reason: {reason}", parameter, *args)


class ParameterUninitializedException(ParameterException):  # rclpy/exceptions.py:135
    def __init__(self, parameter_name: str, *args: Any):
        Exception.__init__(self, f"The parameter '{parameter_name}' is not initialized", *args)


class ParameterAlreadyDeclaredException(ParameterException):  # rclpy/exceptions.py:89
    pass


class ExternalShutdownException(Exception):  # rclpy/executors.py:122
    pass


class SignalHandlerOptions(enum.Enum):  # signal_handler.cpp:633-638 (pybind enum)
    ALL = 3
    NO = 0
    SIGINT = 1
    SIGTERM = 2


class ClockType(enum.Enum):  # _rclpy_pybind11.cpp:61-65
    UNINITIALIZED = 0
    ROS_TIME = 1
    SYSTEM_TIME = 2
    STEADY_TIME = 3


class Clock:
    def __init__(self, *, clock_type: ClockType = ClockType.SYSTEM_TIME):  # clock.py:122
        assert isinstance(clock_type, ClockType)
        self.clock_type = clock_type


class Duration:
    def __init__(self, *, seconds: float = 0, nanoseconds: int = 0):  # duration.py:23-36
        self.nanoseconds = int(seconds * 1e9) + int(nanoseconds)


class HistoryPolicy(enum.IntEnum):  # qos.py:332
    SYSTEM_DEFAULT = 0
    KEEP_LAST = 1
    KEEP_ALL = 2


class ReliabilityPolicy(enum.IntEnum):  # qos.py:355
    SYSTEM_DEFAULT = 0
    RELIABLE = 1
    BEST_EFFORT = 2


class DurabilityPolicy(enum.IntEnum):  # qos.py:378
    SYSTEM_DEFAULT = 0
    TRANSIENT_LOCAL = 1
    VOLATILE = 2


class QoSProfile:
    """rclpy.qos.QoSProfile(**kwargs) (qos.py:57-106): history KEEP_LAST requires depth."""

    _slots = ("history", "depth", "reliability", "durability", "lifespan", "deadline",
              "liveliness", "liveliness_lease_duration", "avoid_ros_namespace_conventions")

    def __init__(self, **kwargs: Any):
        assert all(k in self._slots for k in kwargs), f"Invalid arguments: {kwargs.keys()}"
        if kwargs.get("history", HistoryPolicy.KEEP_LAST) == HistoryPolicy.KEEP_LAST:
            assert "depth" in kwargs, "History set to KEEP_LAST without a depth setting."
        self.history = kwargs.get("history", HistoryPolicy.KEEP_LAST)
        self.depth = kwargs.get("depth")
        self.reliability = kwargs.get("reliability", ReliabilityPolicy.RELIABLE)
        self.durability = kwargs.get("durability", DurabilityPolicy.VOLATILE)


class Context:
    """rclpy.context.Context: init(args, *, initialize_logging, domain_id), ok, shutdown."""

    def __init__(self) -> None:
        self._initialized = False
        self._ok = False
        self.args = None

    def init(self, args=None, *, initialize_logging=True, domain_id=None):  # context.py:49
        if self._initialized:
            raise RuntimeError("Context.init() must only be called once")
        self._initialized, self._ok, self.args = True, True, args

    def ok(self) -> bool:  # context.py:82
        return self._ok

    def shutdown(self) -> None:  # context.py:97
        if not self._initialized:
            raise RuntimeError("Context must be initialized before it can be shutdown")
        self._ok = False

    def try_shutdown(self) -> None:  # context.py:106
        self._ok = False


def _log_method(level: str):
    def log(self, message, **kw):
        # rcutils_logger.py (Humble): a call site is (function, file, line, bytecode offset) of
        # the first caller outside rclpy; logging from one site at another severity raises
        f = sys._getframe(1)
        site = (f.f_code.co_name, f.f_code.co_filename, f.f_lineno, f.f_lasti)
        if self.sites.setdefault(site, level) != level:
            raise ValueError("Logger severity cannot be changed between calls.")
        self.records.append((level, message))
    return log


class Logger:
    """RcutilsLogger: debug/info/warning/warn/error/fatal (rcutils_logger.py:323-349), with its
    one-severity-per-call-site rule (rcutils_logger.py:287-290)."""

    def __init__(self) -> None:
        self.records: list[tuple[str, str]] = []
        self.sites: dict[tuple, str] = {}

    debug, info, warning = _log_method("debug"), _log_method("info"), _log_method("warning")
    error, fatal = _log_method("error"), _log_method("fatal")
    warn = _log_method("warning")  # deprecated alias (rcutils_logger.py:335)


class FakePublisher:
    def __init__(self, node: "FakeNode", msg_type: type, topic: str, qos: QoSProfile):
        self.node, self.msg_type, self.topic, self.qos_profile = node, msg_type, topic, qos
        self.sent: list[Any] = []
        self.ack_timeouts: list[Duration] = []

    def publish(self, msg: Any) -> None:
        if not isinstance(msg, self.msg_type):  # publisher.py:69-74
            raise TypeError(f"Expected {self.msg_type}, got {type(msg)}")
        if not self.node.context.ok():  # rcl/src/rcl/publisher.c:388
            raise RuntimeError("publisher's context is invalid")
        self.sent.append(msg)

    def wait_for_all_acked(self, timeout: Duration = Duration(seconds=-1)) -> bool:  # :105
        assert isinstance(timeout, Duration)
        self.ack_timeouts.append(timeout)
        if isinstance(self.node.world.ack_result, Exception):
            raise self.node.world.ack_result
        return self.node.world.ack_result


class FakeSubscription:
    def __init__(self, msg_type, topic, callback, qos):
        self.msg_type, self.topic, self.callback, self.qos_profile = msg_type, topic, callback, qos
        self.queue: list[Any] = []


class FakeTimer:
    def __init__(self, period_sec: float, callback, clock: Clock | None):
        self.timer_period_sec, self.callback, self.clock = period_sec, callback, clock


class FakeNode:
    """rclpy.node.Node with Humble's parameter semantics (node.py:116-603, 691-1086)."""

    world: World

    def __init__(self, node_name, *, context=None, cli_args=None, namespace=None,
                 use_global_arguments=True, enable_rosout=True, start_parameter_services=True,
                 parameter_overrides=None, allow_undeclared_parameters=False,
                 automatically_declare_parameters_from_overrides=False):  # node.py:116-129
        self._context = context
        if context is None or not context.ok():
            raise RuntimeError("NotInitializedException: cannot create node")  # node.py:167
        self.name = node_name
        self._parameters: dict[str, Parameter] = {}
        self._descriptors: dict[str, ParameterDescriptor] = {}
        # node.py:203 + node.cpp:207-254: '[]' in YAML sets no variant -> NOT_SET
        self._parameter_overrides = {n: Parameter(n, value=v)
                                     for n, v in self.world.overrides.items()}
        self.declare_calls: list[tuple] = []
        self.publishers: list[FakePublisher] = []
        self.subscriptions: list[FakeSubscription] = []
        self.timers: list[FakeTimer] = []
        self.logger = Logger()
        self.destroyed = False
        self.executor = None
        # node.py:224 -> time_source.py:83: rclpy declares use_sim_time = False (statically
        # BOOL) while it creates the node, so an override of another type raises here
        sim_time = self._parameter_overrides.get("use_sim_time")
        if sim_time is not None and sim_time.type_ is not Type.BOOL:
            raise InvalidParameterTypeException(sim_time, "BOOL")
        self.world.nodes.append(self)

    @property
    def context(self):  # node.py:292
        return self._context

    def get_name(self) -> str:  # node.py:321
        return self.name

    def get_fully_qualified_name(self) -> str:  # node.py:1829 (rcl: namespace + "/" + name)
        args = list(self._context.args or [])
        ns = next((a.split(":=", 1)[1] for a in args if a.startswith("__ns:=")), "/")
        return f"{ns.rstrip('/')}/{self.name}"

    def get_logger(self):  # node.py:335
        return self.logger

    def declare_parameter(self, name, value=None, descriptor=None, ignore_override=False):
        # node.py:339-367 -> declare_parameters (node.py:369-501)
        assert not (value is None and descriptor is None), "name-only declaration is deprecated"
        assert isinstance(descriptor, ParameterDescriptor)
        self.declare_calls.append((name, value, descriptor))
        if isinstance(value, Type):  # node.py:440-449: typed declaration
            if value == Type.NOT_SET:
                raise ValueError("Cannot declare parameter as statically typed of type NOT_SET")
            if descriptor.dynamic_typing:
                raise ValueError("dynamic_typing with a type is not allowed")
            descriptor.type = value.value
            value = None
        elif not descriptor.dynamic_typing and value is not None:  # node.py:450-455
            descriptor.type = Type.from_parameter_value(value).value
        if not ignore_override and name in self._parameter_overrides:  # node.py:463-465
            value = self._parameter_overrides[name].value
        if name in self._parameters:
            raise ParameterAlreadyDeclaredException([name])
        param = Parameter(name, value=value)
        reason = self._apply_descriptor(param, descriptor)
        if reason is not None:  # node.py:734-740
            if reason.startswith("Wrong parameter type"):
                raise InvalidParameterTypeException(param, Type(descriptor.type).name)
            raise InvalidParameterValueException(name, value, reason)
        self._parameters[name], self._descriptors[name] = param, descriptor
        return param

    def _apply_descriptor(self, p: Parameter, d: ParameterDescriptor) -> str | None:
        d.name = p.name  # node.py:936-993
        if d.dynamic_typing:
            d.type = p.type_.value
        elif p.type_ != Type.NOT_SET and p.type_.value != d.type:
            return "Wrong parameter type"
        if p.type_ == Type.INTEGER and d.integer_range:  # node.py:994-1028
            r = d.integer_range[0]
            lo, hi = min(r.from_value, r.to_value), max(r.from_value, r.to_value)
            if p.value not in (lo, hi) and not lo < p.value < hi:
                return f"Parameter {p.name} out of range. Min: {lo}, Max: {hi}"
        if p.type_ == Type.DOUBLE and d.floating_point_range:  # node.py:1030-1073
            r = d.floating_point_range[0]
            lo, hi = min(r.from_value, r.to_value), max(r.from_value, r.to_value)
            edge = any(math.isclose(p.value, b, rel_tol=1e-6) for b in (lo, hi))
            if not edge and not lo < p.value < hi:
                return f"Parameter {p.name} out of range Min: {lo}, Max: {hi}"
        return None

    def get_parameter(self, name: str) -> Parameter:  # node.py:577-602
        if name not in self._parameters:
            raise KeyError(f"ParameterNotDeclaredException: {name}")
        p = self._parameters[name]
        if p.type_ != Type.NOT_SET or self._descriptors[name].dynamic_typing:
            return p
        raise ParameterUninitializedException(name)

    def create_publisher(self, msg_type, topic, qos_profile, *, callback_group=None,
                         event_callbacks=None, qos_overriding_options=None,
                         publisher_class=None):  # node.py:1242-1251
        assert isinstance(qos_profile, (QoSProfile, int))
        pub = FakePublisher(self, msg_type, topic, qos_profile)
        self.publishers.append(pub)
        return pub

    def create_subscription(self, msg_type, topic, callback, qos_profile, *, callback_group=None,
                            event_callbacks=None, qos_overriding_options=None,
                            raw=False):  # node.py:1316-1326
        assert isinstance(qos_profile, (QoSProfile, int))
        sub = FakeSubscription(msg_type, topic, callback, qos_profile)
        self.subscriptions.append(sub)
        return sub

    def create_timer(self, timer_period_sec, callback, callback_group=None,
                     clock=None):  # node.py:1480-1486
        timer = FakeTimer(float(timer_period_sec), callback, clock)
        self.timers.append(timer)
        return timer

    def destroy_node(self) -> None:  # node.py:1658
        self.destroyed = True


class FakeExecutor:
    """SingleThreadedExecutor (executors.py:717-746) running one callback per spin_once."""

    MAX_SPINS = 5000  # a loop that never stops fails the test instead of hanging it

    def __init__(self, *, context=None):  # executors.py:720
        self._context = context
        self._nodes: list[FakeNode] = []
        self._is_shutdown = False
        self._next_timer = 0
        self.timeouts: list[Any] = []
        self.woken = 0
        self.idle = 0
        World.current.executors.append(self)

    @property
    def context(self):
        return self._context

    def add_node(self, node) -> bool:  # executors.py:246-260
        node.executor = self
        self._nodes.append(node)
        return True

    def wake(self) -> None:  # executors.py:277
        self.woken += 1

    def shutdown(self, timeout_sec=None) -> bool:  # executors.py:208
        self._is_shutdown = True
        return True

    def spin_once(self, timeout_sec=None) -> None:  # executors.py:738
        self.timeouts.append(timeout_sec)
        if len(self.timeouts) > self.MAX_SPINS:
            raise AssertionError("spin() did not return")
        if self._is_shutdown:  # ShutdownException is swallowed (executors.py:729)
            return
        if World.current.shutdown_during_next_wait:  # e.g. another thread, rclpy's handler
            self._context.shutdown()
        if not self._context.ok():  # executors.py:611-612
            raise ExternalShutdownException()
        for node in self._nodes:
            for sub in node.subscriptions:
                if sub.queue:
                    sub.callback(sub.queue.pop(0))  # callback exceptions propagate (:735-736)
                    return
        timers = [t for node in self._nodes for t in node.timers]
        if timers:
            timer = timers[self._next_timer % len(timers)]
            self._next_timer += 1
            timer.callback()
            return
        self.idle += 1  # timed out with nothing to do


# ---- message classes (field types checked like rosidl_generator_py humble _msg.py.em) -------


class _Checked(_Msg):
    _kinds: dict[str, str] = {}

    def __setattr__(self, name: str, value: Any) -> None:
        kind = self._kinds.get(name)
        if kind == "f64[]":  # _msg.py.em:587: sequences stored as array.array('d')
            value = value if isinstance(value, array.array) else array.array("d", value)
            assert value.typecode == "d"
        elif kind == "f64":
            assert isinstance(value, float), f"The '{name}' field must be of type 'float'"
        elif kind == "int":
            assert isinstance(value, int) and not isinstance(value, bool), name
        elif kind == "str":
            assert isinstance(value, str), f"The '{name}' field must be of type 'str'"
        elif kind == "str[]":
            assert all(isinstance(v, str) for v in value), name
        elif kind == "byte":  # _msg.py.em:537-539
            assert isinstance(value, bytes) and len(value) == 1, \
                f"The '{name}' field must be of type 'bytes' or 'ByteString' with length 1"
        object.__setattr__(self, name, value)


def _checked(cls_name: str, /, **spec: tuple[str, Any]) -> type:
    return type(cls_name, (_Checked,), {"_fields": {k: v[1] for k, v in spec.items()},
                                    "_kinds": {k: v[0] for k, v in spec.items()}})


def _message_modules() -> dict[str, types.ModuleType]:
    Time = _checked("Time", sec=("int", int), nanosec=("int", int))
    Header = _checked("Header", stamp=("msg", Time), frame_id=("str", str))
    JointState = _checked("JointState", header=("msg", Header), name=("str[]", list),
                          position=("f64[]", list), velocity=("f64[]", list),
                          effort=("f64[]", list))
    Vector3 = _checked("Vector3", x=("f64", float), y=("f64", float), z=("f64", float))
    Inertia = _checked("Inertia", m=("f64", float), com=("msg", Vector3),
                       **{k: ("f64", float) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")})
    InertiaStamped = _checked("InertiaStamped", header=("msg", Header), inertia=("msg", Inertia))
    Dim = _checked("MultiArrayDimension", label=("str", str), size=("int", int),
                   stride=("int", int))
    Layout = _checked("MultiArrayLayout", dim=("msg[]", list), data_offset=("int", int))
    F64MA = _checked("Float64MultiArray", layout=("msg", Layout), data=("f64[]", list))
    KeyValue = _checked("KeyValue", key=("str", str), value=("str", str))
    Status = _checked("DiagnosticStatus", level=("byte", lambda: bytes([0])), name=("str", str),
                      message=("str", str), hardware_id=("str", str), values=("msg[]", list))
    DArray = _checked("DiagnosticArray", header=("msg", Header), status=("msg[]", list))
    defs = {
        "builtin_interfaces.msg": {"Time": Time},
        "std_msgs.msg": {"Header": Header, "MultiArrayDimension": Dim, "MultiArrayLayout": Layout,
                         "Float64MultiArray": F64MA},
        "sensor_msgs.msg": {"JointState": JointState},
        "geometry_msgs.msg": {"Vector3": Vector3, "Inertia": Inertia,
                              "InertiaStamped": InertiaStamped},
        "diagnostic_msgs.msg": {"KeyValue": KeyValue, "DiagnosticStatus": Status,
                                "DiagnosticArray": DArray},
        "rcl_interfaces.msg": {"ParameterDescriptor": ParameterDescriptor,
                               "FloatingPointRange": FloatingPointRange,
                               "IntegerRange": IntegerRange, "ParameterType": ParameterType},
    }
    mods = {}
    for modname, attrs in defs.items():
        pkg = modname.split(".")[0]
        mods.setdefault(pkg, types.ModuleType(pkg))
        mods[modname] = types.ModuleType(modname)
        for k, v in attrs.items():
            setattr(mods[modname], k, v)
        mods[pkg].msg = mods[modname]
    return mods


@pytest.fixture
def world(monkeypatch) -> World:
    """Install the fake rclpy + message packages into sys.modules for one test."""
    w = World()
    World.current = w
    FakeNode.world = w

    def init(*, args=None, context=None, domain_id=None,
             signal_handler_options=None):  # rclpy/__init__.py:65-93
        w.init_calls.append({"args": args, "context": context,
                             "signal_handler_options": signal_handler_options})
        (context or Context()).init(args, domain_id=domain_id)

    mods = {name: types.ModuleType(name) for name in (
        "rclpy", "rclpy.node", "rclpy.context", "rclpy.executors", "rclpy.parameter",
        "rclpy.exceptions", "rclpy.qos", "rclpy.clock", "rclpy.duration", "rclpy.signals")}
    mods["rclpy"].init = init
    mods["rclpy.node"].Node = FakeNode
    mods["rclpy.context"].Context = Context
    mods["rclpy.executors"].SingleThreadedExecutor = FakeExecutor
    mods["rclpy.executors"].ExternalShutdownException = ExternalShutdownException
    mods["rclpy.parameter"].Parameter = Parameter
    for exc in (ParameterException, InvalidParameterTypeException,
                InvalidParameterValueException, ParameterUninitializedException,
                ParameterAlreadyDeclaredException):
        setattr(mods["rclpy.exceptions"], exc.__name__, exc)
    for cls in (QoSProfile, HistoryPolicy, ReliabilityPolicy, DurabilityPolicy):
        setattr(mods["rclpy.qos"], cls.__name__, cls)
    mods["rclpy.clock"].Clock, mods["rclpy.clock"].ClockType = Clock, ClockType
    mods["rclpy.duration"].Duration = Duration
    mods["rclpy.signals"].SignalHandlerOptions = SignalHandlerOptions
    for name, mod in mods.items():
        if "." in name:
            setattr(mods["rclpy"], name.split(".")[1], mod)
    mods.update(_message_modules())
    for name, mod in mods.items():
        monkeypatch.setitem(sys.modules, name, mod)
    return w


SPECS = [
    ParameterSpec("plant.mass", 100.0, "payload mass [kg]", minimum=0.0, maximum=1000.0),
    ParameterSpec("identifier.order", 6, "model order", minimum=2),
    ParameterSpec("identifier.method", "okid_era", "estimator",
                  choices=("okid_era", "rls", "apsa")),
    ParameterSpec("simulator.noise", True, "add measurement noise"),
    ParameterSpec("sensors.positions", [0.5, 1], "strain gauge positions [m]",
                  minimum=0.0, list_type=float),
    ParameterSpec("sensors.names", [], "extra channel names", list_type=str),
    ParameterSpec("sensors.gains", [], "extra gains", list_type=float),
    ParameterSpec("plant.length", 1.0, "link length [m]", read_only=True),
]


def make_runtime(world: World, overrides: dict[str, Any] | None = None, specs=SPECS,
                 name: str = "identifier") -> RclpyRuntime:
    world.overrides = dict(overrides or {})
    return RclpyRuntime(name, specs, args=["identifier", "--ros-args", "-r", "__ns:=/arm1"])


# =============================================================================================
# runtime tests


def test_rclpy_available_reflects_importability(monkeypatch):
    monkeypatch.setitem(sys.modules, "rclpy.node", None)  # None in sys.modules: ImportError
    assert rclpy_available() is False


def test_rclpy_available_with_rclpy(world):
    assert rclpy_available() is True


def test_init_uses_private_context_without_rclpy_signal_handlers(world):
    rt = make_runtime(world)
    (call,) = world.init_calls
    assert call["args"] == ["identifier", "--ros-args", "-r", "__ns:=/arm1"]
    assert isinstance(call["context"], Context) and call["context"].ok()
    assert call["signal_handler_options"] is SignalHandlerOptions.NO
    (node,) = world.nodes
    assert node.context is call["context"] and rt.node is node
    assert rt.node_name == "identifier"
    assert world.executors[0].context is call["context"]
    assert node.executor is world.executors[0]


def test_every_parameter_declared_with_type_and_descriptor(world):
    rt = make_runtime(world)
    node = rt.node
    assert [c[0] for c in node.declare_calls] == [s.name for s in SPECS]
    calls = {c[0]: c for c in node.declare_calls}
    expected_types = {
        "plant.mass": Type.DOUBLE, "identifier.order": Type.INTEGER,
        "identifier.method": Type.STRING, "simulator.noise": Type.BOOL,
        "sensors.positions": Type.DOUBLE_ARRAY, "sensors.names": Type.STRING_ARRAY,
        "sensors.gains": Type.DOUBLE_ARRAY, "plant.length": Type.DOUBLE,
    }
    for spec in SPECS:
        _, value, descriptor = calls[spec.name]
        assert descriptor.type == expected_types[spec.name].value, spec.name
        assert descriptor.description == spec.description
        assert descriptor.read_only is spec.read_only
        assert descriptor.dynamic_typing is False
    # empty lists are declared by type, never as [] (which rclpy types BYTE_ARRAY)
    assert calls["sensors.names"][1] is Type.STRING_ARRAY
    assert calls["sensors.gains"][1] is Type.DOUBLE_ARRAY
    # list defaults coerced to the element type: [0.5, 1] -> [0.5, 1.0]
    assert calls["sensors.positions"][1] == [0.5, 1.0]
    assert all(isinstance(v, float) for v in calls["sensors.positions"][1])

    (fpr,) = calls["plant.mass"][2].floating_point_range
    assert (fpr.from_value, fpr.to_value, fpr.step) == (0.0, 1000.0, 0.0)
    assert calls["plant.mass"][2].integer_range == []
    (ir,) = calls["identifier.order"][2].integer_range
    assert ir.from_value == 2 and ir.to_value == 2**63 - 1 and ir.step == 1
    assert calls["identifier.order"][2].floating_point_range == []
    assert "okid_era" in calls["identifier.method"][2].additional_constraints
    assert "rls" in calls["identifier.method"][2].additional_constraints
    # arrays carry no range message (rclpy applies ranges to scalars only): text instead
    assert calls["sensors.positions"][2].floating_point_range == []
    assert "each element" in calls["sensors.positions"][2].additional_constraints
    assert calls["plant.length"][2].read_only is True

    assert resolve(SPECS, rt.params) == {s.name: (s.default if s.name != "sensors.positions"
                                                  else [0.5, 1.0]) for s in SPECS}


def test_overrides_reach_params_and_resolve(world):
    rt = make_runtime(world, {"plant.mass": 2.5, "identifier.order": 8,
                              "identifier.method": "rls", "sensors.positions": [0.25, 0.75],
                              "sensors.gains": [1.0, 2.0], "sensors.names": ["eta_1"]})
    values = resolve(SPECS, rt.params)
    assert values["plant.mass"] == 2.5
    assert values["identifier.order"] == 8
    assert values["identifier.method"] == "rls"
    assert values["sensors.positions"] == [0.25, 0.75]
    assert values["sensors.gains"] == [1.0, 2.0]  # typed declaration accepts the override
    assert values["sensors.names"] == ["eta_1"]


def test_integer_for_float_parameter_is_a_parameter_error(world):
    with pytest.raises(ParameterError) as info:
        make_runtime(world, {"plant.mass": 2})
    assert info.value.name == "plant.mass"
    assert "decimal point" in str(info.value)
    assert world.init_calls[0]["context"].ok() is False  # context shut down on failure


def test_out_of_range_override_is_a_parameter_error(world):
    with pytest.raises(ParameterError) as info:
        make_runtime(world, {"plant.mass": -1.0})
    assert info.value.name == "plant.mass"
    assert "out of range" in str(info.value)


def test_choices_are_validated_by_resolve(world):
    rt = make_runtime(world, {"identifier.method": "magic"})
    with pytest.raises(ParameterError, match="identifier.method"):
        resolve(SPECS, rt.params)


def test_empty_list_in_params_file_gives_empty_list(world):
    # rcl passes 'positions: []' on as an override without value (NOT_SET)
    rt = make_runtime(world, {"sensors.positions": None, "sensors.names": None})
    assert rt.params["sensors.positions"] == []
    assert rt.params["sensors.names"] == []
    assert resolve(SPECS, rt.params)["sensors.positions"] == []


def test_unknown_override_reaches_resolve_but_ros_ones_do_not(world):
    rt = make_runtime(world, {"plant.mas": 1.0, "use_sim_time": True,
                              "qos_overrides./joint_states.subscription.depth": 10})
    assert rt.params["plant.mas"] == 1.0
    assert "use_sim_time" not in rt.params
    assert not any(k.startswith("qos_overrides.") for k in rt.params)
    with pytest.raises(ParameterError, match="plant.mas.*unknown"):
        resolve(SPECS, rt.params)


@pytest.mark.parametrize("topic", sorted(TOPIC_QOS))
def test_qos_profile_from_topic_table(world, topic):
    reliability, depth, durability = TOPIC_QOS[topic]
    q = qos_profile(topic)
    assert q.reliability == ReliabilityPolicy.RELIABLE and reliability == "reliable"
    assert q.history == HistoryPolicy.KEEP_LAST
    assert q.depth == depth
    assert q.durability == {"volatile": DurabilityPolicy.VOLATILE,
                            "transient_local": DurabilityPolicy.TRANSIENT_LOCAL}[durability]


def test_measurement_and_result_qos_differ(world):
    assert qos_profile(TOPIC_JOINT_STATES).depth >= 1000
    assert qos_profile(TOPIC_JOINT_STATES).durability == DurabilityPolicy.VOLATILE
    assert qos_profile(TOPIC_ESTIMATE).depth == 1
    assert qos_profile(TOPIC_ESTIMATE).durability == DurabilityPolicy.TRANSIENT_LOCAL
    with pytest.raises(KeyError, match="no QoS"):
        qos_profile("not_a_suite_topic")


def test_publish_converts_each_sample_kind(world):
    rt = make_runtime(world)
    pubs = {t: rt.create_publisher(t, TOPIC_TYPES[t]) for t in
            (TOPIC_JOINT_STATES, TOPIC_ESTIMATE, TOPIC_COVARIANCE, TOPIC_DIAGNOSTICS)}
    fakes = {p.topic: p for p in rt.node.publishers}
    assert set(fakes) == set(pubs)
    for topic, fake in fakes.items():
        assert fake.msg_type.__name__ == TOPIC_TYPES[topic].split("/")[-1]
        assert fake.qos_profile.depth == TOPIC_QOS[topic][1]

    pubs[TOPIC_JOINT_STATES].publish(StateSample(
        stamp_ns=1_500_000_001, names=("joint_1",), position=(0.5,), velocity=(0.1,),
        effort=(2.0,)))
    pubs[TOPIC_ESTIMATE].publish(InertiaSample(stamp_ns=3_000_000_000, mass=100.5, izz=199.0))
    pubs[TOPIC_COVARIANCE].publish(LabelledMatrix(("m", "J"), ("m", "J"), (1.0, 0.1, 0.1, 4.0)))
    pubs[TOPIC_DIAGNOSTICS].publish(DiagnosticSample(
        stamp_ns=5, level=2, name="identifier", message="no excitation",
        values=(("fit", "0.1"),)))

    (js,) = fakes[TOPIC_JOINT_STATES].sent
    assert (js.header.stamp.sec, js.header.stamp.nanosec) == (1, 500_000_001)
    assert list(js.name) == ["joint_1"] and list(js.position) == [0.5]
    assert list(js.effort) == [2.0]
    (est,) = fakes[TOPIC_ESTIMATE].sent
    assert (est.inertia.m, est.inertia.izz, est.header.stamp.sec) == (100.5, 199.0, 3)
    (cov,) = fakes[TOPIC_COVARIANCE].sent
    assert [d.size for d in cov.layout.dim] == [2, 2]
    assert list(cov.data) == [1.0, 0.1, 0.1, 4.0]
    (diag,) = fakes[TOPIC_DIAGNOSTICS].sent
    assert diag.status[0].level == b"\x02"  # rclpy byte field: bytes of length 1
    assert (diag.status[0].values[0].key, diag.status[0].values[0].value) == ("fit", "0.1")


def test_subscription_converts_and_drops_malformed(world):
    rt = make_runtime(world)
    got: list[Any] = []
    rt.create_subscription(TOPIC_LINK_STATES, TOPIC_TYPES[TOPIC_LINK_STATES], got.append)
    (sub,) = rt.node.subscriptions
    assert sub.topic == TOPIC_LINK_STATES
    assert sub.qos_profile.depth == TOPIC_QOS[TOPIC_LINK_STATES][1]
    msgs = sys.modules["sensor_msgs.msg"], sys.modules["std_msgs.msg"]
    time_cls = sys.modules["builtin_interfaces.msg"].Time
    header = msgs[1].Header(stamp=time_cls(sec=2, nanosec=5), frame_id="link")
    good = msgs[0].JointState(header=header, name=["eta_1", "eta_2"],
                              position=[0.01, -0.02], velocity=[0.1, 0.2], effort=[])
    bad = msgs[0].JointState(header=header, name=["eta_1", "eta_2"], position=[0.01])
    sub.callback(good)
    sub.callback(bad)
    assert got == [StateSample(stamp_ns=2_000_000_005, names=("eta_1", "eta_2"),
                               position=(0.01, -0.02), velocity=(0.1, 0.2), effort=(),
                               frame_id="link")]
    assert any(level == "warning" and "dropping malformed" in text
               for level, text in rt.node.logger.records)


def test_timer_runs_on_steady_clock(world):
    rt = make_runtime(world)
    rt.create_timer(0.005, lambda: None)
    (timer,) = rt.node.timers
    assert timer.timer_period_sec == 0.005
    assert timer.clock.clock_type is ClockType.STEADY_TIME


def test_shutdown_from_callback_ends_spin_and_node_stays_usable(world):
    rt = make_runtime(world)
    pub = rt.create_publisher(TOPIC_ESTIMATE, TOPIC_TYPES[TOPIC_ESTIMATE])
    calls = []

    def tick() -> None:
        calls.append(1)
        if len(calls) == 3:
            rt.shutdown()

    rt.create_timer(0.01, tick)
    rt.spin()
    assert len(calls) == 3  # the loop checks the flag after every callback
    ex = world.executors[0]
    assert ex.timeouts == [SPIN_POLL_S] * 3 and 0 < SPIN_POLL_S <= 0.5
    assert ex.woken >= 1
    pub.publish(InertiaSample(stamp_ns=1, mass=1.0, izz=1.0))  # context still valid
    assert len(rt.node.publishers[0].sent) == 1


def test_shutdown_before_spin_returns_immediately(world):
    rt = make_runtime(world)
    rt.create_timer(0.01, lambda: pytest.fail("no callback after shutdown()"))
    rt.shutdown()
    rt.spin()


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_spin_cleanly_and_restores_handlers(world, signum):
    rt = make_runtime(world)
    pub = rt.create_publisher(TOPIC_ESTIMATE, TOPIC_TYPES[TOPIC_ESTIMATE])
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    seen = []

    def tick() -> None:
        handler = signal.getsignal(signum)
        seen.append(handler)
        if handler in (signal.SIG_DFL, signal.default_int_handler, None):
            rt.shutdown()  # not ours: sending the signal would kill/interrupt the test run
            return
        os.kill(os.getpid(), signum)

    rt.create_timer(0.01, tick)
    rt.spin()  # returns normally: exit status 0
    assert seen and seen[0] not in (signal.SIG_DFL, signal.default_int_handler)
    assert len(seen) <= 2
    assert {s: signal.getsignal(s) for s in before} == before
    pub.publish(InertiaSample(stamp_ns=1, mass=1.0, izz=1.0))  # results can still go out
    assert len(rt.node.publishers[0].sent) == 1


def test_external_context_shutdown_ends_spin(world):
    rt = make_runtime(world)
    rt.create_timer(0.01, lambda: rt.node.context.shutdown())
    rt.spin()  # ExternalShutdownException handled
    assert not rt.node.context.ok()


def test_context_shutdown_while_waiting_ends_spin(world):
    rt = make_runtime(world)
    rt.create_timer(0.01, lambda: None)
    world.shutdown_during_next_wait = True
    rt.spin()  # executors.py:611-612 raises ExternalShutdownException out of spin_once
    assert world.executors[0].timeouts == [SPIN_POLL_S]


def test_callback_errors_propagate_out_of_spin(world):
    rt = make_runtime(world)

    def boom() -> None:
        raise ZeroDivisionError("node bug")

    rt.create_timer(0.01, boom)
    with pytest.raises(ZeroDivisionError):
        rt.spin()


def test_wait_for_acks(world):
    rt = make_runtime(world)
    pub = rt.create_publisher(TOPIC_JOINT_STATES, TOPIC_TYPES[TOPIC_JOINT_STATES])
    fake = rt.node.publishers[0]
    world.ack_result = False
    assert pub.wait_for_acks(2.5) is False  # in 0.1 s slices (a signal runs between two)
    assert [d.nanoseconds for d in fake.ack_timeouts] == [100_000_000] * 25
    fake.ack_timeouts.clear()
    world.ack_result = True
    assert pub.wait_for_acks(0.25) is True  # acknowledged in the first of 3 slices
    assert [d.nanoseconds for d in fake.ack_timeouts] == [83_333_333]
    fake.ack_timeouts.clear()
    world.ack_result = RuntimeError("rmw: not supported")  # RCLError is a RuntimeError
    assert pub.wait_for_acks(1.0) is False
    assert pub.wait_for_acks(1.0) is False
    warnings = [t for lvl, t in rt.node.logger.records if lvl == "warning"]
    assert len(warnings) == 1 and "wait_for_all_acked" in warnings[0]


def test_wait_for_acks_gives_up_once_the_spin_is_stopped(world):
    # the simulator waits up to 5 s per topic inside a timer callback when nobody reports
    # progress; SIGINT there (our handler calls shutdown) must not wait for the rest
    rt = make_runtime(world)
    pub = rt.create_publisher(TOPIC_JOINT_STATES, TOPIC_TYPES[TOPIC_JOINT_STATES])
    fake = rt.node.publishers[0]
    world.ack_result = False
    got = []

    def tick():
        rt.shutdown()  # what the SIGINT handler does
        got.append(pub.wait_for_acks(5.0))

    rt.create_timer(0.01, tick)
    rt.spin()
    assert got == [False] and len(fake.ack_timeouts) == 1
    # after the spin (close() waiting for the final results' acks) the whole time is waited
    fake.ack_timeouts.clear()
    assert pub.wait_for_acks(0.3) is False and len(fake.ack_timeouts) == 3


def test_node_parameters_are_read_only(world):
    # read once at start: `ros2 param set` must be refused, not answered "successful" for a
    # value the node never applies
    from payload_id.nodes.identifier import IdentifierNode
    from payload_id.nodes.simulator import SimulatorNode

    for cls in (SimulatorNode, IdentifierNode):
        rt = make_runtime(world, specs=cls.PARAMETERS, name=cls.NAME)
        assert [c[0] for c in rt.node.declare_calls] == [p.name for p in cls.PARAMETERS]
        assert all(c[2].read_only for c in rt.node.declare_calls), cls.NAME
        rt.close()


def test_use_sim_time_of_another_type_is_a_parameter_error(world):
    # rclpy declares use_sim_time itself inside Node(): -p use_sim_time:=1 (an INTEGER) raised
    # InvalidParameterTypeException past the executables' parameter-error handling
    with pytest.raises(ParameterError, match="parameter 'use_sim_time'.*true or false"):
        make_runtime(world, {"use_sim_time": 1})
    make_runtime(world, {"use_sim_time": True}).close()


def test_log_levels(world):
    # every severity after every other, twice: rclpy refuses a call site that changes severity
    # (the simulator's warn at start-up followed by its info at Ctrl-C had killed it)
    rt = make_runtime(world)
    order = ("debug", "info", "warn", "error", "fatal", "warning", "info", "debug", "error")
    for level in order:
        rt.log(level, f"m-{level}")
    assert rt.node.logger.records == [
        ({"warn": "warning"}.get(lvl, lvl), f"m-{lvl}") for lvl in order]
    with pytest.raises(ValueError):
        rt.log("loud", "x")


def test_close_waits_for_acks_destroys_node_and_shuts_down(world):
    rt = make_runtime(world)
    rt.create_publisher(TOPIC_ESTIMATE, TOPIC_TYPES[TOPIC_ESTIMATE])
    with rt:
        pass
    # up to 1 s in 0.1 s slices: acknowledged in the first
    assert [d.nanoseconds for d in rt.node.publishers[0].ack_timeouts] == [100_000_000]
    assert rt.node.destroyed and not rt.node.context.ok()
    assert world.executors[0]._is_shutdown
    rt.close()  # idempotent


# ---- the hosting loops of payload_id.ros.runtime on this runtime ----------------------------


class SimNode:
    OUTPUT_TOPICS = (TOPIC_JOINT_STATES, TOPIC_TRUTH)

    def __init__(self, steps: int, real_time_factor: float, period_s: float = 0.01,
                 ack_every: int = 4):
        self.steps, self.k = steps, 0
        self.real_time_factor, self.period_s = real_time_factor, period_s
        self.ack_every = ack_every

    @property
    def done(self) -> bool:
        return self.k >= self.steps

    def step(self) -> list[Publication]:
        self.k += 1
        stamp = self.k * 10_000_000
        return [Publication(TOPIC_JOINT_STATES, StateSample(
                    stamp_ns=stamp, names=("joint_1",), position=(0.1 * self.k,),
                    velocity=(0.0,), effort=(1.0,))),
                Publication(TOPIC_TRUTH, InertiaSample(stamp_ns=stamp, mass=100.0, izz=200.0))]


def test_host_simulator_paced(world):
    rt = make_runtime(world, name="simulator", specs=[])
    host.host_simulator(rt, SimNode(steps=5, real_time_factor=2.0))
    (timer,) = rt.node.timers
    assert timer.timer_period_sec == pytest.approx(0.005)
    js = next(p for p in rt.node.publishers if p.topic == TOPIC_JOINT_STATES)
    stamps = [m.header.stamp.nanosec for m in js.sent]
    assert stamps == [10_000_000 * k for k in range(1, 6)]
    assert js.qos_profile.depth == TOPIC_QOS[TOPIC_JOINT_STATES][1]


def test_host_simulator_flow_controlled_by_acks(world):
    rt = make_runtime(world, name="simulator", specs=[])
    host.host_simulator(rt, SimNode(steps=10, real_time_factor=0.0, ack_every=4))
    (timer,) = rt.node.timers
    assert timer.timer_period_sec == pytest.approx(1e-4)
    for pub in rt.node.publishers:
        assert len(pub.sent) == 10
        # 3 bursts, each waiting up to 5 s in 0.1 s slices: acknowledged in the first
        assert [d.nanoseconds for d in pub.ack_timeouts] == [100_000_000] * 3


class IdNode:
    OUTPUT_TOPICS = (TOPIC_ESTIMATE,)

    def __init__(self, stop_after: int):
        self.received: list[tuple[str, StateSample]] = []
        self.stop_after = stop_after
        self.handler_during_spin = None

    def on_state(self, topic: str, sample: StateSample) -> list[Publication]:
        self.received.append((topic, sample))
        if len(self.received) == self.stop_after:
            self.handler_during_spin = signal.getsignal(signal.SIGINT)
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C / ros2 launch shutdown
        return []

    def flush(self) -> list[Publication]:
        return [Publication(TOPIC_ESTIMATE, InertiaSample(stamp_ns=7, mass=99.0, izz=201.0))]


def test_host_identifier_receives_samples_and_flushes_after_sigint(world):
    rt = make_runtime(world)
    node = IdNode(stop_after=2)
    JointState = sys.modules["sensor_msgs.msg"].JointState
    Header = sys.modules["std_msgs.msg"].Header
    Time = sys.modules["builtin_interfaces.msg"].Time

    def js(sec: int, names: list[str]) -> Any:
        return JointState(header=Header(stamp=Time(sec=sec, nanosec=0)), name=names,
                          position=[0.5] * len(names))

    original_subscribe = FakeNode.create_subscription

    def subscribe_and_queue(self, msg_type, topic, callback, qos_profile, **kw):
        sub = original_subscribe(self, msg_type, topic, callback, qos_profile, **kw)
        sub.queue.append(js(1, ["joint_1"]) if topic == TOPIC_JOINT_STATES
                         else js(1, ["eta_1", "eta_2"]))
        return sub

    FakeNode.create_subscription = subscribe_and_queue
    try:
        host.host_identifier(rt, node)
    finally:
        FakeNode.create_subscription = original_subscribe
    assert node.handler_during_spin not in (signal.default_int_handler, signal.SIG_DFL)
    assert [t for t, _ in node.received] == [TOPIC_JOINT_STATES, TOPIC_LINK_STATES]
    assert node.received[1][1].names == ("eta_1", "eta_2")
    assert node.received[0][1].stamp_ns == 1_000_000_000
    est_pub, progress = rt.node.publishers  # the node's output, then payload/progress
    (flushed,) = est_pub.sent  # published after spin(): the context survived SIGINT
    assert flushed.inertia.m == 99.0
    assert progress.topic == "payload/progress"
    assert progress.sent[-1].stamp.sec == 2**31 - 1  # "left", after the flush


# =============================================================================================
# launch file


def test_launch_file_compiles():
    py_compile.compile(str(LAUNCH_FILE), doraise=True)


class Sub:
    """Base of the fake substitutions; ``perform(context)`` mirrors each real one."""


def perform(value: Any, ctx: dict[str, str]) -> str:
    """launch.utilities.perform_substitutions: a list concatenates its performed items."""
    if isinstance(value, str):
        return value
    if isinstance(value, (list, tuple)):
        return "".join(perform(v, ctx) for v in value)
    return value.perform(ctx)


class LaunchConfiguration(Sub):
    def __init__(self, variable_name, *, default=None):  # launch_configuration.py:36-41
        self.variable_name = variable_name

    def perform(self, ctx):  # launch_configuration.py:87
        return ctx[self.variable_name]


class PathJoinSubstitution(Sub):
    def __init__(self, substitutions):  # path_join_substitution.py:29
        self.substitutions = list(substitutions)

    def perform(self, ctx):  # path_join_substitution.py:43-46
        return os.path.join(*[perform(s, ctx) for s in self.substitutions])


class PythonExpression(Sub):
    def __init__(self, expression):  # python_expression.py:38
        self.expression = expression

    def perform(self, ctx):  # python_expression.py:69-72
        return str(eval(perform(self.expression, ctx), {}, math.__dict__))


class FindPackageShare(Sub):
    def __init__(self, package):  # find_package.py:39-45
        self.package = package

    def perform(self, ctx):  # find_package.py:110-112 (get_package_share_directory)
        return f"/opt/ws/install/{self.package}/share/{self.package}"


class Recorded:
    """An action/description recording its constructor arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class LaunchDescription(Recorded):  # launch_description.py:53-60
    def __init__(self, initial_entities=None, *, deprecated_reason=None):
        super().__init__()
        self.entities = list(initial_entities or [])


class DeclareLaunchArgument(Recorded):  # declare_launch_argument.py:106-114
    def __init__(self, name, *, default_value=None, description=None, choices=None, **kwargs):
        super().__init__(name, default_value=default_value, description=description,
                         choices=choices, **kwargs)
        if choices is not None and default_value is not None:
            assert default_value in choices  # declare_launch_argument.py:130-135


class ExecuteProcess(Recorded):  # execute_process.py:128-138 (condition: action.py:40)
    def __init__(self, *, cmd, prefix=None, name=None, cwd=None, env=None,
                 additional_env=None, **kwargs):
        super().__init__(cmd=list(cmd), **kwargs)


class OpaqueFunction(Recorded):  # launch/actions/opaque_function.py:49-75
    def __init__(self, *, function, args=None, kwargs=None, **left_over):
        super().__init__(function=function, args=list(args or []), kwargs=dict(kwargs or {}))

    def execute(self, ctx):
        return self.kwargs["function"](ctx, *self.kwargs["args"], **self.kwargs["kwargs"])


class Node(Recorded):  # launch_ros/actions/node.py:119-131
    def __init__(self, *, executable, package=None, name=None, namespace=None, exec_name=None,
                 parameters=None, remappings=None, ros_arguments=None, arguments=None,
                 **kwargs):
        super().__init__(executable=executable, package=package, name=name,
                         namespace=namespace, parameters=parameters, **kwargs)


class IfCondition(Recorded):  # launch/conditions/if_condition.py:38
    def __init__(self, predicate_expression):
        super().__init__()
        self.predicate_expression = predicate_expression


class ParameterValue(Recorded):  # launch_ros/parameter_descriptions.py:51-56
    def __init__(self, value, *, value_type=None):
        super().__init__()
        self.value, self.value_type = value, value_type


@pytest.fixture
def launch_description(monkeypatch):
    mods = {name: types.ModuleType(name) for name in (
        "launch", "launch.actions", "launch.conditions", "launch.substitutions", "launch_ros",
        "launch_ros.actions", "launch_ros.parameter_descriptions", "launch_ros.substitutions")}
    mods["launch"].LaunchDescription = LaunchDescription
    mods["launch.actions"].DeclareLaunchArgument = DeclareLaunchArgument
    mods["launch.actions"].ExecuteProcess = ExecuteProcess
    mods["launch.actions"].OpaqueFunction = OpaqueFunction
    mods["launch.conditions"].IfCondition = IfCondition
    for cls in (LaunchConfiguration, PathJoinSubstitution, PythonExpression):
        setattr(mods["launch.substitutions"], cls.__name__, cls)
    mods["launch_ros.actions"].Node = Node
    mods["launch_ros.parameter_descriptions"].ParameterValue = ParameterValue
    mods["launch_ros.substitutions"].FindPackageShare = FindPackageShare
    for name, mod in mods.items():
        monkeypatch.setitem(sys.modules, name, mod)
    spec = importlib.util.spec_from_file_location("payload_id_launch", LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.generate_launch_description()


def _launch_ctx(ld: LaunchDescription, **given: str) -> dict[str, str]:
    ctx = {a.args[0]: a.kwargs["default_value"] for a in ld.entities
           if isinstance(a, DeclareLaunchArgument)}
    ctx.update(given)
    return ctx


def test_launch_arguments_and_defaults(launch_description):
    ld = launch_description
    args = {a.args[0]: a.kwargs["default_value"] for a in ld.entities
            if isinstance(a, DeclareLaunchArgument)}
    assert args["params_file"] == DEFAULT_MSG_CONFIG == "paper_full_states.yaml"
    assert args["use_sim_time"] == "false"
    assert args["record"] == "false"
    assert args["namespace"] == ""
    assert float(args["real_time_factor"]) > 0
    assert "bag_dir" in args


def test_launch_starts_simulator_and_identifier(launch_description):
    ld = launch_description
    nodes = [a for a in ld.entities if isinstance(a, Node)]
    assert sorted(n.kwargs["executable"] for n in nodes) == ["identifier", "simulator"]
    ctx = _launch_ctx(ld, namespace="arm1", use_sim_time="true", real_time_factor="0")
    for n in nodes:
        assert n.kwargs["package"] == "payload_id"
        assert n.kwargs["name"] == n.kwargs["executable"]  # params-file keys match
        assert perform(n.kwargs["namespace"], ctx) == "arm1"
        path_sub, overrides = n.kwargs["parameters"]
        assert isinstance(path_sub, PathJoinSubstitution)
        assert isinstance(path_sub.substitutions[0], FindPackageShare)
        assert path_sub.substitutions[0].package == "payload_id"
        assert perform(path_sub, ctx) == \
            "/opt/ws/install/payload_id/share/payload_id/msg_configs/paper_full_states.yaml"
        assert perform(path_sub, dict(ctx, params_file="/tmp/mine.yaml")) == "/tmp/mine.yaml"
        sim_time = overrides["use_sim_time"]
        assert sim_time.value_type is bool and perform(sim_time.value, ctx) == "True"
        # launch's conditions accept True / 1 as well: so does every boolean argument here
        for spelling, value in (("True", "True"), ("1", "True"), ("0", "False"),
                                ("false", "False")):
            assert perform(sim_time.value, dict(ctx, use_sim_time=spelling)) == value
    sim = next(n for n in nodes if n.kwargs["executable"] == "simulator")
    rtf = sim.kwargs["parameters"][1]["real_time_factor"]
    assert rtf.value_type is float and perform(rtf.value, ctx) == "0"
    # the simulator waits for the identifier started beside it, and for the recorder when
    # recording (ros2 bag record subscribes only once it has discovered the topics)
    wait = sim.kwargs["parameters"][1]["wait_for_subscribers"]
    assert wait.value_type is int
    assert [perform(wait.value, dict(ctx, record=r)) for r in ("false", "true", "True")] == \
        ["1", "2", "2"]
    choices = {a.args[0]: a.kwargs["choices"] for a in ld.entities
               if isinstance(a, DeclareLaunchArgument)}
    assert set(choices["record"]) == set(choices["use_sim_time"]) >= {"true", "True", "1"}


def test_launch_stops_on_a_params_file_that_does_not_exist(launch_description, tmp_path):
    """launch_ros only warns about a missing parameter file and starts the nodes on their
    built-in defaults; the launch file's check runs before them and stops the launch."""
    ld = launch_description
    (check,) = [a for a in ld.entities if isinstance(a, OpaqueFunction)
                and a.kwargs["function"].__name__ == "_check_params_file"]
    first_node = next(i for i, a in enumerate(ld.entities) if isinstance(a, Node))
    assert ld.entities.index(check) < first_node
    mine = tmp_path / "mine.yaml"
    mine.write_text("/**:\n  ros__parameters: {}\n")
    assert check.execute(_launch_ctx(ld, params_file=str(mine))) == []
    with pytest.raises(RuntimeError, match=r"params_file '.*paper_strain_gauge\.yaml' does not "
                                           r"exist \(the shipped files in /opt/ws/install/"
                                           r"payload_id/share/payload_id/msg_configs"):
        check.execute(_launch_ctx(ld, params_file="paper_strain_gauge.yaml"))
    with pytest.raises(RuntimeError, match=r"shipped files in /opt/ws/install/"):
        check.execute(_launch_ctx(ld, params_file=str(tmp_path / "typo.yaml")))


def test_launch_with_record_stops_without_the_mcap_storage_plugin(launch_description,
                                                                  monkeypatch):
    """ros2 bag record -s mcap exits at once without the rosbag2_storage_mcap plugin (its -s
    choices are the registered writers), and the simulator would then wait wait_timeout for
    a recorder: with record:=true the launch stops first and says what to install. The fake
    is ament_index_python.packages (packages.py: get_package_share_directory raises
    PackageNotFoundError, a KeyError)."""
    ld = launch_description
    (check,) = [a for a in ld.entities if isinstance(a, OpaqueFunction)
                and a.kwargs["function"].__name__ == "_check_recorder"]
    first_node = next(i for i, a in enumerate(ld.entities) if isinstance(a, Node))
    assert ld.entities.index(check) < first_node
    installed = set()

    class PackageNotFoundError(KeyError):
        pass

    def get_package_share_directory(name):
        if name not in installed:
            raise PackageNotFoundError(f"package '{name}' not found")
        return f"/opt/ros/humble/share/{name}"

    packages = types.ModuleType("ament_index_python.packages")
    packages.PackageNotFoundError = PackageNotFoundError
    packages.get_package_share_directory = get_package_share_directory
    monkeypatch.setitem(sys.modules, "ament_index_python", types.ModuleType("ament_index_python"))
    monkeypatch.setitem(sys.modules, "ament_index_python.packages", packages)
    for off in ("false", "False", "0"):  # not recording: the plugin is not needed
        assert check.execute(_launch_ctx(ld, record=off)) == []
    for on in ("true", "True", "1"):
        with pytest.raises(RuntimeError, match=r"needs the MCAP storage plugin.*apt install "
                                               r"ros-\$ROS_DISTRO-rosbag2-storage-mcap"):
            check.execute(_launch_ctx(ld, record=on))
    installed.add("rosbag2_storage_mcap")
    assert check.execute(_launch_ctx(ld, record="true")) == []


@pytest.mark.parametrize("namespace, prefix", [("", ""), ("arm1", "/arm1"), ("/arm1/", "/arm1"),
                                               ("/a/b", "/a/b")])
def test_launch_records_every_suite_topic_when_asked(launch_description, namespace, prefix):
    ld = launch_description
    (rec,) = [a for a in ld.entities if isinstance(a, ExecuteProcess)]
    cond = rec.kwargs["condition"]
    assert isinstance(cond, IfCondition)
    ctx = _launch_ctx(ld, namespace=namespace, bag_dir="run1")
    assert perform(cond.predicate_expression, ctx) == "False"  # default: not recording
    for spelling in ("true", "True", "1"):
        assert perform(cond.predicate_expression, dict(ctx, record=spelling)) == "True"
    cmd = [perform(part, ctx) for part in rec.kwargs["cmd"]]
    assert cmd[:7] == ["ros2", "bag", "record", "-s", "mcap", "-o", "run1"]
    expected = sorted(t if t.startswith("/") else f"{prefix}/{t}" for t in TOPIC_TYPES)
    assert sorted(cmd[7:]) == expected
    assert "/diagnostics" in cmd


def test_launch_default_bag_dir_is_timestamped(launch_description):
    ld = launch_description
    (rec,) = [a for a in ld.entities if isinstance(a, ExecuteProcess)]
    out = perform(rec.kwargs["cmd"][6], _launch_ctx(ld))
    assert re.fullmatch(r"payload_id_\d{4}_\d{2}_\d{2}-\d{2}_\d{2}_\d{2}", out)


def test_loopback_on_rclpy_confines_whichever_rmw_runs():
    from payload_id.ros.dds import LOOPBACK_CONFIG
    from payload_id.ros.executables import confine_rclpy_to_loopback

    # Humble's default RMW (Fast DDS) ignores CYCLONEDDS_URI: ROS_LOCALHOST_ONLY is what it reads
    env: dict[str, str] = {}
    confine_rclpy_to_loopback(env)
    assert env == {"ROS_LOCALHOST_ONLY": "1"}
    # rmw_cyclonedds: the built-in runtime's own config, and not ROS_LOCALHOST_ONLY beside it
    env = {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp", "CYCLONEDDS_URI": "file:///mine.xml"}
    confine_rclpy_to_loopback(env)
    assert env == {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp",
                   "CYCLONEDDS_URI": LOOPBACK_CONFIG.as_uri()}
    # already confined by the user: left as it is
    env = {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp", "ROS_LOCALHOST_ONLY": "1"}
    confine_rclpy_to_loopback(env)
    assert env == {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp", "ROS_LOCALHOST_ONLY": "1"}


def test_the_identifier_on_rclpy_names_its_status_after_its_fully_qualified_name(world):
    """executables._make_runtime on rclpy hands Node.get_fully_qualified_name() to the node
    logic: its /diagnostics status is '/arm1/identifier: payload estimate'."""
    import argparse

    from payload_id.nodes.identifier import IdentifierNode
    from payload_id.nodes.simulator import SimulatorNode
    from payload_id.ros.executables import _make_runtime

    opts = argparse.Namespace(dds=False, loopback=False)
    runtime, node = _make_runtime(IdentifierNode, ["--ros-args", "-r", "__ns:=/arm1"], opts)
    assert runtime.fully_qualified_name == "/arm1/identifier"
    assert node.status_name == "/arm1/identifier: payload estimate"
    runtime.close()
    runtime, sim = _make_runtime(SimulatorNode, ["--ros-args", "-r", "__ns:=/arm1"], opts)
    assert isinstance(sim, SimulatorNode)   # the simulator reports nothing under its name
    runtime.close()
