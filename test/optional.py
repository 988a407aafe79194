"""Tests that need an optional extra skip, naming it, where it is not installed.

`colcon test` on a ROS 2 system installs only package.xml's dependencies (numpy, scipy, yaml,
pytest); the bag, DDS, plot and colcon tests then skip with this reason instead of stopping
the run at collection or failing on an import. CI (`.ci/run`) installs every extra, so nothing
skips there."""
from __future__ import annotations

import importlib.util

import pytest

from payload_id.extras import OPTIONAL_PACKAGES, install_hint

#: packages only the tests use -> the extra that installs them
TEST_PACKAGES = {"colcon_core": "test"}


def _packages(extra: str) -> list[str]:
    return [p for p, e in {**OPTIONAL_PACKAGES, **TEST_PACKAGES}.items() if e == extra]


def _missing(extra: str) -> list[str]:
    return [p for p in _packages(extra) if importlib.util.find_spec(p) is None]


def _reason(extra: str, missing: list[str]) -> str:
    return f"{', '.join(missing)} not installed: the '{extra}' extra ({install_hint(extra)})"


def require_extra(extra: str) -> None:
    """Skip the calling module unless every package of ``extra`` imports."""
    for package in _packages(extra):
        pytest.importorskip(package, reason=_reason(extra, [package]))


def needs_extra(*extras: str) -> pytest.MarkDecorator:
    """Mark a test that needs every package of ``extras`` (a skip naming what is missing)."""
    missing = {e: m for e in extras if (m := _missing(e))}
    return pytest.mark.skipif(bool(missing), reason="; ".join(_reason(e, m)
                                                              for e, m in missing.items()))
