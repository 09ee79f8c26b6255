"""Old spellings of options: hidden aliases that print one deprecation line and store into the
new option (docs/CLI.md lists them; CHANGELOG.md says when each goes)."""

from __future__ import annotations

import argparse
import sys


def warn_deprecated(old: str, new: str, why: str = "") -> None:
    """The one-line notice of an old spelling (docs/CLI.md lists them; CHANGELOG.md says when each goes)."""
    print(
        f"touch-emotion: warning: {old} is deprecated{f' ({why})' if why else ''} and will be removed in the "
        f"next release; use {new}",
        file=sys.stderr,
    )


class DeprecatedAlias(argparse.Action):
    """An old spelling of an option, hidden from ``--help``: prints ``warn_deprecated``'s notice and
    stores into the new option's ``dest``. ``convert``: the old value -> the new option's value (a
    flag: ``nargs=0`` and ``convert=lambda _: value``); ``extend``: add to the new option's list."""

    def __init__(self, option_strings, dest, new: str, why: str = "", convert=None, extend: bool = False, **kw):
        self.new, self.why, self.convert, self.extend = new, why, convert, extend
        super().__init__(option_strings, dest, help=argparse.SUPPRESS, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        warn_deprecated(option_string, self.new, self.why)
        if self.convert is not None:
            try:
                values = self.convert(values)
            except (TypeError, ValueError, argparse.ArgumentTypeError) as exc:
                parser.error(f"argument {option_string}: {exc}")
        if self.extend:
            values = [*(getattr(namespace, self.dest, None) or []), *values]
        setattr(namespace, self.dest, values)


def add_deprecated(parser, old: str, new: str, dest: str, **kw) -> None:
    """Register ``old`` as a deprecated spelling of ``new`` (``DeprecatedAlias``'s keywords in ``kw``)."""
    parser.add_argument(*old.split("/"), dest=dest, action=DeprecatedAlias, new=new, **kw)


def add_renamed(parser, new: str, old: str, dest: str, old_kw: dict | None = None, **kw) -> None:
    """Option ``new`` (``kw``: its ``add_argument`` keywords) and its deprecated spelling ``old``
    ("-o/--output" for several), exclusive: both given is refused in one line. ``old_kw``: the
    old spelling's ``DeprecatedAlias`` keywords (default: the new one's type, nargs and choices).
    Given a mutually exclusive group, both join it (nesting groups is deprecated in argparse; the
    two spellings exclude each other either way)."""
    x = parser if isinstance(parser, argparse._MutuallyExclusiveGroup) else parser.add_mutually_exclusive_group()
    x.add_argument(new, dest=dest, **kw)
    if old_kw is None:
        old_kw = {k: kw[k] for k in ("type", "nargs", "const", "choices") if k in kw}
    x.add_argument(*old.split("/"), dest=dest, action=DeprecatedAlias, new=old_kw.pop("new", new), **old_kw)
