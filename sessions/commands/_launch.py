"""A new session assembled from the command-line options (``run``, ``collect``, ``resume``, ``study init``):
its protocol, pseudonym, source plan, marker stream and face, then the session itself."""

from __future__ import annotations

import sys
from pathlib import Path
from dataclasses import replace

from perception.errors import ConfigError
from recorder.viewer import has_display

from ._options import protocol_options
from ._types import comma_list, number
from ._sensation import sensation_for_recording


def adaptation_from_args(args, model):
    """The session's adaptation hook from the options (None for --adapt off)."""
    from sessions.session.adaptation import SessionAdaptation

    return SessionAdaptation.from_options(
        model,
        args.adapt,
        number(args.adapt_confidence, "--adapt-confidence"),
        number(args.adapt_strength, "--adapt-strength"),
    )


def build_protocol(args, base: dict | None = None):
    """The protocol from the options, over ``base`` (a recorded protocol) or the paper's default."""
    from sessions.session.protocol import Protocol

    kw = dict(base or {})
    if getattr(args, "free", False):
        return free_protocol(args, kw)
    if (
        getattr(args, "duration", None) is not None
        or getattr(args, "session_contacts", None) is not None
        or getattr(args, "keep_posterior", False)
    ):
        raise ConfigError("--duration, --session-contacts and --keep-posterior need --free")
    if args.threshold:
        kw["thresholds"] = tuple(number(t, "--threshold") for t in args.threshold)
    kw.update(
        protocol_options(
            args,
            (
                ("trials_per_touch", "trials_per_touch", int),
                ("pause", "inter_trial_pause_s", float),
                ("max_contacts", "max_contacts", int),
                ("max_trial_s", "max_trial_s", float),
            ),
        )
    )
    return Protocol.from_dict(kw) if base else Protocol(**kw)


#: A free session's belief threshold without --threshold: the paper's higher one (fewer wrong faces).
FREE_DEFAULT_THRESHOLD = 0.9


def free_protocol(args, base: dict):
    """The free-interaction protocol from the options (``run --free``)."""
    from sessions.session.protocol import Protocol

    if args.threshold and len(args.threshold) != 1:
        raise ConfigError("--free decides at one belief threshold: give --threshold once")
    if getattr(args, "trials_per_touch", None) is not None or args.touches is not None or args.order is not None:
        raise ConfigError("--free instructs nothing: --trials-per-touch, --touches and --order do not apply")
    if getattr(args, "adapt", "off") not in (None, "off"):
        raise ConfigError("--adapt is not supported in a free session (nothing instructed to learn from)")
    threshold = number(args.threshold[0], "--threshold") if args.threshold else FREE_DEFAULT_THRESHOLD
    kw = {k: v for k, v in base.items() if k not in ("name", "thresholds")}
    kw.update(
        protocol_options(
            args,
            (
                ("pause", "inter_trial_pause_s", float),
                ("max_contacts", "max_contacts", int),
                ("max_trial_s", "max_trial_s", float),
                ("duration", "duration_s", float),
                ("session_contacts", "session_contacts", int),
            ),
        )
    )
    kw["keep_posterior"] = bool(getattr(args, "keep_posterior", False))
    return Protocol.free(threshold, **kw)


def open_face_sink(port: str | None, yarp_server: str | None):
    """The robot's face over YARP (``sessions.session.face_sink.FaceSink``), or None without ``--face-port``."""
    if not port:
        return None
    from sessions.session.face_sink import FaceSink

    return FaceSink(port=port, yarp_server=yarp_server, attempts=2, retry_delay=0.2)


#: source kind -> the pseudonym a session is filed under without --participant
DEFAULT_PSEUDONYMS = {"simulated": "sim01", "recorded": "rec01", "lsl": "live01", "yarp": "live01"}


def default_pseudonym(args) -> str:
    """``--participant``, else one that says where the data came from (a simulated participant is
    not a person; a live stream is: say so, since its folder is named after the pseudonym)."""
    if args.participant is not None:
        return args.participant
    if getattr(args, "study", None):
        raise ConfigError("a study session needs --participant PSEUDONYM (its sub-<pseudonym> folder)")
    kind = str(args.source).split(":", 1)[0]
    name = DEFAULT_PSEUDONYMS.get(kind, "sim01")
    if kind in ("lsl", "yarp"):
        print(f"touch-emotion: warning: no --participant given: the session is filed as {name!r}", file=sys.stderr)
    return name


def recorded_plan(args, source, src_cfg, protocol):
    """``(trials, labelled, scored)``: a labelled recording gives one trial per labelled trial or
    segment (instructed = its label, within its window); an unlabelled one runs the protocol's
    trials unscored (no instruction); any other source the protocol's plan."""
    from sessions.session.protocol import TrialSpec

    if src_cfg.get("kind") != "recorded":
        return protocol.trials(), None, True
    override = tuple(number(t, "--threshold") for t in args.threshold) if getattr(args, "threshold", None) else None
    find = getattr(source, "labelled_trials", None)
    labelled = find(override, protocol.thresholds) if find is not None else []
    if labelled:
        return [TrialSpec(lt.trial, lt.threshold, lt.instructed) for lt in labelled], labelled, True
    return [TrialSpec(s.trial, s.threshold, None) for s in protocol.trials()], None, False


def trials_per_window(args, source, protocol) -> str:
    """How many trials a labelled window gives (``run --trials-per-window``; session.json
    ``trials_per_window``). Default: the live protocol, ``until-window-ends``, for an import file:
    its windows hold a participant's touches of one class in a row (the grid files: a recording
    each), and one trial per window scores one decision per recording; for a session folder as it
    was made: a run's or a collection's trials were one instructed touch each (ended at the live
    decision, or the collected touch), so they stay one for one, as ``replay`` decides them; a run
    made ``until-window-ends`` gives its windows again. A collection decides nothing: one a window."""
    from sessions.sources.base import ONE_PER_WINDOW, UNTIL_WINDOW_ENDS

    if not protocol.decides:
        return ONE_PER_WINDOW
    given = getattr(args, "trials_per_window", None)
    if given:
        return str(given)
    meta = getattr(source, "recorded_metadata", None)
    if meta is None:
        return UNTIL_WINDOW_ENDS
    return UNTIL_WINDOW_ENDS if meta.get("trials_per_window") == UNTIL_WINDOW_ENDS else ONE_PER_WINDOW


def threshold_assignment(labelled, args, source, until: bool = False) -> dict:
    """What session.json says about the thresholds of a labelled recording's trials: as recorded
    (a run folder replayed at its own thresholds), or balanced within classes, with the counts:
    ``trials_per_class``, or ``windows_per_class`` when the windows are repeated until they end
    (each window's trials all at its threshold; their number is the journal's)."""
    from sessions.sources.base import BALANCED_WITHIN_CLASSES

    counts: dict[str, dict[str, int]] = {}
    for lt in labelled:
        row = counts.setdefault(str(lt.instructed), {})
        row[f"{lt.threshold:g}"] = row.get(f"{lt.threshold:g}", 0) + 1
    recorded = (
        not getattr(args, "threshold", None)
        and getattr(source, "recorded_trials", None) is not None
        and not getattr(source, "collection", False)
    )
    key = "windows_per_class" if until else "trials_per_class"
    return {"rule": "as recorded" if recorded else BALANCED_WITHIN_CLASSES, key: counts}


def warn_shared_participant_seed(study: str, label: str, seed: int) -> None:
    """One line on stderr when another participant of the study was simulated with the same
    participant seed (they are the same simulated person: no between-participant spread)."""
    from sessions.session.study_folder import load_study

    for entry in load_study(study).sessions:
        seeds = entry.metadata.get("seeds") or {}
        if entry.participant != label and seeds.get("participant") == seed:
            print(
                f"touch-emotion: warning: participant seed {seed} is also that of {entry.participant} "
                f"({entry.path.name} of sub-{entry.participant}): the two simulated participants are the same "
                "person; give another --participant-seed",
                file=sys.stderr,
            )
            return


def warn_rate(model, source) -> None:
    """One line on stderr when the source's frame rate differs from the rate the model was trained at."""
    trained = getattr(getattr(model, "sensation", None), "rate_hz", None)
    rate = getattr(source, "rate_hz", None)
    if trained and rate and abs(float(rate) - float(trained)) > 0.02 * float(trained):
        print(
            f"touch-emotion: warning: the source runs at {float(rate):.3g} Hz but the model was trained on "
            f"{float(trained):.3g} Hz data; contact durations count frames at the source's rate",
            file=sys.stderr,
        )


def open_markers(args, session_id: str, pseudonym: str, source_kind: str | None):
    """The session's LSL marker stream for ``--lsl-markers`` (None without), before the source opens
    (an ``lsl`` source runs on the LSL clock: its markers carry the events' own times)."""
    if not getattr(args, "lsl_markers", None):
        return None
    from sessions.session.assembly import open_marker_outlet

    return open_marker_outlet(
        args.lsl_markers,
        session_id=session_id,
        participant=pseudonym,
        wait_s=number(args.lsl_markers_wait, "--lsl-markers-wait"),
        event_clock=source_kind == "lsl",
    )


def launch(args, protocol, *, touches_per_instruction: int = 0) -> int:
    """Start a new session of ``protocol`` from the options (run and collect), print its outcome.

    Refused before the session began (a bad option, the source, a start check such as a Foxglove
    port in use): no empty session folder, no claimed ``ses-NN`` and no new enrolment stay behind."""
    claimed: dict = {}
    try:
        return _launch(args, protocol, touches_per_instruction, claimed)
    except BaseException:
        if claimed.get("placement") is not None:
            from sessions.session.study_sessions import release_placement

            release_placement(claimed["placement"])
        elif claimed.get("session_dir") is not None:
            from recorder.folder import discard_unstarted

            discard_unstarted(claimed["session_dir"])
        raise


def _launch(args, protocol, touches_per_instruction: int, claimed: dict) -> int:
    from sessions.session.protocol import check_pseudonym
    from sessions.session import assembly, ids as session_ids, metadata as session_metadata
    from sessions.session.outcome import print_outcome
    from sessions.sources.config import open_source, source_config

    pseudonym = check_pseudonym(default_pseudonym(args), force=args.force_pseudonym)
    from recorder.lsl_markers import configure_liblsl

    # before any LSL stream of the session opens (liblsl reads its configuration once)
    uses_lsl = bool(getattr(args, "lsl_markers", None)) or str(args.source).startswith("lsl:")
    configure_liblsl(quiet=uses_lsl and (args.quiet or args.json))
    placement = None
    if getattr(
        args, "study", None
    ):  # the study fixes the protocol and the counterbalancing index, and where the folder goes
        from sessions.session.study_sessions import placement_for_run

        placement = claimed["placement"] = placement_for_run(args.study, pseudonym, args.group, args.participant_index)
        if protocol.decides:
            protocol = build_protocol(args, base=placement.protocol)
        else:  # a collection keeps its own plan; the study gives the participant's counterbalancing row
            protocol = replace(protocol, participant_index=placement.participant.counterbalance_index)
    elif getattr(args, "group", None) is not None:
        raise ConfigError("--group needs --study")
    protocol = protocol.resolved()  # a drawn seed is recorded like a given one
    wrong_rate = number(args.wrong_rate, "--wrong-rate")
    model, model_info = assembly.load_model(getattr(args, "model", None))
    adaptation = adaptation_from_args(args, model) if hasattr(args, "adapt") else None
    participant_seed = number(args.participant_seed, "--participant-seed", int)
    if participant_seed is None:
        participant_seed = session_ids.derive_participant_seed(
            protocol.seed, participant=placement.participant.label if placement is not None else None
        )
    if placement is not None and str(args.source).split(":", 1)[0] == "simulated":
        warn_shared_participant_seed(args.study, placement.participant.label, participant_seed)
    src_cfg = source_config(
        args.source,
        participant_seed=participant_seed,
        realtime=args.pace == "realtime",
        wrong_rate=wrong_rate,
        parts=comma_list(args.parts),
        yarp_server=args.yarp_server,
        simulated_participants=args.simulated_participants,
        touches_per_instruction=touches_per_instruction,
        layout=getattr(args, "layout", None),
        free=protocol.is_free,
        ambiguous_rate=number(getattr(args, "ambiguous_rate", None), "--ambiguous-rate") or 0.0,
    )
    if src_cfg.get("kind") == "yarp" and src_cfg.get("arrays"):
        # a YARP port announces no frame rate; contact length limits are counted in frames of it
        if getattr(args, "rate", None):
            src_cfg["nominal_rate_hz"] = float(args.rate)  # kept by resume (the recorded "rate_hz" is not)
        else:
            print(
                f"touch-emotion: warning: YARP does not announce the frame rate of {', '.join(src_cfg['arrays'])}; "
                "assuming 50 Hz (give --rate HZ)",
                file=sys.stderr,
            )
    # before the session folder exists: a refused --sensation auto leaves nothing behind
    sensation_params = sensation_for_recording(
        args,
        src_cfg["path"] if src_cfg.get("kind") == "recorded" else None,
        "run" if protocol.decides else "collect",
        base=getattr(model, "sensation", None),
    )
    viewer = args.viewer
    if viewer == "spawn" and not has_display():
        print("touch-emotion: no display, running headless (the session is recorded as usual)", file=sys.stderr)
        viewer = None
    if placement is None:
        out = Path(args.out).resolve()
        out.mkdir(parents=True, exist_ok=True)
        session_id, session_dir = session_ids.new_session_dir(out, pseudonym)
        claimed["session_dir"] = session_dir
    else:  # ses-NN was claimed under the study lock: the id carries it (unique in the study)
        session_id = session_ids.new_session_id(pseudonym, f"-ses{placement.session}")
        session_dir = placement.session_dir
    markers = open_markers(args, session_id, pseudonym, src_cfg.get("kind"))
    source = open_source(src_cfg)
    if (
        getattr(source, "recorded_protocol", None) and protocol.decides
    ):  # a replay: the recorded plan, unless overridden
        protocol = build_protocol(args, base=source.recorded_protocol).resolved()
    seed = protocol.seed
    warn_rate(model, source)
    for text in getattr(source, "reconciliation_warnings", ()):  # a replayed session's records disagree
        print(f"touch-emotion: warning: {src_cfg.get('path')}: {text}", file=sys.stderr)
    try:
        metadata = session_metadata.new_metadata(
            pseudonym=pseudonym, protocol=protocol, seed=seed, source_cfg=src_cfg, source=source, model_info=model_info
        )
        if placement is not None:
            # the study by name: recordings keep no paths of this machine (docs/RELIABILITY.md)
            metadata["study"] = {**placement.study, "root": Path(str(placement.study.get("root", ""))).name}
        from sessions.session.terminal import TerminalUI

        ui = TerminalUI(quiet=args.quiet or args.json, title=f"{session_id}  participant {pseudonym}")
        face_port = getattr(args, "face_port", None)
        face_sink = open_face_sink(face_port, args.yarp_server)
        if face_sink is not None:
            metadata["face_sink"] = {"port": face_port, "yarp_server": args.yarp_server}
        if adaptation is not None:
            metadata["adaptation"] = adaptation.metadata()
        if protocol.is_free:  # nothing planned, whatever the source: decisions as the touches come
            remaining, labelled, scored = [], None, True
        else:
            remaining, labelled, scored = recorded_plan(args, source, src_cfg, protocol)
        if not protocol.decides and not labelled:
            # a collection instructs its own plan, unless a labelled recording says what each touch was
            remaining, scored = protocol.trials(), True
        until = False
        if labelled:
            from sessions.sources.base import UNTIL_WINDOW_ENDS

            per_window = trials_per_window(args, source, protocol)
            until = per_window == UNTIL_WINDOW_ENDS
            # repeated until each window ends: as many trials as decisions, known at the end (the journal)
            metadata["n_trials"] = None if until else len(labelled)
            metadata["labelled_trials"] = True
            metadata["trials_per_window"] = per_window
            metadata["threshold_assignment"] = threshold_assignment(labelled, args, source, until)
            # each trial's whole labelled window: a replay at another threshold goes on past the live
            # decision; until-window-ends: the windows, each trial's the last one begun by its start
            metadata["labelled_windows"] = [[int(lt.trial), float(lt.t_start), float(lt.t_end)] for lt in labelled]
        elif getattr(args, "trials_per_window", None) and protocol.decides:
            print(
                "touch-emotion: warning: --trials-per-window applies to a labelled recording only; "
                f"{src_cfg.get('path') or args.source} gives no labelled window",
                file=sys.stderr,
            )
        outcome = assembly.execute(
            session_dir=session_dir,
            session_id=session_id,
            metadata=metadata,
            protocol=protocol,
            remaining=remaining,
            n_done=0,
            model=model,
            model_info=model_info,
            source=source,
            resumed=False,
            segment=0,
            ui=ui,
            viewer=viewer,
            mapping=getattr(args, "mapping", None),
            face_sink=face_sink,
            sensation_params=sensation_params,
            labelled=labelled,
            scored=scored,
            adaptation=adaptation,
            foxglove=getattr(args, "foxglove", None),
            stream_timeout_s=getattr(args, "stream_timeout", None),
            min_free_bytes=getattr(args, "min_free", None),
            markers=markers,
            until_window_ends=until,
        )
    except BaseException:
        source.close()
        raise
    return print_outcome(outcome, as_json=args.json)
