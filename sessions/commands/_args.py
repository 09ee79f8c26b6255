"""Argument types shared by several subcommands (pkgutil discovery skips this ``_`` module)."""
from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence


def thresholds(text: str) -> list[float]:
    """``"0.3,0.9"`` -> ``[0.3, 0.9]``; every belief threshold in [0, 1)."""
    try:
        values = [float(v) for v in text.replace(" ", "").split(",") if v]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not values or any(not 0.0 <= v < 1.0 for v in values):
        raise argparse.ArgumentTypeError(f"thresholds must be in [0, 1), got {text!r}")
    return values


def names(choices: Sequence[str], what: str = "name") -> Callable[[str], list[str]]:
    """An argument type for a comma-separated list of names, each one of ``choices`` (``what`` names them in errors)."""

    def parse(text: str) -> list[str]:
        given = [v for v in text.replace(" ", "").split(",") if v]
        bad = [n for n in given if n not in choices]
        if bad or not given:
            raise argparse.ArgumentTypeError(
                f"unknown {what}(s) {', '.join(bad) or 'none'}; choose from {', '.join(choices)}")
        return given

    return parse
