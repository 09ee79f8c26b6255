"""``touch-emotion replay``: what-if re-analysis of a recorded session."""
from __future__ import annotations

NAME = "replay"
HELP = ("What-if: run sensation + perception again over a session's recorded raw frames with the recorded "
        "trial boundaries and instructed touches, at other thresholds / with another model or features; "
        "results to a new folder in the export formats.")


def add_arguments(parser) -> None:
    parser.add_argument("session", metavar="SESSION_DIR", help="session folder")
    parser.add_argument("--threshold", action="append", metavar="T",
                        help="belief threshold, repeatable (default: each trial's recorded threshold)")
    parser.add_argument("--model", metavar="FILE", help="touch model file (default: the session's model)")
    parser.add_argument("--features", metavar="LIST",
                        help="feature subset of the model: pressure, duration or both (default: the model's)")
    parser.add_argument("--out", metavar="DIR", help="new results folder (default: <session>-replay-<UTC time>)")
    parser.add_argument("--format", action="append", metavar="LIST",
                        help="comma-separated subset of csv,json,md,html,parquet (default: all)")


def run(args) -> int:
    from perception.errors import ConfigError
    from sessions.analysis.export import parse_formats
    from sessions.analysis.replay import parse_features, replay_session

    thresholds = None
    if args.threshold:
        try:
            thresholds = [float(t) for t in args.threshold]
        except ValueError:
            raise ConfigError(f"--threshold must be numbers, got {args.threshold}") from None
    m = replay_session(args.session, thresholds, args.model, parse_features(args.features), args.out,
                       parse_formats(args.format))
    same = m["at_recorded_threshold"]
    print(f"replayed {m['trials']} trials of {m['session_id']} at {m['thresholds']} with "
          f"{m['model']['file']} ({', '.join(m['model']['features'])}): {m['contacts_segmented']} contacts from "
          f"{m['frames']} frames")
    if same["trials"]:
        print(f"at the recorded threshold: {same['same_outcome']} of {same['trials']} trials end as recorded")
    print(f"results: {m['out']}")
    return 0
