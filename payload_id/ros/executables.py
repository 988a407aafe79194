"""The ``simulator`` and ``identifier`` executables, on rclpy or on the built-in DDS runtime.

::

    simulator  [--dds] [--loopback] [--ros-args -p name:=value --params-file F -r from:=to ...]
    identifier [--dds] [--loopback] [--ros-args ...]
    python -m payload_id.ros.executables simulator|identifier [same options]

Runtime: rclpy (:mod:`payload_id.ros.rclpy_runtime`) when it is importable and ``--dds`` is
not given, else the built-in DDS runtime (:class:`payload_id.ros.dds.runtime.DdsRuntime`).
``--loopback`` confines DDS to the loopback interface: on the built-in runtime with the shipped
CycloneDDS configuration (also ``PAYLOAD_ID_DDS_LOOPBACK=1``); on rclpy see
:func:`confine_rclpy_to_loopback`.

The node is built from the runtime's parameters before it is hosted. An invalid parameter or
command line prints ``error: parameter 'NAME': ...`` (or ``error: ...``) to stderr and exits with
status 2; on the DDS runtime this happens before any DDS entity exists (no traffic), on rclpy
the ROS node exists already (rclpy declares the parameters on it). SIGINT/SIGTERM stop the node
cleanly (the identifier publishes its final results first) and exit with status 0 -- also
during the start-up (the handlers are installed before the heavy imports). With
``PAYLOAD_ID_PARENT_PID=<pid>`` (``payload-id demo`` sets it) the node also stops as on SIGTERM
when that process is no longer its parent, so it cannot outlive the program that started it.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from typing import Any, Callable, Sequence

# Only light imports here: the signal handlers are installed before the node's modules (numpy,
# scipy, cyclonedds) load, so a SIGINT during the start-up is a clean exit 0 too.

EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2
#: Environment variable: the PID of the process that started this node (see _watch_parent).
ENV_PARENT_PID = "PAYLOAD_ID_PARENT_PID"


class _Stop(BaseException):
    """SIGINT/SIGTERM outside the runtime's spin loop."""


def _on_signal(signum: int, frame: Any) -> None:
    raise _Stop(signum)


def _parameter_help(specs: Sequence[Any]) -> str:
    lines = ["parameters (--ros-args -p name:=value, or --params-file FILE):"]
    for spec in specs:
        bounds = ""
        if spec.choices:
            bounds = f" {{{', '.join(spec.choices)}}}"
        elif spec.minimum is not None or spec.maximum is not None:
            bounds = f" [{spec.minimum}, {spec.maximum}]"
        lines.append(f"  {spec.name} = {spec.default!r}{bounds}\n      {spec.description}")
    return "\n".join(lines)


def _parse_options(prog: str, app_args: Sequence[str],
                   specs: Sequence[Any] = ()) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog=prog, description=f"payload_id {prog} node (ROS 2 arguments after --ros-args)",
        epilog=_parameter_help(specs) if specs else None,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dds", action="store_true",
                        help="use the built-in DDS runtime even if rclpy is importable")
    parser.add_argument("--loopback", action="store_true",
                        help="confine DDS traffic to the loopback interface (127.0.0.1)")
    return parser.parse_args(list(app_args))


class MissingRuntime(RuntimeError):
    """No DDS runtime to run on (rclpy not sourced, cyclonedds not installed): an installation
    problem, exit 2 like ``payload-id`` for a missing extra."""


def _error(message: str) -> int:
    sys.stderr.write(f"error: {message}\n")
    sys.stderr.flush()
    return EXIT_USAGE


def _use_rclpy(force_dds: bool) -> bool:
    if force_dds:
        return False
    from payload_id.ros.rclpy_runtime import rclpy_available

    return rclpy_available()


def confine_rclpy_to_loopback(env: dict[str, str] | None = None) -> str:
    """``--loopback`` on rclpy: set what confines the RMW to 127.0.0.1 before rclpy starts;
    returns what was done.

    - ``ROS_LOCALHOST_ONLY=1`` already set: nothing (every RMW honours it);
    - ``RMW_IMPLEMENTATION=rmw_cyclonedds_cpp``: ``CYCLONEDDS_URI`` = the shipped loopback
      configuration, the one the built-in runtime uses, so the two discover each other by
      unicast on 127.0.0.1 (Humble's rmw_cyclonedds reads CYCLONEDDS_URI, rmw_node.cpp);
    - any other RMW (Humble's default is Fast DDS, which ignores CYCLONEDDS_URI):
      ``ROS_LOCALHOST_ONLY=1``.

    Not both at once for rmw_cyclonedds: with ROS_LOCALHOST_ONLY it prepends its own
    NetworkInterface 127.0.0.1 fragment to CYCLONEDDS_URI's configuration."""
    env = os.environ if env is None else env  # type: ignore[assignment]
    if env.get("ROS_LOCALHOST_ONLY", "").strip() == "1":
        return "ROS_LOCALHOST_ONLY=1 (already set)"
    if env.get("RMW_IMPLEMENTATION", "").strip() == "rmw_cyclonedds_cpp":
        from payload_id.ros.dds import LOOPBACK_CONFIG

        env["CYCLONEDDS_URI"] = LOOPBACK_CONFIG.as_uri()
        return f"CYCLONEDDS_URI={env['CYCLONEDDS_URI']}"
    env["ROS_LOCALHOST_ONLY"] = "1"
    return "ROS_LOCALHOST_ONLY=1"


def _node(node_cls: type, params: Any, full_name: str) -> Any:
    """The node logic from its parameters; a class that names what it reports after the node
    (``NAMED``: the identifier's /diagnostics status) also gets its fully qualified name."""
    if getattr(node_cls, "NAMED", False):
        return node_cls(params, full_name=full_name)
    return node_cls(params)


def _make_runtime(node_cls: type, argv: list[str], opts: argparse.Namespace
                  ) -> tuple[Any, Any]:
    """(runtime, node): the node is built from the runtime's parameters, before any DDS
    entity of the built-in runtime exists."""
    if _use_rclpy(opts.dds):
        if opts.loopback:
            confine_rclpy_to_loopback()
        from payload_id.ros.rclpy_runtime import RclpyRuntime

        runtime = RclpyRuntime(node_cls.NAME, node_cls.PARAMETERS,
                               args=[sys.argv[0] if sys.argv else node_cls.NAME] + argv)
        try:
            return runtime, _node(node_cls, runtime.params, runtime.fully_qualified_name)
        except BaseException:
            runtime.close()
            raise
    from payload_id.config import fully_qualified_name
    from payload_id.nodes.params import check_ros_types
    from payload_id.ros.args import node_options

    options = node_options(argv, node_cls.NAME)
    check_ros_types(node_cls.PARAMETERS, options.params)  # as rclpy's typed declarations do
    node = _node(node_cls, options.params,  # validate before the participant exists
                 fully_qualified_name(options.node_name, options.namespace))
    try:
        from payload_id.ros.dds.runtime import DdsRuntime
    except ImportError as exc:  # pragma: no cover - depends on the installation
        from payload_id.extras import install_hint

        raise MissingRuntime(
            (f"--dds needs cyclonedds, which is not importable ({exc}): {install_hint('dds')}"
             if opts.dds else
             f"neither rclpy nor cyclonedds is importable ({exc}): source a ROS 2 "
             f"installation, or {install_hint('dds')} for the built-in runtime")) from exc
    runtime = DdsRuntime(options.node_name, options.namespace, params=options.params,
                         remappings=options.remappings, loopback=opts.loopback or None,
                         log_level=options.log_level, enclave=options.enclave,
                         app_args=options.app_args)
    return runtime, node


def _check_sensor_sets(parsed: Any, own: str) -> None:
    """A params file with both a ``simulator`` and an ``identifier`` section must give both the
    same sensors: otherwise every link_states message would be rejected at run time.

    ``own``: this executable's built-in node name; its name and namespace on the command line
    (``-r __node:=``, ``-r __ns:=``) apply to it, the other node is looked up by its built-in
    name in the same namespace."""
    from payload_id.config import check_sensor_consistency

    me = parsed.node_name(own)
    ns = parsed.namespace("", me)
    other = "identifier" if own == "simulator" else "simulator"
    names = {own: me, other: other}
    store = parsed.parameter_store()  # the files are read once
    if not all(store.has_node_entry(n, ns) for n in names.values()):
        return
    check_sensor_consistency(store.for_node(names["simulator"], ns),
                             store.for_node(names["identifier"], ns))


def _watch_parent(env_value: str | None) -> None:
    """``PAYLOAD_ID_PARENT_PID=<pid>`` (set by ``payload-id demo``): stop as on SIGTERM once
    that process is no longer our parent (it died without stopping us), so no node outlives
    the program that started it."""
    if not env_value:
        return
    try:
        parent = int(env_value)
    except ValueError:
        return
    import threading

    def watch() -> None:
        while True:
            if os.getppid() != parent:
                os.kill(os.getpid(), signal.SIGTERM)
                return
            time.sleep(0.5)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def _run(load_node_class: Callable[[], type], argv: Sequence[str] | None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    from payload_id.threads import limit_process_blas

    limit_process_blas()  # one BLAS thread: the same bits as a replay, no oversubscription
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    for s in old:
        signal.signal(s, _on_signal)
    runtime = None
    try:
        from payload_id.config import ConfigError
        from payload_id.nodes.params import ParameterError
        from payload_id.ros.args import RosArgsError, parse_ros_args
        from payload_id.ros.runtime import host_identifier, host_simulator

        node_cls = load_node_class()
        try:
            parsed = parse_ros_args(argv)
            opts = _parse_options(node_cls.NAME, parsed.app_args, node_cls.PARAMETERS)
            _check_sensor_sets(parsed, node_cls.NAME)
            runtime, node = _make_runtime(node_cls, argv, opts)
        except ParameterError as exc:
            return _error(str(exc))
        except (RosArgsError, ConfigError, ValueError, MissingRuntime) as exc:
            return _error(str(exc))
        except SystemExit as exc:  # argparse: --help or bad option
            return int(exc.code or 0) if not isinstance(exc.code, str) else _error(exc.code)
        except RuntimeError as exc:
            sys.stderr.write(f"error: {exc}\n")
            return EXIT_FAILURE
        _watch_parent(os.environ.get(ENV_PARENT_PID))
        if node_cls.NAME == "simulator":
            stats = host_simulator(runtime, node)
            extra = ""
            if stats.wall_s > 0:
                extra = (f"; {stats.wall_s:.2f} s wall, real-time factor "
                         f"{stats.achieved_rtf:.2f}")
                if stats.flow_wait_s > 0.01:
                    extra += f", {stats.flow_wait_s:.2f} s waiting for consumers"
            runtime.log("info", f"stopped after {node.k} steps (t = {node.time_s:.6f} s)"
                                + extra)
        else:
            from payload_id.identification.pipeline import warm_up

            # the first identify() in a process imports scipy code and builds the models
            # (~1 s): pay it now, before subscribing, not on the first window
            took = warm_up(node.config, dt=1.0 / node.rate)
            runtime.log("debug", f"warm-up of method {node.config.method}: {took:.2f} s")
            host_identifier(runtime, node)
            c = node.counters
            runtime.log("info", f"stopped: {c.windows} window(s), {c.estimates} estimate(s), "
                                f"{c.paired} paired sample(s)")
        return EXIT_OK
    except (_Stop, KeyboardInterrupt):
        return EXIT_OK
    finally:
        if runtime is not None:
            try:
                runtime.close()
            except (_Stop, KeyboardInterrupt):
                pass
        for s, h in old.items():
            signal.signal(s, h)


def _simulator_class() -> type:
    from payload_id.nodes.simulator import SimulatorNode

    return SimulatorNode


def _identifier_class() -> type:
    from payload_id.nodes.identifier import IdentifierNode

    return IdentifierNode


def simulator_main(argv: Sequence[str] | None = None) -> int:
    """The ``simulator`` executable; returns the exit status."""
    return _run(_simulator_class, argv)


def identifier_main(argv: Sequence[str] | None = None) -> int:
    """The ``identifier`` executable; returns the exit status."""
    return _run(_identifier_class, argv)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m payload_id.ros.executables simulator|identifier [options]``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    mains = {"simulator": simulator_main, "identifier": identifier_main}
    if not argv or argv[0] not in mains:
        return _error("usage: python -m payload_id.ros.executables simulator|identifier "
                      "[--dds] [--loopback] [--ros-args ...]")
    return mains[argv[0]](argv[1:])


if __name__ == "__main__":
    sys.exit(main())
