"""The argument types of the CLI: each turns one option's text into its value or a one-line
``argparse.ArgumentTypeError`` (docs/CLI.md); ``number`` and ``comma_list`` convert values already
parsed or recorded."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Sequence

from perception.constants import FEATURE_SETS, FEATURES
from perception.errors import ConfigError


def thresholds(text: str) -> list[float]:
    """``"0.3,0.9"`` -> ``[0.3, 0.9]``; every belief threshold in [0, 1)."""
    from perception.decision import check_threshold

    try:
        values = [float(v) for v in text.replace(" ", "").split(",") if v]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not values:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}")
    try:
        return [check_threshold(v) for v in values]
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def names(choices: Sequence[str], what: str = "name") -> Callable[[str], list[str]]:
    """An argument type for a comma-separated list of names, each one of ``choices`` (``what`` names them in errors)."""

    def parse(text: str) -> list[str]:
        given = [v for v in text.replace(" ", "").split(",") if v]
        bad = [n for n in given if n not in choices]
        if bad or not given:
            raise argparse.ArgumentTypeError(
                f"unknown {what}(s) {', '.join(bad) or 'none'}; choose from {', '.join(choices)}"
            )
        return given

    return parse


def feature_set(text: str) -> tuple[str, tuple[str, ...]]:
    """``NAME`` (a ``constants.FEATURE_SETS`` name) or ``a,b,c`` (feature names) -> ``(name, features)``;
    a custom list is named by its features joined with ``+``."""
    from perception.model import feature_set_name, parse_features

    try:
        features = parse_features(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    name = feature_set_name(features)
    return (
        text.strip() if text.strip() in _feature_sets() else name if name != "custom" else "+".join(features)
    ), features


def feature_sets(text: str) -> dict[str, tuple[str, ...]]:
    """``NAME,NAME,...`` (``constants.FEATURE_SETS`` names) with ``a+b+c`` for a set of your own ->
    ``{name: features}`` in the order given."""
    from perception.model import parse_features

    out: dict[str, tuple[str, ...]] = {}
    for item in (v for v in text.replace(" ", "").split(",") if v):
        if item == "auto":  # chosen inside each training fold (evaluation.selection)
            out[item] = FEATURES
            continue
        try:
            out[item] = parse_features(item if item in _feature_sets() else item.replace("+", ","))
        except ConfigError:
            raise argparse.ArgumentTypeError(
                f"unknown feature set {item!r}; choose sets from {', '.join(_feature_sets())} or join features "
                f"with '+' (e.g. pressure+duration+spread)"
            ) from None
    if not out:
        raise argparse.ArgumentTypeError(f"no feature set in {text!r}")
    return out


def _feature_sets() -> dict:
    return FEATURE_SETS


def seconds(text: str) -> float:
    """A duration in seconds, >= 0 (0 = never)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a number of seconds >= 0, got {text!r}")
    return value


def megabytes(text: str) -> int:
    """A size in MB (10^6 bytes), >= 0, as bytes."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a size in MB, got {text!r}") from None
    if not 0 <= value < 1e9:
        raise argparse.ArgumentTypeError(f"expected a size in MB >= 0, got {text!r}")
    return int(value * 1e6)


def number(value, name: str, kind=float):
    if value is None:
        return None
    try:
        return kind(value)
    except (TypeError, ValueError):
        what = "an integer" if kind is int else "a number"
        raise ConfigError(f"{name} must be {what}, not {value!r}") from None


def comma_list(value):
    return None if value is None else tuple(x.strip() for x in value.split(",") if x.strip())


def one_part(text: str) -> str:
    """``--parts`` of a command that reads or simulates one skin part: a single name."""
    given = [v for v in text.replace(" ", "").split(",") if v]
    if len(given) != 1:
        raise argparse.ArgumentTypeError(f"expected one skin part, got {text!r}")
    return given[0]


def at_least(low: int) -> Callable[[str], int]:
    """An argument type: an integer >= ``low`` (a count: trials, folds, contacts, candidates)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value

    parse.__name__ = f"integer >= {low}"
    return parse


def fraction(low_open: bool = True) -> Callable[[str], float]:
    """An argument type: a number in (0, 1] (``low_open``) or [0, 1]."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not ((0.0 < value) if low_open else (0.0 <= value)) or not value <= 1.0:
            raise argparse.ArgumentTypeError(f"must be in {'(' if low_open else '['}0, 1], got {text}")
        return value

    return parse


def non_negative(text: str) -> float:
    """An argument type: a number >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def bounded(low: float, high: float = math.inf, *, low_open: bool = False, high_open: bool = False):
    """An argument type: a finite number from ``low`` to ``high`` (``low_open`` / ``high_open``:
    the bound itself excluded), e.g. a pause >= 0 s, a time cap > 0 s, a rate in [0, 1]."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        above = value > low if low_open else value >= low
        below = value < high if high_open else value <= high
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
        if not (above and below):
            if high == math.inf:
                raise argparse.ArgumentTypeError(f"must be {'>' if low_open else '>='} {low:g}, got {text}")
            interval = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
            raise argparse.ArgumentTypeError(f"must be in {interval}, got {text}")
        return value

    parse.__name__ = "number"
    return parse


def formats(choices: Sequence[str]) -> Callable[[str], list[str]]:
    """An argument type for ``--format``: a comma-separated list of file formats, each one of
    ``choices`` (``markdown`` is ``md``), lower case."""

    def parse(text: str) -> list[str]:
        given = ["md" if v == "markdown" else v for v in text.replace(" ", "").lower().split(",") if v]
        bad = [v for v in given if v not in choices]
        if bad or not given:
            raise argparse.ArgumentTypeError(
                f"unknown format(s) {', '.join(bad) or 'none'}; choose from {', '.join(choices)}"
            )
        return given

    parse.__name__ = "format list"
    return parse
