"""Params files and -p overrides resolved with rcl's rules (payload_id.config).

The expectations are those of rcl_yaml_param_parser and rclpy's Node.get_parameters on ROS 2
Humble (its test_node.py checks the same wildcard, order and nesting rules)."""
from __future__ import annotations

import math
from pathlib import Path

import pytest

from payload_id.config import (ConfigError, ParameterStore, find_msg_config, fully_qualified_name,
                               load_params_file, node_name_matches, rcl_scalar,
                               _installed_msg_configs)
from payload_id.ros.args import parse_ros_args

WILDCARDS = """\
/**:
  ros__parameters:
    everywhere: 1
/**:
  worker:
    ros__parameters:
      worker_any_ns: 2
/**/worker:
  ros__parameters:
    worker_any_ns_flat: 3
/*:
  worker:
    ros__parameters:
      worker_one_ns: 4
fleet:
  "*":
    ros__parameters:
      any_node_in_fleet: 5
/fleet/*:
  ros__parameters:
    any_node_in_fleet_flat: 6
fleet:
  worker:
    ros__parameters:
      fleet_worker: 7
"*":
  ros__parameters:
    any_root_node: 8
worker:
  ros__parameters:
    root_worker: 9
/elsewhere/worker:
  ros__parameters:
    never: 10
"""


def _store(tmp_path: Path, text: str) -> ParameterStore:
    path = tmp_path / "p.yaml"
    path.write_text(text)
    store = ParameterStore()
    store.read_file(path)
    return store


def test_wildcards_and_namespaces_match_as_in_rclpy(tmp_path) -> None:
    store = _store(tmp_path, WILDCARDS)
    # duplicate top-level keys are kept (rcl parses events): both "/**" and both "fleet" count
    assert store.for_node("worker", "/fleet") == {
        "everywhere": 1, "worker_any_ns": 2, "worker_any_ns_flat": 3, "worker_one_ns": 4,
        "any_node_in_fleet": 5, "any_node_in_fleet_flat": 6, "fleet_worker": 7}
    assert store.for_node("worker") == {
        "everywhere": 1, "worker_any_ns": 2, "worker_any_ns_flat": 3, "any_root_node": 8,
        "root_worker": 9}
    assert store.for_node("other", "/fleet/deep") == {"everywhere": 1}
    assert store.has_node_entry("worker", "/fleet") and not store.has_node_entry("x", "/a/b")


@pytest.mark.parametrize("entry, fqn, expected", [
    ("/**", "/a/b/c", True), ("/*", "/a", True), ("/*", "/a/b", False),
    ("identifier", "/identifier", True), ("identifier", "/arm1/identifier", False),
    ("/**/identifier", "/identifier", True), ("/**/identifier", "/arm1/x/identifier", True),
    ("/**/foo/*/bar/node2", "/a/b/c/foo/d/bar/node2", True),
    ("/**/foo/*/bar/node2", "/foo/d/e/bar/node2", False),
    ("arm1/identifier", "/arm1/identifier", True), ("/arm1/*", "/arm1/identifier", True),
])
def test_node_name_matching(entry, fqn, expected) -> None:
    assert node_name_matches(entry, fqn) is expected


def test_entries_apply_in_creation_order_not_file_position(tmp_path) -> None:
    """A later entry wins; a name already seen keeps its place (rcl's find_node)."""
    store = _store(tmp_path, "/**:\n  worker:\n    ros__parameters:\n      v: first\n      a: 1\n"
                             "/fleet:\n  worker:\n    ros__parameters:\n      v: second\n"
                             "/*:\n  worker:\n    ros__parameters:\n      v: last\n")
    assert store.for_node("worker", "/fleet") == {"v": "last", "a": 1}


def test_a_node_section_beats_a_plain_p_in_any_order(tmp_path) -> None:
    """`-p name:=value` is rcl's `/**` entry: the file's `/**` section was created first, so
    its node section (a later entry) wins even when -p comes after the file. `-p node:...`
    creates the entry `node` after the file's and wins, for the root-namespace node only."""
    path = tmp_path / "p.yaml"
    path.write_text("/**:\n  ros__parameters:\n    shared: 1.0\n"
                    "/**/identifier:\n  ros__parameters:\n    method: paper\n")
    for argv in (["--params-file", str(path), "-p", "method:=ml", "-p", "shared:=2.0"],
                 ["-p", "method:=ml", "-p", "shared:=2.0", "--params-file", str(path)]):
        got = parse_ros_args(["--ros-args", *argv]).parameters("identifier")
        assert got["method"] == "paper", argv
    # the plain -p does overwrite the file's /** value when it comes later (same entry)
    assert parse_ros_args(["--ros-args", "--params-file", str(path), "-p", "shared:=2.0"]
                          ).parameters("identifier")["shared"] == 2.0
    assert parse_ros_args(["--ros-args", "-p", "shared:=2.0", "--params-file", str(path)]
                          ).parameters("identifier")["shared"] == 1.0
    # a file without a /** section: the -p after it creates /** later, and wins
    bare = tmp_path / "bare.yaml"
    bare.write_text("identifier:\n  ros__parameters:\n    method: paper\n")
    assert parse_ros_args(["--ros-args", "--params-file", str(bare), "-p", "method:=ml"]
                          ).parameters("identifier")["method"] == "ml"
    assert parse_ros_args(["--ros-args", "-p", "method:=ml", "--params-file", str(bare)]
                          ).parameters("identifier")["method"] == "paper"
    prefixed = parse_ros_args(["--ros-args", "--params-file", str(path),
                               "-p", "identifier:method:=ml"])
    assert prefixed.parameters("identifier")["method"] == "ml"
    assert prefixed.parameters("identifier", "/arm1")["method"] == "paper"


@pytest.mark.parametrize("text, value", [
    ("1", 1), ("-7", -7), ("010", 8), ("0x1F", 31), ("08", 8.0), ("1.5", 1.5), ("1e-3", 1e-3),
    ("2.0e10", 2.0e10), (".5", 0.5), ("5.", 5.0), ("inf", math.inf), ("-.inf", -math.inf),
    ("true", True), ("Yes", True), ("y", True), ("off", False), ("N", False),
    ("9223372036854775808", 9.223372036854775808e18),
    ("~", "~"), ("null", "null"), ("1_000", "1_000"), ("1:20", "1:20"), ("1e999", "1e999"),
    ("abc", "abc"),
])
def test_scalars_are_typed_as_rcl_types_them(text, value) -> None:
    got = rcl_scalar(text)
    assert got == value and type(got) is type(value), (text, got)
    assert rcl_scalar(text, quoted=True) == text


def test_quoted_and_plain_values_in_a_file(tmp_path) -> None:
    store = _store(tmp_path, "n:\n  ros__parameters:\n    a: '1.0'\n    b: 1e-3\n    c: [1, 2]\n"
                             "    d: [1.0, 2.5]\n    e: \"\"\n    nested:\n      deep: yes\n")
    assert store.for_node("n") == {"a": "1.0", "b": 0.001, "c": [1, 2], "d": [1.0, 2.5],
                                   "e": "", "nested.deep": True}


@pytest.mark.parametrize("text, match", [
    ("n:\n  ros__parameters:\n    a: [1, 2.5]\n", "one type"),
    ("n:\n  ros__parameters:\n    a:\n", "no value"),
    ("n:\n  ros__parameters:\n    a: &x 1\n    b: *x\n", "aliases"),
    ("n:\n  ros__parameters:\n    a: [[1]]\n", "scalars only"),
    ("n: 3\n", "no 'ros__parameters' mapping"),
    ("ros__parameters:\n  a: 1\n", "no node name"),
    ("/a//b:\n  ros__parameters:\n    a: 1\n", "empty token"),
    ("1bad:\n  ros__parameters:\n    a: 1\n", "invalid node name"),
    ("- 1\n", "mapping of node names"),
    ("n: [1\n", "not valid YAML"),
])
def test_bad_files_name_the_problem(tmp_path, text, match) -> None:
    with pytest.raises(ConfigError, match=match) as err:
        _store(tmp_path, text)
    assert "p.yaml" in str(err.value)


def test_shipped_files_configure_both_nodes_in_any_namespace() -> None:
    for name in ("paper_full_states.yaml", "paper_strain_gauges.yaml"):
        path = find_msg_config(name)
        root = load_params_file(path, "identifier")
        assert load_params_file(path, "identifier", "/arm1") == root
        assert load_params_file(path, "simulator", "/arm1") == load_params_file(path, "simulator")
        assert root["sample_rate"] == 1000.0 and root["sensors.names"][0] == "theta"
        # no node-specific value in them: a plain -p of the method takes effect
        got = parse_ros_args(["--ros-args", "--params-file", str(path),
                              "-p", "identification.method:=ml"]).parameters("identifier", "/a")
        assert got["identification.method"] == "ml"


def test_installed_params_files_are_found_in_a_colcon_install_space(tmp_path) -> None:
    """colcon puts the module in <install>/payload_id/lib/pythonX.Y/site-packages and the data
    files in <install>/payload_id/share/payload_id/msg_configs."""
    prefix = tmp_path / "install" / "payload_id"
    module = prefix / "lib" / "python3.10" / "site-packages" / "payload_id" / "config.py"
    assert prefix / "share" / "payload_id" / "msg_configs" in _installed_msg_configs(str(module))
    with pytest.raises(ConfigError, match="not found"):
        find_msg_config("no_such_file.yaml")


def test_fully_qualified_name() -> None:
    assert fully_qualified_name("identifier") == "/identifier"
    assert fully_qualified_name("identifier", "/arm1/") == "/arm1/identifier"
