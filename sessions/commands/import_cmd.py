"""``touch-emotion import``: check an import file, or convert a yarpdatadumper folder to one."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from perception.constants import COMP_FULL_SCALE
from perception.errors import BadInputError, ConfigError

from ._deprecation import add_renamed
from ._types import one_part
from ._sensation import add_sensation_arguments, sensation_for_recording

NAME = "import"
HELP = (
    "check a labelled touch recording (--check FILE; .npz/.csv import format or a yarpdatadumper "
    "folder), or convert a yarpdatadumper folder to the import format"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--check", metavar="FILE", help="validate an import file (or a dumper folder) and exit")
    parser.add_argument("dumper", nargs="?", help="yarpdatadumper folder to convert")
    add_renamed(
        parser,
        "--out",
        "-o/--output",
        "output",
        default=None,
        metavar="FILE",
        help="import file to write (.npz or .csv)",
    )
    add_renamed(
        parser,
        "--parts",
        "--part",
        "part",
        type=one_part,
        default=None,
        metavar="PART",
        help="skin part of the dumper folder (default: from its info.log)",
    )
    parser.add_argument(
        "--segments", metavar="CSV", help="labelled segments start,end,label[,trial] (s from the first frame)"
    )
    parser.add_argument(
        "--allow-unknown-labels", action="store_true", help="accept segment labels other than the four touch classes"
    )
    add_sensation_arguments(parser, auto=True)


def _check(path: str, allow_unknown: bool, args=None) -> int:
    from sessions.sources.formats import quality, reader

    if Path(path).is_dir():  # a yarpdatadumper folder (DumperLog says so when it is not one)
        return _check_dumper(path)
    rec, problems = reader.load_checked(path, allow_unknown_labels=allow_unknown)
    if len(problems) == 1 and "not a readable .npz file" in problems[0]:
        raise BadInputError(problems[0])  # nothing else can be said about it: one line
    if problems:
        for p in problems:
            print(p, file=sys.stderr)
        print(f"{path}: INVALID ({len(problems)} problems)", file=sys.stderr)
        return 1
    params = sensation_for_recording(args, path, "import --check") if args is not None else None
    if getattr(params, "needs_floor", False) and params.taxel_floor is None:
        # learnt on the file's idle frames (outside every labelled segment)
        from sessions.analysis.evaluation.idle import learn_floor
        from sessions.sources.recorded import read_recordings

        params = learn_floor(read_recordings([path]), params)
    rec, warnings = quality.check_recording(path, params, allow_unknown_labels=allow_unknown, recording=rec)
    where = rec.part or f"custom layout of {rec.n_taxels} taxels"
    print(
        f"{path}: valid, {len(rec.t)} frames of {rec.n_taxels} values ({where}), "
        f"{len(rec.segments)} labelled segments, {rec.rate_hz:.1f} Hz"
    )
    for w in warnings:
        print(f"{path}: warning: {w}")
    return 0


def _check_dumper(path: str) -> int:
    """A dumper folder, streamed chunk by chunk (memory does not grow with the log): every malformed
    line (up to MAX_ISSUES, then a count), frames, values per line, envelope, value range."""
    import numpy as np

    from sessions.sources.formats.dumper import DumperLog, MAX_ISSUES

    dump = DumperLog(path)
    frames, envelope, shown = 0, True, 0
    low, high = np.inf, -np.inf
    for chunk in dump.chunks():
        for issue in dump.issues[shown:]:
            print(f"malformed: {issue}")
        shown = len(dump.issues)
        frames += len(chunk)
        envelope = envelope and bool(np.all(chunk.seq >= 0))
        low, high = min(low, float(chunk.values.min())), max(high, float(chunk.values.max()))
    for issue in dump.issues[shown:]:
        print(f"malformed: {issue}")
    if dump.issue_count > MAX_ISSUES:
        print(f"malformed: ... and {dump.issue_count - MAX_ISSUES} more lines")
    print(
        f"{path}: yarpdatadumper folder, part {dump.part}, {frames} frames of {dump.n_values} values, "
        f"{'envelope' if envelope else 'no envelope (seq -1)'}, {dump.issue_count} malformed lines"
    )
    if low < 0 or high > COMP_FULL_SCALE:
        print(
            f"{path}: warning: values range {low:g}..{high:g}, outside 0..{COMP_FULL_SCALE:g}: not a *_comp skin port "
            "(train/evaluate --from refuse it)"
        )
    return 1 if dump.issue_count else 0


def run(args: argparse.Namespace) -> int:
    if args.check:
        if args.dumper or args.output:
            raise ConfigError("--check takes one file and nothing else")
        return _check(args.check, args.allow_unknown_labels, args)
    if not args.dumper or not args.output:
        raise ConfigError("give --check FILE, or a dumper folder and --out FILE (.npz or .csv)")
    from sessions.sources.formats import writers
    from sessions.sources.formats.dumper import read_dumper
    from sessions.sources.formats.dumper_conversion import from_dumper
    from sessions.sources.formats.segments import read_segments_csv

    dump = read_dumper(args.dumper, args.part)
    segments = read_segments_csv(args.segments) if args.segments else ()
    rec = from_dumper(dump, segments, allow_unknown_labels=args.allow_unknown_labels)
    out = args.output
    if out.lower().endswith(".npz"):
        writers.save_npz(rec, out)
    elif out.lower().endswith(".csv"):
        writers.save_csv(rec, out)
    else:
        raise ConfigError(f"output must end in .npz or .csv: {out}")
    print(
        f"wrote {out}: {len(rec.t)} frames of {rec.part}, {len(rec.segments)} segments, "
        f"{len(dump.issues)} malformed dumper lines skipped"
    )
    return 0
