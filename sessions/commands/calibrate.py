"""``touch-emotion calibrate``: search the sensation settings and the feature set on labelled recordings,
nested and grouped (``sessions.analysis.evaluation.calibration``; docs/CALIBRATION.md)."""

from __future__ import annotations

import sys
from pathlib import Path

from perception.errors import ConfigError
from sessions.analysis.parallel import add_engine_arguments

from ._labelled import estimate_lines, fit_labelled_model, label_mapping, print_check, run_search
from ._options import add_calibration_arguments, add_format_argument, add_label_mapping_argument, report_formats

NAME = "calibrate"
HELP = (
    "search the sensation settings and the feature set on labelled recordings (--from, as train/evaluate): "
    "candidates scored by how well their contacts match the labelled touches, then by the grouped "
    "(leave-one-participant-out) accuracy of the live protocol in order; nested, so the estimate is never "
    "chosen on the group it is tested on; writes a model file (--out) and a report (--report)"
)


def add_arguments(parser) -> None:
    parser.add_argument(
        "--from",
        dest="sources",
        nargs="+",
        action="extend",
        metavar="PATH",
        required=True,
        help="labelled recordings: session folders, import files (.npz/.csv), yarpdatadumper folders "
        "(with --segments), or the Epi folder (with --dataset epi-touch); all are pooled",
    )
    parser.add_argument("--dataset", choices=("epi-touch",), help="read the --from folder as this data set")
    parser.add_argument("--segments", metavar="CSV", help="labelled segments of a yarpdatadumper folder")
    add_label_mapping_argument(parser, "recorded label -> touch type, 'press:hard,...' (Epi presets: default, readme)")
    parser.add_argument(
        "--group-by",
        metavar="KEY",
        help="group of a recording (default: the session's pseudonym, an import file's metadata "
        "'participant', else the file)",
    )
    add_calibration_arguments(parser)
    parser.add_argument(
        "--out", required=True, help="model file to write (JSON): chosen settings, feature set, scores, provenance"
    )
    parser.add_argument(
        "--report",
        default="calibration-results",
        help="folder for calibration.json/.md/.html, candidates.csv, nested.csv and the plot "
        "(default ./calibration-results)",
    )
    parser.add_argument(
        "--no-nested",
        action="store_true",
        help="only the final search on all groups (the settings, no held-out estimate; faster)",
    )
    add_format_argument(parser, "--report folder")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plot")
    add_engine_arguments(parser)
    parser.add_argument(
        "--json",
        action="store_true",
        help="print the chosen settings and the nested estimate per threshold as JSON on stdout",
    )


def run(args) -> int:
    from sessions.analysis.evaluation.calibration import final_sensation
    from sessions.analysis.evaluation.calibration_scores import SELECTION_RULE
    from sessions.analysis.evaluation.calibration_report import write_calibration
    from sessions.analysis.evaluation.labelled_touches import build
    from sessions.sources.recorded import read_recordings
    from sessions.analysis.reports.writers import json_text, versioned

    log = sys.stderr if args.json else sys.stdout
    out = Path(args.out)
    if out.exists() and out.is_dir():
        raise ConfigError(f"--out {out} is a folder; give a model file name")
    if Path(args.report).exists() and not Path(args.report).is_dir():
        raise ConfigError(f"--report {args.report} is a file; give a folder for the report")
    streams = read_recordings(args.sources, dataset=args.dataset, segments=args.segments, group_by=args.group_by)
    native = tuple(dict.fromkeys(w[2] for s in streams for w in s.windows))
    mapping = label_mapping(args.mapping, native, args.dataset)
    result, cache = run_search(args, streams, mapping, log, nested=not args.no_nested)
    # the model file: the final search's settings, fitted state learnt on every group, trained on all
    sens = final_sensation(result, cache)
    every = range(len(cache.streams))
    data = build(cache.streams, sens, contacts=[cache.contacts(i, sens) for i in every])
    check = print_check(data, mapping, log)
    chosen = result.final.chosen
    model = fit_labelled_model(data, mapping, chosen.feature_set, 1e-3, check, covariance=chosen.covariance)
    model.provenance["calibration"] = {
        "feature_set": chosen.feature_set,
        "covariance": chosen.covariance,
        "candidate": chosen.number,
        "scores": {"match": chosen.match, "live": chosen.live},
        "nested": result.nested,
        "outer_folds": [
            {k: o[k] for k in ("held_out", "candidate", "feature_set", "covariance", "test_live")} for o in result.outer
        ],
        "selection": SELECTION_RULE,
        "settings": result.settings,
        "space": result.space.to_dict(),
        "report": str(args.report),
    }
    path = model.save(out)
    written = write_calibration(result, args.report, plots=not args.no_plots, formats=report_formats(args))
    n_search = len(result.searches) + 1
    print(
        f"calibrate: {len(result.candidates)} candidates in {n_search} search{'es' if n_search > 1 else ''} "
        f"({result.settings['outer']}), {result.info['segmentations']} segmentations, "
        f"{result.info['timing']['total_s']:.1f} s",
        file=log,
    )
    if result.nested:
        print("nested estimate (live protocol in order; no setting chosen on the group it is tested on):", file=log)
        for line in estimate_lines(result):
            print(line, file=log)
    print(
        f"chosen (final search on all groups): feature set {chosen.feature_set}"
        + (f", covariance {chosen.covariance}" if chosen.covariance else "")
        + f"; sensation: {sens.describe()}",
        file=log,
    )
    print(f"wrote {path} and {len(written)} files to {args.report}", file=log)
    if args.json:
        print(
            json_text(
                versioned(
                    {
                        "model": str(path),
                        "chosen": result.chosen_dict(),
                        "nested": result.nested,
                        "outer_folds": [
                            {k: o[k] for k in ("held_out", "feature_set", "covariance", "test_live")}
                            for o in result.outer
                        ],
                        "settings": result.settings,
                        "report": [str(p) for p in written],
                    }
                )
            )
        )
    return 0
