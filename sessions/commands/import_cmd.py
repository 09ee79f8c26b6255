"""``touch-emotion import``: check an import file, or convert a yarpdatadumper folder to one."""
from __future__ import annotations

import argparse
import sys

NAME = "import"
HELP = ("check a labelled touch recording (--check FILE; .npz/.csv import format or a yarpdatadumper "
        "folder), or convert a yarpdatadumper folder to the import format")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--check", metavar="FILE", help="validate an import file (or a dumper folder) and exit")
    parser.add_argument("dumper", nargs="?", help="yarpdatadumper folder to convert")
    parser.add_argument("-o", "--output", help="import file to write (.npz or .csv)")
    parser.add_argument("--part", help="skin part of the dumper folder (default: from its info.log)")
    parser.add_argument("--segments", metavar="CSV", help="labelled segments start,end,label[,trial] (s from the first frame)")
    parser.add_argument("--allow-unknown-labels", action="store_true",
                        help="accept segment labels other than the four touch classes")
    from ._args import add_sensation_arguments

    add_sensation_arguments(parser)


def _check(path: str, allow_unknown: bool, args=None) -> int:
    from pathlib import Path

    from sessions.sources import import_format

    if Path(path).is_dir():
        from sessions.sources.dumper import read_dumper

        rec = read_dumper(path)
        for issue in rec.issues:
            print(f"malformed: {issue}")
        print(f"{path}: yarpdatadumper folder, part {rec.part}, {len(rec)} frames of {rec.values.shape[1]} values, "
              f"{'envelope' if rec.has_envelope else 'no envelope (seq -1)'}, {len(rec.issues)} malformed lines")
        return 1 if rec.issues else 0
    problems = import_format.validate(path, allow_unknown_labels=allow_unknown)
    if len(problems) == 1 and "not a readable .npz file" in problems[0]:
        from perception.errors import BadInputError

        raise BadInputError(problems[0])  # nothing else can be said about it: one line
    if problems:
        for p in problems:
            print(p, file=sys.stderr)
        print(f"{path}: INVALID ({len(problems)} problems)", file=sys.stderr)
        return 1
    from sessions.commands._args import sensation_from_args

    params = sensation_from_args(args) if args is not None else None
    rec, warnings = import_format.check_recording(path, params, allow_unknown_labels=allow_unknown)
    where = rec.part or f"custom layout of {rec.n_taxels} taxels"
    print(f"{path}: valid, {len(rec.t)} frames of {rec.n_taxels} values ({where}), "
          f"{len(rec.segments)} labelled segments, {rec.rate_hz:.1f} Hz")
    for w in warnings:
        print(f"{path}: warning: {w}")
    return 0


def run(args: argparse.Namespace) -> int:
    from perception.errors import ConfigError

    if args.check:
        if args.dumper or args.output:
            raise ConfigError("--check takes one file and nothing else")
        return _check(args.check, args.allow_unknown_labels, args)
    if not args.dumper or not args.output:
        raise ConfigError("give --check FILE, or a dumper folder and -o OUTPUT.npz|.csv")
    from sessions.sources import import_format
    from sessions.sources.dumper import read_dumper

    dump = read_dumper(args.dumper, args.part)
    segments = import_format.read_segments_csv(args.segments) if args.segments else ()
    rec = import_format.from_dumper(dump, segments, allow_unknown_labels=args.allow_unknown_labels)
    out = args.output
    if out.lower().endswith(".npz"):
        import_format.save_npz(rec, out)
    elif out.lower().endswith(".csv"):
        import_format.save_csv(rec, out)
    else:
        raise ConfigError(f"output must end in .npz or .csv: {out}")
    print(f"wrote {out}: {len(rec.t)} frames of {rec.part}, {len(rec.segments)} segments, "
          f"{len(dump.issues)} malformed dumper lines skipped")
    return 0
