"""Package-wide rules: the science core imports no ROS/DDS/bag code, the sources are Python 3.10
syntax, the ROS 2 and pip package metadata agree."""
from __future__ import annotations

import ast
import re
from pathlib import Path

from processes import ROOT, repository_files

SCIENCE = ("model", "simulation", "identification", "evaluation")
#: modules the science core must not import (transport, ROS, bags)
FORBIDDEN = ("rclpy", "cyclonedds", "rosbags", "mcap", "launch", "launch_ros",
             "payload_id.ros", "payload_id.nodes", "payload_id.bag")


def _imports(path: Path) -> list[tuple[int, str]]:
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module))
    return out


def test_science_core_imports_no_ros_dds_or_bag_code():
    found = []
    for pkg in SCIENCE:
        for path in sorted((ROOT / "payload_id" / pkg).rglob("*.py")):
            for line, name in _imports(path):
                if any(name == f or name.startswith(f + ".") for f in FORBIDDEN):
                    found.append(f"{path.relative_to(ROOT)}:{line} imports {name}")
    assert found == []


def test_sources_are_python_3_10_syntax():
    bad = []
    for path in repository_files(".py"):
        try:
            ast.parse(path.read_text(), str(path), feature_version=(3, 10))
        except SyntaxError as exc:
            bad.append(f"{path.relative_to(ROOT)}: {exc}")
    assert bad == []


def test_package_xml_and_setup_py_agree():
    xml = (ROOT / "package.xml").read_text()
    setup = (ROOT / "setup.py").read_text()
    version = re.search(r"<version>([^<]+)</version>", xml).group(1)
    assert f'version="{version}"' in setup
    assert "<build_type>ament_python</build_type>" in xml
    assert re.search(r"<name>payload_id</name>", xml)
    assert re.search(r"package_name = ['\"]payload_id['\"]", setup)
    for script in ("simulator", "identifier", "payload-id"):
        assert f'"{script} = ' in setup


def test_cli_optional_packages_are_in_the_extras_they_name(tmp_path):
    # payload_id.extras.OPTIONAL_PACKAGES tells a user which extra to install: it must agree with
    # the extras setup.py declares, which are payload_id.extras.EXTRAS (one place); checked on
    # the metadata setuptools writes from setup.py
    import subprocess
    import sys

    from payload_id.extras import EXTRAS, OPTIONAL_PACKAGES, install_hint

    done = subprocess.run([sys.executable, "setup.py", "-q", "egg_info", "--egg-base",
                           str(tmp_path)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    written: dict[str, list[str]] = {}
    section = None
    for line in (tmp_path / "payload_id.egg-info" / "requires.txt").read_text().splitlines():
        if line.startswith("["):
            section = line.strip("[]")
            written[section] = []
        elif line.strip() and section is not None:
            written[section].append(line.strip())
    assert written == {k: list(v) for k, v in EXTRAS.items()}
    declared = {k: {re.split(r"[<>=!~\[; ]", v, maxsplit=1)[0].lower() for v in vals}
                for k, vals in EXTRAS.items()}
    for package, extra in OPTIONAL_PACKAGES.items():
        assert package in declared.get(extra, set()), (package, extra, declared)
        # the hint a colcon user follows names the package itself
        assert package in install_hint(extra), (package, install_hint(extra))


def test_the_license_file_is_the_license_the_metadata_names():
    text = (ROOT / "LICENSE").read_text()
    assert "Apache License" in text and "Version 2.0, January 2004" in text
    assert 'license="Apache-2.0"' in (ROOT / "setup.py").read_text()
    assert "<license>Apache-2.0</license>" in (ROOT / "package.xml").read_text()
