"""ROS 2 command-line arguments (``--ros-args ...``) parsed without ROS.

The built-in DDS runtime accepts the same command lines as an rclpy node::

    simulator --steps 10 --ros-args -r __node:=sim -r __ns:=/arm -p period_s:=0.001 \\
        --params-file msg_configs/paper.yaml -r joint_states:=/robot/joints --log-level debug

Supported inside ``--ros-args`` (until ``--`` or the end): ``-r/--remap [node:]from:=to``
(including ``__node``/``__name`` and ``__ns``, which must be absolute as rcl requires),
``-p/--param [node:]name:=value`` (value typed as rcl types it), ``--params-file FILE``, ``--log-level [logger:=]LEVEL``, ``-e/--enclave E``;
the rcl logging switches (``--enable-rosout-logs`` ...) and ``--log-config-file F`` are accepted
and ignored. Anything else inside ``--ros-args`` is an error, as in rcl. Everything outside
``--ros-args`` sections is returned, in order, as the executable's own arguments. Parameters are
resolved with rcl's rules (:mod:`payload_id.config`): in particular a node section of a params
file that has a ``/**`` section beats a plain ``-p name:=value`` whatever their order.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

LOG_LEVELS = ("debug", "info", "warn", "error", "fatal", "unset")

_NAME_TOKEN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_PARAM_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
_IGNORED_FLAGS = (
    "--enable-rosout-logs", "--disable-rosout-logs", "--enable-stdout-logs",
    "--disable-stdout-logs", "--enable-external-lib-logs", "--disable-external-lib-logs",
)
_IGNORED_WITH_VALUE = ("--log-config-file",)


class RosArgsError(ValueError):
    """An invalid ROS 2 command-line argument; the message quotes it."""


@dataclass(frozen=True)
class Remap:
    """One ``-r [node:]from:=to`` rule; ``node`` limits it to the node of that name."""

    source: str
    target: str
    node: str | None = None


@dataclass(frozen=True)
class ParamOverride:
    """One ``-p [node:]name:=value`` override, value already typed (rcl's rules)."""

    name: str
    value: Any
    node: str | None = None


@dataclass(frozen=True)
class ParamsFile:
    """One ``--params-file FILE``."""

    path: Path


@dataclass(frozen=True)
class RosArgs:
    """The parsed command line.

    ``parameter_sources`` keeps ``--params-file`` and ``-p`` in command-line order, the order in
    which rcl fills its parameter store (:class:`payload_id.config.ParameterStore`). Use
    :meth:`node_name`,
    :meth:`namespace`, :meth:`remap_rules` and :meth:`parameters` to get what applies to one node.
    """

    app_args: tuple[str, ...] = ()
    remaps: tuple[Remap, ...] = ()
    parameter_sources: tuple[ParamOverride | ParamsFile, ...] = ()
    log_level: str | None = None
    logger_levels: tuple[tuple[str, str], ...] = ()
    enclave: str | None = None
    has_ros_args: bool = False

    def node_name(self, default: str) -> str:
        """``-r __node:=name`` (or ``__name``) for the node whose built-in name is ``default``."""
        name = default
        for rule in self.remaps:
            if rule.source in ("__node", "__name") and rule.node in (None, default):
                name = rule.target
                break
        return name

    def namespace(self, default: str = "", node_name: str | None = None) -> str:
        """``-r __ns:=/ns`` (absolute, normalized), else ``default`` normalized."""
        ns = default
        for rule in self.remaps:
            if rule.source == "__ns" and rule.node in (None, node_name):
                ns = rule.target
                break
        return normalize_namespace(ns)

    def remap_rules(self, *node_names: str) -> tuple[tuple[str, str], ...]:
        """Topic remap rules ``(from, to)`` that apply to a node known by any of ``node_names``
        (global rules and ``node:from:=to`` rules of those names), in command-line order."""
        return tuple((r.source, r.target) for r in self.remaps
                     if r.source not in ("__node", "__name", "__ns")
                     and (r.node is None or r.node in node_names))

    def parameter_store(self):
        """The params files and ``-p`` overrides in one
        :class:`payload_id.config.ParameterStore`, filled in command-line order as rcl fills
        it (``-p name:=value`` into the entry ``/**``, ``-p node:name:=value`` into ``node``)."""
        from payload_id.config import ParameterStore

        store = ParameterStore()
        for source in self.parameter_sources:
            if isinstance(source, ParamsFile):
                store.read_file(source.path)
            else:
                store.set(source.node or "/**", source.name, source.value)
        return store

    def parameters(self, node_name: str, namespace: str = "") -> dict[str, Any]:
        """Flat parameters of the node ``namespace/node_name``, as rclpy's node gets them."""
        return self.parameter_store().for_node(node_name, namespace)


def normalize_namespace(ns: str) -> str:
    """``""``/``"/"`` -> ``""``; ``"arm"``/``"/arm/"`` -> ``"/arm"``; invalid: ``RosArgsError``."""
    if not isinstance(ns, str):
        raise RosArgsError(f"namespace must be a string, got {ns!r}")
    stripped = ns.strip("/")
    if not stripped:
        return ""
    tokens = stripped.split("/")
    for token in tokens:
        if not _NAME_TOKEN.match(token):
            raise RosArgsError(
                f"invalid namespace {ns!r}: token {token!r} must be letters, digits and '_' and "
                f"not start with a digit")
    return "/" + "/".join(tokens)


def _split_assignment(text: str, flag: str) -> tuple[str | None, str, str]:
    if ":=" not in text:
        raise RosArgsError(f"{flag} {text!r}: expected 'name:=value'")
    lhs, rhs = text.split(":=", 1)
    node = None
    if ":" in lhs:
        node, lhs = lhs.split(":", 1)
        if not _NAME_TOKEN.match(node):
            raise RosArgsError(f"{flag} {text!r}: invalid node name {node!r}")
    if not lhs:
        raise RosArgsError(f"{flag} {text!r}: empty name before ':='")
    return node, lhs, rhs


def _parse_value(name: str, text: str) -> Any:
    """A ``-p`` value as rcl reads it (``rcl_parse_yaml_value``: a YAML scalar or array,
    typed by :func:`payload_id.config.rcl_value`; an empty value is refused)."""
    from payload_id.config import ParameterValueError, compose_yaml, rcl_value

    where = f"-p {name}:={text!r}"
    if text == "":
        raise RosArgsError(f"{where}: no value (rcl refuses an empty value; write {name}:=\"''\" "
                           "for an empty string)")
    try:
        node = compose_yaml(text, where)
        return rcl_value(node, where)
    except ParameterValueError as exc:
        raise RosArgsError(str(exc)) from exc


def parse_ros_args(argv: Sequence[str]) -> RosArgs:
    """Parse a full command line (without the program name)."""
    app: list[str] = []
    remaps: list[Remap] = []
    sources: list[ParamOverride | ParamsFile] = []
    log_level: str | None = None
    logger_levels: list[tuple[str, str]] = []
    enclave: str | None = None
    has_ros_args = False
    args = list(argv)
    i = 0
    in_ros = False

    def value_of(flag: str) -> str:
        nonlocal i
        if i + 1 >= len(args):
            raise RosArgsError(f"{flag} needs a value")
        i += 1
        return args[i]

    while i < len(args):
        arg = args[i]
        if arg == "--ros-args":
            in_ros = True
            has_ros_args = True
        elif not in_ros:
            app.append(arg)
        elif arg == "--":
            in_ros = False
        elif arg in ("-r", "--remap"):
            text = value_of(arg)
            node, source, target = _split_assignment(text, arg)
            if not target:
                raise RosArgsError(f"{arg} {text!r}: empty replacement")
            if source in ("__node", "__name"):
                if not _NAME_TOKEN.match(target):
                    raise RosArgsError(f"{arg} {text!r}: invalid node name {target!r}")
            elif source == "__ns":
                if not target.startswith("/") or (target != "/" and target.endswith("/")):
                    raise RosArgsError(f"{arg} {text!r}: the namespace must be fully qualified "
                                       f"(start with '/', no trailing '/'), as rcl requires")
                target = normalize_namespace(target) or "/"
            remaps.append(Remap(source, target, node))
        elif arg in ("-p", "--param"):
            text = value_of(arg)
            node, name, raw = _split_assignment(text, arg)
            if name.startswith("qos_overrides."):
                raise RosArgsError(f"{arg} {text!r}: QoS overrides are not supported: the "
                                   "suite's topics have fixed QoS (docs/ros2.md, Topics)")
            if not _PARAM_NAME.match(name):
                raise RosArgsError(f"{arg} {text!r}: invalid parameter name {name!r}")
            sources.append(ParamOverride(name, _parse_value(name, raw), node))
        elif arg == "--params-file":
            sources.append(ParamsFile(Path(value_of(arg))))
        elif arg == "--log-level":
            text = value_of(arg)
            if ":=" in text:
                logger, level = text.split(":=", 1)
                level = level.lower()
                if level not in LOG_LEVELS:
                    raise RosArgsError(f"--log-level {text!r}: level must be one of {LOG_LEVELS}")
                logger_levels.append((logger, level))
            else:
                level = text.lower()
                if level not in LOG_LEVELS:
                    raise RosArgsError(f"--log-level {text!r}: level must be one of {LOG_LEVELS}")
                log_level = level
        elif arg in ("-e", "--enclave"):
            enclave = value_of(arg)
        elif arg in _IGNORED_FLAGS:
            pass
        elif arg in _IGNORED_WITH_VALUE:
            value_of(arg)
        else:
            raise RosArgsError(f"unknown ROS argument {arg!r} after --ros-args")
        i += 1
    return RosArgs(
        app_args=tuple(app), remaps=tuple(remaps), parameter_sources=tuple(sources),
        log_level=log_level, logger_levels=tuple(logger_levels), enclave=enclave,
        has_ros_args=has_ros_args,
    )


@dataclass(frozen=True)
class NodeOptions:
    """What a runtime needs of one node, resolved from :class:`RosArgs`."""

    node_name: str
    namespace: str
    remappings: tuple[tuple[str, str], ...]
    params: dict[str, Any] = field(default_factory=dict)
    log_level: str = "info"
    enclave: str = "/"
    app_args: tuple[str, ...] = ()


def node_options(argv: Sequence[str], default_node_name: str,
                 default_namespace: str = "") -> NodeOptions:
    """Parse ``argv`` and resolve everything for the node built in as ``default_node_name``."""
    parsed = parse_ros_args(argv)
    name = parsed.node_name(default_node_name)
    ns = parsed.namespace(default_namespace, default_node_name)
    level = parsed.log_level or "info"
    for logger, lvl in parsed.logger_levels:
        if logger in (name, default_node_name):
            level = lvl
    if level == "unset":
        level = "info"
    return NodeOptions(
        node_name=name,
        namespace=ns,
        remappings=parsed.remap_rules(default_node_name, name),
        params=parsed.parameters(name, ns),
        log_level=level,
        enclave=parsed.enclave or "/",
        app_args=parsed.app_args,
    )
