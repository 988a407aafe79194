"""Command-line value types shared by every ``payload-id`` subcommand (argparse ``type=``).

A value out of range stops argparse with ``error: argument --dt: 0 is not a number > 0`` and
exit status 2, before any work is done, instead of a traceback from deep inside a command.
"""
from __future__ import annotations

import argparse
import math


def _number(text: str, kind: type) -> float | int:
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def finite_float(text: str) -> float:
    """Any finite number (a time that may be negative to mean never)."""
    return float(_number(text, float))


def positive_float(text: str) -> float:
    """A finite number > 0 (a duration, a time step, a mass)."""
    value = _number(text, float)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text} is not a number > 0")
    return float(value)


def nonnegative_float(text: str) -> float:
    """A finite number >= 0 (a noise level as a fraction of RMS, a speed factor)."""
    value = _number(text, float)
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"{text} is not a number >= 0")
    return float(value)


def positive_int(text: str) -> int:
    """An integer >= 1 (a count of runs, seeds, repeats)."""
    value = _number(text, int)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text} is not an integer >= 1")
    return int(value)


def nonnegative_int(text: str) -> int:
    """An integer >= 0 (a random seed: numpy refuses negative ones)."""
    value = _number(text, int)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text} is not an integer >= 0")
    return int(value)


__all__ = ["finite_float", "nonnegative_float", "nonnegative_int", "positive_float",
           "positive_int"]
