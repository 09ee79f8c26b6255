"""The ``touch-emotion`` command line.

Each subcommand is a module in ``sessions/commands/`` that defines ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``. Modules import their heavy dependencies inside
``run`` so that ``--help`` and light commands start fast. Errors meant for the user
(``TouchEmotionError``, missing files) are printed as one line, never as a traceback.
"""

from __future__ import annotations

import argparse
import errno
import os
import importlib
import pkgutil
import sys

from perception.errors import TouchEmotionError

from . import commands as _commands

PROG = "touch-emotion"


def _command_modules():
    for info in sorted(pkgutil.iter_modules(_commands.__path__), key=lambda m: m.name):
        if not info.name.startswith("_"):
            yield importlib.import_module(f"{_commands.__name__}.{info.name}")


class _OneLineParser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (plus where to find help)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        print(f"{self.prog}: error: {message} (see '{self.prog} --help')", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(
        prog=PROG,
        description="Bayesian perception of touch on the iCub skin controlling robot emotion; "
        "every session recorded for Rerun/MCAP review.",
    )
    from perception.version import package_version

    parser.add_argument(
        "--version",
        action="version",
        version=f"{PROG} {package_version()}",
        help="print the installed version and exit",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for module in _command_modules():
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def error(message: str, code: int = 2) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return code


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except TouchEmotionError as exc:
        code = error(str(exc))
        if getattr(exc, "exit_without_cleanup", False):
            # a recorder stopped by a write failure (disk full): everything that can be kept is on
            # disk and closed; the Rerun SDK's teardown would flush its dead file sink, which can
            # wait forever (rerun-sdk 0.41), so leave without it
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
        return code
    except FileNotFoundError as exc:
        return error(f"file not found: {exc.filename or exc}")
    except FileExistsError as exc:  # mkdir of an output folder where a file of that name exists
        return error(f"cannot create the folder {exc.filename}: a file of that name exists")
    except NotADirectoryError as exc:
        return error(f"cannot write {exc.filename}: a part of that path is a file, not a folder")
    except (IsADirectoryError, PermissionError) as exc:
        return error(f"{exc.strerror}: {exc.filename}")
    except OSError as exc:  # e.g. a full disk while writing outputs: one line, never a traceback
        reason = "disk full" if exc.errno == errno.ENOSPC else (exc.strerror or str(exc))
        return error(f"{reason}" + (f": {exc.filename}" if exc.filename else ""))
    except KeyboardInterrupt:
        return error("interrupted", 130)
    except BrokenPipeError:
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
