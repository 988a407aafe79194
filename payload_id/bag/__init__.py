"""Record and read rosbag2 MCAP bags (metadata.yaml + .mcap), tolerant of crashed recordings.

:class:`BagWriter` writes with rosbags (``version=8`` for ROS 2 Humble, 9 for Jazzy) and small,
regularly flushed MCAP chunks; :func:`open_bag` reads complete, truncated or partly corrupt
bags (MCAP, or rosbag2's SQLite storage) in log-time order and reports what was lost. No ROS
or DDS import.
"""
from typing import Any

# The names below load their module (and with it mcap / rosbags, the ``bag`` extra) on first
# use, so ``payload_id.bag.commands`` registers ``payload-id record`` / ``replay`` in an
# installation without the extra, where running them says which extra to install.
_EXPORTS = {
    "BagMessage": "reader", "BagReader": "reader", "BagWarning": "reader",
    "ReadReport": "reader", "TopicInfo": "reader", "TypeMismatch": "reader",
    "open_bag": "reader",
    "DEFAULT_CHUNK_SIZE": "writer", "INFINITE_DURATION": "writer", "BagError": "writer",
    "BagWriter": "writer", "absolute_topic": "writer", "default_qos": "writer",
    "qos_profile": "writer",
}


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'payload_id.bag' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(f"payload_id.bag.{module}"), name)


__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "INFINITE_DURATION",
    "BagError",
    "BagMessage",
    "BagReader",
    "BagWarning",
    "BagWriter",
    "ReadReport",
    "TopicInfo",
    "TypeMismatch",
    "absolute_topic",
    "default_qos",
    "open_bag",
    "qos_profile",
]
