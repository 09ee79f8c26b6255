"""``touch-emotion replay``: what-if re-analysis of a recorded session."""

from __future__ import annotations

import json
from pathlib import Path

from sessions.analysis.reports.formats import EXPORT_FORMATS
from perception.errors import ConfigError

from ._options import add_format_argument, report_formats, add_adapt_arguments, add_threshold_argument
from ._sensation import add_sensation_arguments, sensation_for_recording, sensation_overrides
from ._types import number

NAME = "replay"
HELP = (
    "What-if: run sensation + perception again over a session's recorded raw frames with the recorded "
    "trial boundaries and instructed touches, at other thresholds / with another model or features; "
    "results to a new folder in the export formats. A collection session: how a model would have decided "
    "its collected touches (default thresholds 0.3 and 0.9)."
)


def add_arguments(parser) -> None:
    parser.add_argument("session", metavar="SESSION_DIR", help="session folder")
    add_threshold_argument(parser, "default: each trial's recorded threshold", dest="threshold")
    parser.add_argument("--model", metavar="FILE", help="touch model file (default: the session's model)")
    parser.add_argument(
        "--features",
        metavar="LIST",
        help="feature subset of the model: pressure, duration or both (default: the model's)",
    )
    parser.add_argument("--out", metavar="DIR", help="new results folder (default: <session>-replay-<UTC time>)")
    add_sensation_arguments(parser, auto=True)
    add_format_argument(parser, "replay", EXPORT_FORMATS)
    add_adapt_arguments(parser, default=None, default_text="as recorded (an adapted session adapts as it did)")


def format_whatif(rows: list[dict]) -> str:
    """The what-if accuracy per threshold beside the recorded one, as a text table."""

    def pct(x):
        return "-" if x is None else f"{100 * x:.1f} %"

    lines = [f"{'threshold':>9}  {'trials':>6}  {'recorded (at)':>20}  {'replayed [95 % CI]':>26}  {'change':>9}"]
    for r in rows:
        rec = f"{pct(r['recorded_accuracy'])} ({r['recorded_thresholds']})"
        ci = "" if r["ci_low"] is None else f" [{100 * r['ci_low']:.1f}-{100 * r['ci_high']:.1f}]"
        change = "-" if r["difference"] is None else f"{100 * r['difference']:+.1f} pp"
        lines.append(
            f"{r['threshold']:>9g}  {r['trials']:>6}  {rec:>20}  {pct(r['replayed_accuracy']) + ci:>26}  {change:>9}"
        )
    return "\n".join(lines)


def run(args) -> int:
    from sessions.analysis.replay import parse_features
    from sessions.analysis.replay_report import replay_session

    thresholds = None
    if args.threshold:
        try:
            thresholds = [float(t) for t in args.threshold]
        except ValueError:
            raise ConfigError(f"--threshold must be numbers, got {args.threshold}") from None
    sensation = None
    if args.sensation or sensation_overrides(args):
        from sessions.session.metadata import sensation_settings

        try:
            meta = json.loads((Path(args.session) / "session.json").read_text())
        except (OSError, ValueError):
            meta = {}
        sensation = sensation_for_recording(
            args, args.session, NAME, base=sensation_settings(meta if isinstance(meta, dict) else {})
        )
        if getattr(sensation, "needs_floor", False) and sensation.taxel_floor is None:
            # a new floor: learnt on the session's own idle frames (between its trials)
            from sessions.analysis.evaluation.idle import learn_floor
            from sessions.sources.recorded import read_recordings

            sensation = learn_floor(read_recordings([args.session]), sensation)
    adapt = {
        "mode": args.adapt,
        "min_confidence": number(args.adapt_confidence, "--adapt-confidence"),
        "strength": number(args.adapt_strength, "--adapt-strength"),
    }
    m = replay_session(
        args.session,
        thresholds,
        args.model,
        parse_features(args.features),
        args.out,
        report_formats(args, EXPORT_FORMATS),
        sensation=sensation,
        adapt=adapt,
    )
    same = m["at_recorded_threshold"]
    print(
        f"replayed {m['trials']} trials of {m['session_id']} at {m['thresholds']} with "
        f"{m['model']['file']} ({', '.join(m['model']['features'])}): {m['contacts_segmented']} contacts from "
        f"{m['frames']} frames"
    )
    if m["kind"] == "collect":
        print(
            "a collection session decided nothing: each collected touch replayed as a trial (what-if only, "
            "no recorded accuracy)"
        )
    if same["trials"]:
        print(f"at the recorded threshold: {same['same_outcome']} of {same['trials']} trials end as recorded")
    print(format_whatif(m["accuracy"]))
    if m.get("agreement"):  # a labelled free session
        g = m["agreement"]
        pct = lambda v: "-" if v is None else f"{100 * v:.1f} %"  # noqa: E731
        kap = lambda v: "-" if v is None else f"{v:.3f}"  # noqa: E731
        rec = g["recorded"]
        print(
            f"agreement with the labels ({g['labels'].get('file') or g['labels'].get('kind')}): recorded "
            f"{pct(rec['accuracy'])}, kappa {kap(rec['kappa'])}, {rec['misses']} missed, {rec['false_alarms']} false alarms"
        )
        for th, a in g["replayed"].items():
            print(
                f"  replayed at {th}: {pct(a['accuracy'])}, kappa {kap(a['kappa'])}, {a['misses']} missed, "
                f"{a['false_alarms']} false alarms"
            )
    if m.get("adaptation"):
        a = m["adaptation"]
        strength = "infinite" if a["kappa0"] is None else f"{a['kappa0']:g}"
        print(
            f"adapted ({a['mode']}, prior strength {strength} pseudo-contacts): "
            f"model version {a['final_model_version']} after the last trial"
        )
    print(f"results: {m['out']}")
    return 0
