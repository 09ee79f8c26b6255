"""``touch-emotion study {init,review,summary}``: a study's sessions as one thing (docs/STUDY.md)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sessions.analysis.reports.formats import EXPORT_FORMATS, SWEEP_FORMATS
from sessions.analysis.parallel import add_engine_arguments, engine_from_args
from sessions.session.study_participants import Participant, participant_label

from ._deprecation import add_renamed
from ._options import (
    add_format_argument,
    add_threshold_argument,
    add_trial_arguments,
    one_line_errors,
    report_formats,
)
from ._launch import build_protocol
from ._types import comma_list

NAME = "study"
HELP = (
    "a study of many participants: `study init DIR` writes the study folder (BIDS-style, protocol in "
    "study.json), `study review DIR` opens every recording in the viewer through a local Rerun catalog, "
    "`study summary DIR` pools accuracy per threshold and participant with a mixed-effects model, "
    "`study sweep DIR` replays every session under many configurations in parallel"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    one_line_errors(p)
    sub = p.add_subparsers(dest="study_command", metavar="{init,review,summary,sweep}")
    sub.required = True

    i = sub.add_parser("init", help="write a new study folder: dataset_description.json, participants.tsv, study.json")
    one_line_errors(i)
    i.add_argument("study_dir", metavar="DIR", help="the new study folder")
    i.add_argument("--name", default=None, help="the study's name (default: the folder name)")
    add_threshold_argument(i, "default 0.3 and 0.9", dest="threshold")
    add_trial_arguments(i)
    i.add_argument(
        "--touches", default=None, metavar="LIST", help="instructed touches (default hard,soft,caress,pinch)"
    )
    i.add_argument(
        "--order",
        default="counterbalanced",
        metavar="randomised|blocked|counterbalanced",
        help="trial order (default counterbalanced: each participant a row of the plan)",
    )
    i.add_argument(
        "--participants",
        default=None,
        metavar="LIST",
        help="planned participant pseudonyms, comma separated (counterbalancing indices 0, 1, ...)",
    )
    i.add_argument(
        "--groups",
        default=None,
        metavar="LIST",
        help="groups assigned to the planned participants in turn, comma separated (e.g. A,B)",
    )
    i.set_defaults(_study=_init)

    r = sub.add_parser(
        "review",
        help="serve the study's recordings as a local Rerun catalog on 127.0.0.1 and open "
        "the viewer on it (segment table: one row per session)",
    )
    one_line_errors(r)
    r.add_argument("study_dir", metavar="DIR", help="study folder (or a folder of session folders)")
    mode = r.add_mutually_exclusive_group()
    mode.add_argument("--web", action="store_true", help="serve the web viewer on 127.0.0.1 and print its URL")
    mode.add_argument("--screenshot", metavar="PNG", help="render the study view headless into this PNG and exit")
    add_renamed(
        r,
        "--catalog-port",
        "--port",
        "port",
        type=int,
        default=None,
        metavar="PORT",
        help="port of the Rerun catalog server (default: a free one)",
    )
    r.add_argument("--web-port", type=int, default=None, help="HTTP port of the web viewer (default: a free one)")
    r.add_argument("--size", default="1600x900", help="screenshot size WxH (default 1600x900)")
    r.set_defaults(_study=_review)

    s = sub.add_parser(
        "summary",
        help="pooled and per-participant accuracy per threshold (Wilson CIs), confusion, "
        "decision time and a mixed-effects model, from catalog queries checked "
        "against the journals",
    )
    one_line_errors(s)
    s.add_argument("study_dir", metavar="DIR", help="study folder (or a folder of session folders)")
    s.add_argument(
        "--out", default=None, metavar="DIR", help="output folder (default <study>/derivatives/touch-emotion/summary)"
    )
    add_format_argument(s, "summary", EXPORT_FORMATS)
    s.add_argument("--no-plots", action="store_true", help="no PNG plots in the Markdown / HTML reports")
    s.add_argument("--no-model", action="store_true", help="skip the mixed-effects model")
    s.add_argument("--json", action="store_true", help="print the summary's headline figures as JSON on stdout")
    add_engine_arguments(s)
    s.set_defaults(_study=_summary)

    w = sub.add_parser(
        "sweep",
        help="replay every session under the product of the given thresholds, models, "
        "adaptation modes and feature subsets, in parallel (--jobs N or --dask); one "
        "tidy table and a speed-accuracy report; resumable",
    )
    one_line_errors(w)
    w.add_argument("study_dir", metavar="DIR", help="study folder (or a folder of session folders)")
    w.add_argument(
        "--threshold",
        action="append",
        metavar="T",
        help="belief threshold, repeatable (default: each trial's recorded threshold)",
    )
    w.add_argument(
        "--model",
        action="append",
        metavar="FILE",
        help="touch model file, repeatable: one configuration each (default: each session's own)",
    )
    w.add_argument(
        "--adapt",
        action="append",
        metavar="LIST",
        help="adaptation modes, comma separated or repeated: off, supervised, confident (default: as recorded)",
    )
    w.add_argument(
        "--features",
        action="append",
        metavar="LIST",
        help="feature subset, repeatable: one configuration each (e.g. --features pressure "
        "--features pressure,duration; default: the model's)",
    )
    w.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="output folder (default <study>/derivatives/touch-emotion/sweep); the same sweep "
        "into the same folder resumes it",
    )
    add_format_argument(w, "sweep", SWEEP_FORMATS, note="sweep.json always")
    add_engine_arguments(w)
    w.add_argument("--json", action="store_true", help="print the sweep's headline figures as JSON on stdout")
    w.set_defaults(_study=_sweep)


def run(args) -> int:
    return int(args._study(args) or 0)


def _init(args) -> int:
    from sessions.session.study_init import init_study

    for k in ("seed", "participant_index"):
        setattr(args, k, None)  # set per session by the study
    protocol = build_protocol(args).to_dict()
    for k in ("seed", "participant_index"):
        protocol.pop(k)
    names = list(comma_list(args.participants) or ())
    groups = list(comma_list(args.groups) or ())
    people = [
        Participant(
            participant_label(f"sub-{n}" if not n.startswith("sub-") else n, "--participants"),
            groups[i % len(groups)] if groups else None,
            i,
        )
        for i, n in enumerate(names)
    ]
    root = Path(args.study_dir)
    init_study(root, args.name or root.resolve().name, protocol, people)
    print(
        f"study {args.name or root.resolve().name}: {root}/ (study.json, participants.tsv, dataset_description.json); "
        f"add sessions with: touch-emotion run --study {root} --participant P01"
    )
    return 0


def _review(args) -> int:
    from sessions.analysis.study import catalog_viewer

    return catalog_viewer.run_review(args)


def _summary(args) -> int:
    from sessions.analysis.study import summary

    return summary.run_summary(args, report_formats(args, EXPORT_FORMATS))


def _sweep(args) -> int:
    from sessions.analysis.study import sweep

    formats = report_formats(args, SWEEP_FORMATS)
    engine = engine_from_args(args)
    plan = sweep.plan_sweep(args.study_dir, args.threshold, args.model, args.adapt, args.features, args.out)
    m = sweep.run_sweep(plan, engine, formats)
    head = {
        "out": str(plan.out),
        "sessions": len(m["sessions"]),
        "configurations": len(m["configurations"]),
        "rows": m["rows"],
        "tasks_run": m["tasks"]["run"],
        "pairs_reused": m["tasks"]["pairs_reused"],
        "engine": m["engine"],
        "seconds": m["seconds"],
        "files": m["files"],
    }
    if args.json:
        print(json.dumps(head, indent=2))
    else:
        print(
            f"sweep of {head['sessions']} sessions x {head['configurations']} configurations "
            f"({m['engine']['backend']}): {head['tasks_run']} task(s) run, {head['pairs_reused']} result(s) reused, "
            f"{head['rows']} rows in {m['seconds']:.1f} s -> {plan.out}"
        )
    return 0
