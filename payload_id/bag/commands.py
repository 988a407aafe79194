"""``payload-id record`` and ``payload-id replay`` (registered by :mod:`payload_id.cli`).

::

    payload-id record OUT [--topics T ...] [--version 8|9] [--duration S] [--compression zstd]
                          [--namespace NS] [--volatile] [--loopback] [--ros-args ...]
    payload-id replay BAG [--params-file F] [--method M] [--namespace NS] [--json OUT]
                          [--quiet] [--ros-args -p name:=value --params-file F ...]

Exit status: 0 done; 1 runtime failure; 2 bad input (bag exists / is no bag / lacks topics,
invalid parameter or option).
"""
from __future__ import annotations

import argparse
import sys
import warnings
from typing import Any

from payload_id.arguments import positive_float

EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2


def _error(message: str, code: int = EXIT_USAGE) -> int:
    print(f"error: {message}", file=sys.stderr, flush=True)
    return code


def cmd_record(args: argparse.Namespace) -> int:
    from payload_id.bag.recorder import record
    from payload_id.bag.writer import BagError
    from payload_id.ros.args import RosArgsError, node_options

    ros_args = list(args.ros_args or [])
    try:
        opts = node_options(["--ros-args", *ros_args] if ros_args else [], "recorder",
                            default_namespace=args.namespace or "")
        if args.duration is not None and not args.duration > 0:
            raise ValueError(f"--duration must be > 0 s, got {args.duration}")
        kwargs: dict[str, Any] = dict(
            topics=args.topics or None, namespace=opts.namespace, remappings=opts.remappings,
            node_name=opts.node_name, version=args.version, compression=args.compression,
            loopback=args.loopback or None, volatile=args.volatile, enclave=opts.enclave)
        summary = record(args.out, duration_s=args.duration, **kwargs)
    except (BagError, RosArgsError, ValueError) as exc:
        return _error(str(exc))
    # a missing cyclonedds / rosbags / mcap: payload_id.cli.main names the extra to install
    return EXIT_OK if summary is not None else EXIT_FAILURE


def cmd_replay(args: argparse.Namespace) -> int:
    from payload_id.bag.reader import BagWarning
    from payload_id.bag.replay import format_summary, format_table, replay
    from payload_id.bag.writer import BagError
    from payload_id.config import ConfigError
    from payload_id.nodes.params import ParameterError
    from payload_id.outputs import output_problem
    from payload_id.ros.args import RosArgsError, normalize_namespace, parse_ros_args

    problem = output_problem(args.json, (".json",))
    if problem:
        return _error(problem)
    try:
        ns = normalize_namespace(args.namespace or "")
        params_file = args.params_file
        overrides: dict = {}
        if args.ros_args:
            # the params file and the --ros-args in one store, in that order, as the live
            # node resolves them (rcl: a node section of the file beats a plain -p)
            from payload_id.config import find_msg_config

            files = ["--params-file", str(find_msg_config(params_file))] if params_file else []
            overrides = parse_ros_args(["--ros-args", *files, *args.ros_args]).parameters(
                "identifier", ns)
            params_file = None
        elif params_file:
            from payload_id.config import find_msg_config, load_params_file

            overrides = load_params_file(find_msg_config(params_file), "identifier", ns)
            params_file = None
        from payload_id.nodes.identifier import IdentifierNode
        from payload_id.nodes.params import check_ros_types

        check_ros_types(IdentifierNode.PARAMETERS, overrides)  # as the ROS 2 node reads them
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", BagWarning)
            result = replay(args.bag, overrides, params_file=params_file,
                            method=args.method, namespace=ns)
    except (BagError, ConfigError, ParameterError, RosArgsError, ValueError) as exc:
        return _error(str(exc))
    for w in caught:
        if issubclass(w.category, BagWarning):
            print(f"warning: {w.message}", file=sys.stderr)
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    sys.stderr.flush()
    if not args.quiet:
        method = result.method
        print(f"replay of {args.bag}: {result.topics['joint_states']} + "
              f"{result.topics['link_states']}; identifier parameters from "
              f"{args.params_file or '(defaults)'}, method {method}")
        print(format_table(result))
        print(format_summary(result), flush=True)
    if args.json:
        try:
            path = result.write_json(args.json)
        except OSError as exc:
            return _error(f"cannot write {args.json}: {exc}", EXIT_FAILURE)
        if not args.quiet:
            print(f"wrote {path}")
    if not result.windows:
        return _error("no window identified in the bag" + (
            f" ({'; '.join(result.notes)})" if result.notes else
            " (it holds no window's worth of clean, paired samples)"), EXIT_FAILURE)
    return EXIT_OK


def register(subparsers: Any) -> None:
    """Add ``record`` and ``replay`` to the ``payload-id`` subcommands."""
    # light imports only: the commands register without the bag extra (running them says
    # which extra to install)
    from payload_id.config import DEFAULT_MSG_CONFIG as DEFAULT_PARAMS_FILE
    from payload_id.nodes.samples import SUITE_TOPICS

    r = subparsers.add_parser(
        "record", help="record the suite's DDS topics into a rosbag2 MCAP bag",
        description="Record the suite topics (" + ", ".join(SUITE_TOPICS) + ") from DDS into a "
        "new rosbag2 directory (metadata.yaml + .mcap) until SIGINT/SIGTERM or --duration. "
        "Topics, namespace and remappings resolve as for a ROS 2 node (--ros-args -r "
        "__ns:=/arm); receive time is the log time.")
    r.add_argument("out", help="bag directory to create (must not exist)")
    r.add_argument("--topics", nargs="+", metavar="TOPIC",
                   help="record only these suite topics (default: all)")
    r.add_argument("--version", type=int, choices=(8, 9), default=8,
                   help="rosbag2 bag version: 8 (Humble, default) or 9 (Jazzy)")
    r.add_argument("--duration", type=positive_float, default=None, metavar="S",
                   help="stop after S seconds of wall time (default: until SIGINT/SIGTERM)")
    r.add_argument("--compression", choices=("zstd",), default=None,
                   help="zstd MCAP chunk compression")
    r.add_argument("--namespace", default="", help="namespace of the suite's topics")
    r.add_argument("--volatile", action="store_true",
                   help="read the latched result topics volatile (also matches volatile "
                        "publishers; results published before the start are not recorded)")
    r.add_argument("--loopback", action="store_true",
                   help="confine DDS to the loopback interface (also PAYLOAD_ID_DDS_LOOPBACK=1)")
    r.add_argument("--ros-args", nargs=argparse.REMAINDER, default=[], dest="ros_args",
                   help="ROS 2 arguments (-r __ns:=/arm, -r from:=to, -r __node:=name); "
                        "last on the command line, after OUT")
    r.set_defaults(func=cmd_record)

    p = subparsers.add_parser(
        "replay", help="re-identify a recorded bag offline with the identifier node logic",
        description="Feed the bag's joint_states/link_states in header-stamp order to the "
        "identifier node logic (synchronous, as fast as possible); print every window and "
        "compare with the live estimates recorded in the bag.")
    p.add_argument("bag", help="bag directory (metadata.yaml + .mcap or .db3 files), or one "
                   ".mcap or .db3 file")
    p.add_argument("--params-file", default=DEFAULT_PARAMS_FILE,
                   help=f"identifier parameters: ROS 2 params file (default {DEFAULT_PARAMS_FILE})")
    p.add_argument("--method", default=None, help="identification.method (paper, modal, ml, frequency)")
    p.add_argument("--namespace", default="",
                   help="namespace of the recorded topics (/arm for /arm/joint_states)")
    p.add_argument("--json", default=None, metavar="OUT", help="write the windows as JSON")
    p.add_argument("--quiet", action="store_true", help="print nothing but warnings/errors")
    p.add_argument("--ros-args", nargs=argparse.REMAINDER, default=[], dest="ros_args",
                   help="identifier parameter overrides as for the node: -p name:=value, "
                        "--params-file F; last on the command line, after BAG")
    p.set_defaults(func=cmd_replay)
