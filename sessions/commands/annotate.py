"""``touch-emotion annotate SESSION --from FILE``: touch labels coded after the session (ELAN, BORIS,
a start,end,label CSV) stored beside it as ``annotations/<name>.json`` with their provenance; the
recorded files are never touched. An annotated session is a labelled recording for ``train /
evaluate / calibrate --from`` (its windows are the annotations). docs/ANNOTATE.md.
"""

from __future__ import annotations

import datetime as dt
import json
from collections import Counter
from pathlib import Path

from perception.constants import TOUCH_CLASSES
from perception.errors import BadInputError, ConfigError
from recorder.folder import file_sha256, writer_alive

from ._labelled import label_mapping
from ._options import add_label_mapping_argument

NAME = "annotate"
HELP = (
    "add touch labels coded after a session (ELAN .eaf, BORIS tabular export, start,end,label CSV) beside "
    "its recording, with their provenance; an annotated session trains and evaluates as a labelled recording"
)


def add_arguments(parser) -> None:
    parser.add_argument("session", metavar="SESSION", help="the recorded session folder (or its .mcap)")
    parser.add_argument(
        "--from",
        dest="source",
        required=True,
        metavar="FILE",
        help="the annotation file: an ELAN .eaf, a BORIS tabular export (.tsv/.csv), a start,end,label CSV",
    )
    parser.add_argument(
        "--format", choices=("elan", "boris", "csv"), help="the file's format (default: from its name and header)"
    )
    parser.add_argument(
        "--tier", metavar="NAME", help="the ELAN tier (or BORIS subject) holding the touches (default: the only one)"
    )
    parser.add_argument(
        "--offset",
        type=float,
        default=0.0,
        metavar="S",
        help="seconds added to the file's times to put them on the session clock (default 0: "
        "the video starts with the recording)",
    )
    add_label_mapping_argument(
        parser,
        "coded label -> touch type, 'press:hard,pat:soft,...' (default: the labels "
        "are touch types); a label not mapped is refused",
    )
    parser.add_argument(
        "--name", metavar="NAME", help="the annotation set's name, annotations/NAME.json (default: the file's stem)"
    )
    parser.add_argument("--replace", action="store_true", help="replace an existing annotation set of that name")
    parser.add_argument("--json", action="store_true", help="print the stored set's summary as JSON on stdout")


def _mapping(args, labels: list[str]) -> dict[str, str]:
    """Coded label -> touch type (``--label-mapping`` as train/evaluate read it); every label covered."""
    if args.mapping is None:
        unknown = [c for c in labels if c not in TOUCH_CLASSES]
        if unknown:
            raise ConfigError(
                f"{args.source}: labels {', '.join(unknown)} are not touch types "
                f"({', '.join(TOUCH_CLASSES)}); give --label-mapping label:touch,..."
            )
    mapping = label_mapping(args.mapping, labels, None)
    missing = [c for c in labels if c not in mapping]
    if missing:
        raise ConfigError(f"{args.source}: labels {', '.join(missing)} are not in --label-mapping")
    return mapping


def run(args) -> int:
    from perception.version import package_version
    from recorder import SessionReader
    from sessions.sources.formats.annotations import (
        annotation_name,
        annotations_path,
        check_annotations,
        read_annotations,
        write_annotation_set,
    )
    from sessions.sources.kinds import SESSION, recording_kind, session_folder
    from sessions.sources.recorded import session_span

    if recording_kind(args.session) != SESSION:
        raise BadInputError(f"{args.session}: not a recorded session folder (no session.json)")
    folder = session_folder(args.session)
    if writer_alive(folder):  # its recording still grows: the span checked against would not be its own
        raise ConfigError(f"{folder} is being recorded: annotate it when the session has ended")
    source = Path(args.source)
    name = annotation_name(args.name or source.stem)
    if annotations_path(folder, name).exists() and not args.replace:  # refused before any reading
        raise ConfigError(f"{annotations_path(folder, name)} exists: give --replace to replace it, or --name another")
    segments, fmt, tier = read_annotations(source, args.format, args.tier)
    labels = list(dict.fromkeys(s.label for s in segments))
    mapping = _mapping(args, labels)
    reader = SessionReader(folder)
    span = session_span(reader)
    checked = check_annotations(segments, span, source, args.offset)
    stored = [
        {"start": s.start, "end": s.end, "label": mapping[s.label], "source_label": s.label, "source_index": s.trial}
        for s in checked
    ]
    provenance = {
        "file": source.name,
        "sha256": file_sha256(source),
        "format": fmt,
        "tier": tier,
        "offset_s": args.offset,
        "label_mapping": mapping if args.mapping is not None else None,
        "recording_span_s": list(span),
        "session_id": reader.session_id,
        "annotated_at": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "touch_emotion_version": package_version(),
    }
    path = write_annotation_set(folder, name, stored, provenance, replace=args.replace)
    counts = dict(Counter(a["label"] for a in stored))
    if args.json:
        print(json.dumps({"annotations": str(path), "count": len(stored), "counts": counts, **provenance}, indent=1))
    else:
        where = f"{fmt}" + (f" tier {tier}" if tier else "") + f", offset {args.offset:g} s"
        print(
            f"wrote {path}: {len(stored)} annotations ({', '.join(f'{k} {v}' for k, v in counts.items())}) "
            f"from {source.name} ({where})"
        )
    return 0
