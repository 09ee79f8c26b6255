"""Which classes are evaluated: a native label -> touch type mapping, and the index table it gives."""

from __future__ import annotations

import numpy as np

from perception.constants import TOUCH_CLASSES
from perception.errors import ConfigError


def parse_mapping(
    text: str, native_classes, presets: dict[str, dict[str, str]] | None = None, targets=TOUCH_CLASSES
) -> dict[str, str]:
    """``"press:hard,pat:soft"`` (or a preset name) -> ``{native: target}``, validated."""
    presets = presets or {}
    if text in presets:
        mapping = dict(presets[text])
    else:
        mapping = {}
        for item in (s.strip() for s in text.split(",")):
            if not item:
                continue
            native, sep, target = (s.strip() for s in item.partition(":"))
            if not sep:
                raise ConfigError(
                    f"mapping item {item!r} must be native:target (e.g. press:hard)"
                    + (f", or a preset: {', '.join(presets)}" if presets else "")
                )
            if native in mapping:
                raise ConfigError(f"class {native!r} is mapped twice")
            mapping[native] = target
    bad_native = [n for n in mapping if n not in native_classes]
    if bad_native:
        raise ConfigError(f"unknown class(es) {', '.join(bad_native)} in mapping; known: {', '.join(native_classes)}")
    bad_target = sorted({t for t in mapping.values() if t not in targets})
    if bad_target:
        raise ConfigError(f"unknown touch type(s) {', '.join(bad_target)} in mapping; known: {', '.join(targets)}")
    if len(set(mapping.values())) < 2:
        raise ConfigError("a mapping needs at least two touch types")
    return mapping


def resolve_classes(native_classes, mapping: dict[str, str] | None):
    """The evaluated classes and the native -> evaluated index table.

    ``mapping`` None means all native classes. Returns ``(classes, table)`` with ``table`` shape
    ``(len(native_classes),)`` int, -1 for a native class left out. Mapped classes keep the order of
    ``constants.TOUCH_CLASSES``.
    """
    native_classes = tuple(native_classes)
    if mapping is None:
        return native_classes, np.arange(len(native_classes))
    classes = tuple(c for c in TOUCH_CLASSES if c in set(mapping.values()))
    table = np.array([classes.index(mapping[n]) if n in mapping else -1 for n in native_classes])
    return classes, table
