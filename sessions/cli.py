"""The ``touch-emotion`` command line.

Each subcommand is a module in ``sessions/commands/`` that defines ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``. Modules import their heavy dependencies inside
``run`` so that ``--help`` and light commands start fast, and a command line that names a command
imports and builds only that command's module and options (the others' options can cost a few
hundred ms of imports: calibrate's defaults come from the evaluation package). Errors meant for the
user (``TouchEmotionError``, missing files) are printed as one line, never as a traceback.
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


def _command_modules(argv: list[str] | None = None):
    """Every command module, in name order; only the one ``argv`` names when it names one (its first
    word that is not an option: the top-level options take no value) and does not ask for the
    top-level help first. The module of command ``a-b`` is ``a_b.py`` or ``a_b_cmd.py`` (``import``
    is a keyword); its ``NAME`` must say so."""
    names = sorted(m.name for m in pkgutil.iter_modules(_commands.__path__) if not m.name.startswith("_"))
    word = None
    for arg in argv or ():
        if arg in ("-h", "--help"):
            break
        if not arg.startswith("-"):
            word = arg
            break
    if word is not None:
        stem = word.replace("-", "_")
        for name in (stem, f"{stem}_cmd"):
            if name in names:
                module = importlib.import_module(f"{_commands.__name__}.{name}")
                if module.NAME == word:
                    yield module
                    return
    for name in names:
        yield importlib.import_module(f"{_commands.__name__}.{name}")


class _OneLineParser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (plus where to find help)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        print(f"{self.prog}: error: {message} (see '{self.prog} --help')", file=sys.stderr)
        raise SystemExit(2)


class _VersionAction(argparse.Action):
    """``--version``: the installed version, looked up only when asked for."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings=option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from perception.version import package_version  # (numpy, through perception) for --version only

        print(f"{PROG} {package_version()}")
        parser.exit()


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser of every command, or only of the command ``argv`` names (``_command_modules``)."""
    parser = _OneLineParser(
        prog=PROG,
        description="Bayesian perception of touch on the iCub skin controlling robot emotion; "
        "every session recorded for Rerun/MCAP review.",
    )
    parser.add_argument("--version", action=_VersionAction, help="print the installed version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for module in _command_modules(argv):
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def error(message: str, code: int = 2) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return code


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(argv).parse_args(argv)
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
