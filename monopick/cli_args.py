"""Argument types and error wording shared by the ``monopick`` commands (the CLI layer)."""

from __future__ import annotations

import argparse
import re


def positive_int(text: str) -> int:
    """argparse type: an int >= 1, refused by argparse with the flag's name otherwise."""
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def non_negative_int(text: str) -> int:
    """argparse type: an int >= 0."""
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def non_negative_float(text: str) -> float:
    """argparse type: a finite float >= 0."""
    value = float(text)
    if not 0.0 <= value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text}")
    return value


def unit_float(text: str) -> float:
    """argparse type: a float in [0, 1]."""
    value = float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be in [0, 1], got {text}")
    return value


def in_flag_words(message: str, parser: argparse.ArgumentParser) -> str:
    """``message`` with each ``EnvConfig.<field>`` that the command sets by a flag written as that flag
    (``EnvConfig.image_size`` -> ``--image-size``), so an error names what the user typed."""
    flags = {option for action in parser._actions for option in action.option_strings}

    def flag(match: re.Match[str]) -> str:
        name = "--" + match.group(1).replace("_", "-")
        return name if name in flags else match.group(0)

    return re.sub(r"EnvConfig\.(\w+)", flag, message)
