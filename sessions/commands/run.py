"""``touch-emotion run``: a participant session (default: the paper's 160 trials, simulated participant)."""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

NAME = "run"
HELP = ("run a participant session: instructed touches, Bayesian perception, the robot's face; "
        "recorded to <out>/<session>/ (default: the paper's 160-trial protocol on a simulated participant)")

def one_line_errors(p: argparse.ArgumentParser) -> None:
    """Usage errors of ``p`` as one line, not the whole usage text."""
    def one_line_error(message: str):
        p.exit(2, f"touch-emotion: error: {message} (see {p.prog} --help)\n")

    p.error = one_line_error


def add_participant_arguments(g) -> None:
    g.add_argument("--participant", default=None, metavar="PSEUDONYM",
                   help="participant pseudonym (never a real name or e-mail; default: sim01 for the simulated "
                        "participant, rec01 for a recording, live01 with a warning for a live stream)")
    g.add_argument("--force-pseudonym", action="store_true",
                   help="accept a pseudonym that looks like a full name or e-mail address")
    g.add_argument("--source", default="simulated", metavar="simulated|recorded:<path>|lsl:<name>|yarp:<port>",
                   help="skin source: the simulated participant (default), a recording (session folder, "
                        "yarpdatadumper folder or import file), or a live LSL stream / iCub YARP ports")
    g.add_argument("--layout", default=None, metavar="FILE",
                   help="a tactile array of your own: its taxel positions (x,y CSV, (n, 2) .npy or layout JSON, "
                        "docs/formats.md); the LSL / YARP stream (or the simulated participant) is that array")


def add_simulated_arguments(p: argparse.ArgumentParser):
    """The simulated participant's options (shared by run and collect); returns the group."""
    s = p.add_argument_group("simulated participant")
    s.add_argument("--realtime", action="store_true", help="pace the source at the 50 Hz wall clock")
    s.add_argument("--participant-seed", default=None, metavar="S",
                   help="seed of the simulated participant (how hard / how long they touch, their choices); "
                        "default: derived from --seed")
    from sessions.commands._args import add_simulated_participants_argument

    add_simulated_participants_argument(s)
    s.add_argument("--wrong-rate", default="0", metavar="P",
                   help="probability that a simulated touch is not the instructed one (default 0)")
    s.add_argument("--parts", default=None, metavar="LIST",
                   help="skin parts streamed, comma separated (default: the whole upper body)")
    return s


def add_lsl_markers_argument(g) -> None:
    """``--lsl-markers [NAME]`` (run, collect, resume): the session's events as an LSL marker stream."""
    from perception.constants import LSL_MARKER_NAME

    g.add_argument("--lsl-markers", nargs="?", const=LSL_MARKER_NAME, default=None, metavar="NAME",
                   help="publish the session's events as an LSL marker stream (type Markers, one JSON object per "
                        "event, stamped on the LSL clock, for LabRecorder beside the lab's other streams; default "
                        f"name {LSL_MARKER_NAME}; docs/live.md)")
    g.add_argument("--lsl-markers-wait", default="10", metavar="S",
                   help="with --lsl-markers: wait up to S s for a consumer (LabRecorder) before the session starts, "
                        "so its first events are recorded too (default %(default)s; 0: do not wait)")


def add_output_arguments(p: argparse.ArgumentParser, study: bool = False) -> None:
    o = p.add_argument_group("output")
    o.add_argument("--out", default="recordings", metavar="DIR", help="parent folder of sessions (default ./recordings)")
    if study:
        o.add_argument("--study", default=None, metavar="DIR",
                       help="file the session in this study (sub-<participant>/ses-<NN>/, docs/STUDY.md) with the study's "
                            "protocol and the participant's counterbalancing index (a new participant gets the next)")
        o.add_argument("--group", default=None, metavar="NAME", help="with --study: the group / condition of a new participant")
    o.add_argument("--quiet", action="store_true", help="no progress display")
    o.add_argument("--viewer", nargs="?", const="spawn", default=None, metavar="URL",
                   help="also stream live to a Rerun viewer: spawn one (needs a display), or connect to a running "
                        "one at URL (e.g. rerun+http://127.0.0.1:9876/proxy)")
    o.add_argument("--foxglove", nargs="?", const=8765, default=None, type=int, metavar="PORT",
                   help="serve the session live to Foxglove on 127.0.0.1 (foxglove-sdk WebSocket server, the same "
                        "topics as session.mcap; default port 8765)")
    add_lsl_markers_argument(o)
    o.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    from sessions.commands._args import add_fault_options

    add_fault_options(o)


def add_order_arguments(g, touches: str, order: str) -> None:
    """``--touches``, ``--order``, ``--participant-index`` and ``--seed``: what is instructed and in
    which order, shared by ``run`` and ``collect`` (``touches`` / ``order`` say what they mean there)."""
    g.add_argument("--touches", default=None, metavar="LIST",
                   help=f"{touches}, comma separated (default hard,soft,caress,pinch)")
    g.add_argument("--order", default=None, metavar="randomised|blocked|counterbalanced",
                   help=f"{order} (default randomised)")
    g.add_argument("--participant-index", default=None, metavar="I",
                   help="participant index for --order counterbalanced (default 0)")
    g.add_argument("--seed", default=None, metavar="S",
                   help="session seed: trial order and simulated participant (default: random, recorded)")


def add_arguments(p: argparse.ArgumentParser) -> None:
    one_line_errors(p)
    g = p.add_argument_group("session")
    add_participant_arguments(g)
    g.add_argument("--threshold", action="append", metavar="T",
                   help="belief threshold, repeatable (default: the paper's 0.3 and 0.9)")
    g.add_argument("--trials-per-touch", default=None, metavar="N",
                   help="trials per touch type and threshold (default 20, the paper's)")
    add_order_arguments(g, touches="instructed touch set", order="trial order within each threshold block")
    g.add_argument("--pause", default=None, metavar="S", help="inter-trial pause, s (default 0.5)")
    g.add_argument("--max-contacts", default=None, metavar="N", help="contact cap of a trial (default 20)")
    g.add_argument("--max-trial-s", default=None, metavar="S", help="time cap of a trial, s (default 60)")
    g.add_argument("--model", default=None, metavar="FILE", help="touch model file (default: the shipped model)")
    g.add_argument("--mapping", default=None, metavar="FILE", help="touch -> emotion mapping JSON file")
    add_adapt_arguments(p)
    add_simulated_arguments(p)
    f = p.add_argument_group("robot face")
    f.add_argument("--face-port", default=None, metavar="PORT",
                   help="also show each face on the robot: the emotionInterface RPC port "
                        "(e.g. /icub/face/emotions/in, /icubSim/face/emotions/in); default: rendered image only")
    f.add_argument("--yarp-server", default=None, metavar="HOST:PORT",
                   help="YARP name server for yarp: sources and --face-port (default: from yarp.conf)")
    from sessions.commands._args import add_sensation_arguments

    add_sensation_arguments(p, auto=True)
    add_output_arguments(p, study=True)


def add_adapt_arguments(p: argparse.ArgumentParser, default: str | None = "off",
                        default_text: str = "off (the paper's fixed model)") -> None:
    """``--adapt`` / ``--adapt-confidence`` / ``--adapt-strength`` (run, replay, evaluate)."""
    a = p.add_argument_group("online adaptation (beyond the paper; docs/PERCEPTION.md)")
    a.add_argument("--adapt", default=default, metavar="off|supervised|confident",
                   help="learn the participant during the session: after each trial, its contacts update the "
                        "class Gaussians (conjugate Normal-Inverse-Wishart over the trained model), labelled by "
                        f"the instructed touch (supervised) or by the decision when confident; default {default_text}")
    a.add_argument("--adapt-confidence", default=None, metavar="P",
                   help="--adapt confident learns from decisions with confidence above P (default 0.9)")
    a.add_argument("--adapt-strength", default=None, metavar="N",
                   help="prior strength: pseudo-contacts per class behind the trained mean and covariance "
                        "(default 20; larger adapts more slowly)")


def adaptation_from_args(args, model):
    """The session's adaptation hook from the options (None for --adapt off)."""
    from sessions.session.adaptation import SessionAdaptation

    return SessionAdaptation.from_options(model, args.adapt, _number(args.adapt_confidence, "--adapt-confidence"),
                                          _number(args.adapt_strength, "--adapt-strength"))


def _number(value, name: str, kind=float):
    from perception.errors import ConfigError

    if value is None:
        return None
    try:
        return kind(value)
    except (TypeError, ValueError):
        what = "an integer" if kind is int else "a number"
        raise ConfigError(f"{name} must be {what}, not {value!r}") from None


def _list(value):
    return None if value is None else tuple(x.strip() for x in value.split(",") if x.strip())


def protocol_options(args, numbers) -> dict:
    """The protocol keywords the options give (run and collect): each ``(option, keyword, type)`` of
    ``numbers`` that was set, and the instructed-set and order options (``add_order_arguments``)."""
    kw = {}
    for opt, key, kind in (*numbers, ("seed", "seed", int), ("participant_index", "participant_index", int)):
        v = _number(getattr(args, opt), "--" + opt.replace("_", "-"), kind)
        if v is not None:
            kw[key] = v
    if args.touches is not None:
        kw["touches"] = _list(args.touches)
    if args.order is not None:
        kw["order"] = args.order
    return kw


def build_protocol(args, base: dict | None = None):
    """The protocol from the options, over ``base`` (a recorded protocol) or the paper's default."""
    from sessions.session.protocol import Protocol

    kw = dict(base or {})
    if args.threshold:
        kw["thresholds"] = tuple(_number(t, "--threshold") for t in args.threshold)
    kw.update(protocol_options(args, (("trials_per_touch", "trials_per_touch", int),
                                      ("pause", "inter_trial_pause_s", float), ("max_contacts", "max_contacts", int),
                                      ("max_trial_s", "max_trial_s", float))))
    return Protocol.from_dict(kw) if base else Protocol(**kw)


def open_face_sink(port: str | None, yarp_server: str | None):
    """The robot's face over YARP (``sessions.session.face_sink.FaceSink``), or None without ``--face-port``."""
    if not port:
        return None
    from sessions.session.face_sink import FaceSink

    return FaceSink(port=port, yarp_server=yarp_server, attempts=2, retry_delay=0.2)


def display_available() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or sys.platform in ("darwin", "win32")


#: source kind -> the pseudonym a session is filed under without --participant
DEFAULT_PSEUDONYMS = {"simulated": "sim01", "recorded": "rec01", "lsl": "live01", "yarp": "live01"}


def default_pseudonym(args) -> str:
    """``--participant``, else one that says where the data came from (a simulated participant is
    not a person; a live stream is: say so, since its folder is named after the pseudonym)."""
    if args.participant is not None:
        return args.participant
    if getattr(args, "study", None):
        from perception.errors import ConfigError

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
    override = tuple(_number(t, "--threshold") for t in args.threshold) if getattr(args, "threshold", None) else None
    find = getattr(source, "labelled_trials", None)
    labelled = find(override, protocol.thresholds) if find is not None else []
    if labelled:
        return [TrialSpec(lt.trial, lt.threshold, lt.instructed) for lt in labelled], labelled, True
    return [TrialSpec(s.trial, s.threshold, None) for s in protocol.trials()], None, False


def threshold_assignment(labelled, args, source) -> dict:
    """What session.json says about the thresholds of a labelled recording's trials: as recorded
    (a run folder replayed at its own thresholds), or balanced within classes, with the counts."""
    from sessions.sources.base import BALANCED_WITHIN_CLASSES

    counts: dict[str, dict[str, int]] = {}
    for lt in labelled:
        row = counts.setdefault(str(lt.instructed), {})
        row[f"{lt.threshold:g}"] = row.get(f"{lt.threshold:g}", 0) + 1
    recorded = (not getattr(args, "threshold", None) and getattr(source, "recorded_trials", None) is not None
                and not getattr(source, "collection", False))
    return {"rule": "as recorded" if recorded else BALANCED_WITHIN_CLASSES, "trials_per_class": counts}


def warn_shared_participant_seed(study: str, label: str, seed: int) -> None:
    """One line on stderr when another participant of the study was simulated with the same
    participant seed (they are the same simulated person: no between-participant spread)."""
    from sessions.session.study_folder import load_study

    for entry in load_study(study).sessions:
        seeds = entry.metadata.get("seeds") or {}
        if entry.participant != label and seeds.get("participant") == seed:
            print(f"touch-emotion: warning: participant seed {seed} is also that of {entry.participant} "
                  f"({entry.path.name} of sub-{entry.participant}): the two simulated participants are the same "
                  "person; give another --participant-seed", file=sys.stderr)
            return


def warn_rate(model, source) -> None:
    """One line on stderr when the source's frame rate differs from the rate the model was trained at."""
    trained = getattr(getattr(model, "sensation", None), "rate_hz", None)
    rate = getattr(source, "rate_hz", None)
    if trained and rate and abs(float(rate) - float(trained)) > 0.02 * float(trained):
        print(f"touch-emotion: warning: the source runs at {float(rate):.3g} Hz but the model was trained on "
              f"{float(trained):.3g} Hz data; contact durations count frames at the source's rate", file=sys.stderr)


def open_markers(args, session_id: str, pseudonym: str, source_kind: str | None):
    """The session's LSL marker stream for ``--lsl-markers`` (None without), before the source opens
    (an ``lsl`` source runs on the LSL clock: its markers carry the events' own times)."""
    if not getattr(args, "lsl_markers", None):
        return None
    from sessions.session.lifecycle import open_marker_outlet

    return open_marker_outlet(args.lsl_markers, session_id=session_id, participant=pseudonym,
                              wait_s=_number(args.lsl_markers_wait, "--lsl-markers-wait"),
                              event_clock=source_kind == "lsl")


def run(args) -> int:
    return launch(args, build_protocol(args))


def launch(args, protocol, *, touches_per_instruction: int = 0) -> int:
    """Start a new session of ``protocol`` from the options (run and collect), print its outcome.

    Refused before the session began (a bad option, the source, a start check such as a Foxglove
    port in use): no empty session folder, no claimed ``ses-NN`` and no new enrolment stay behind."""
    claimed: dict = {}
    try:
        return _launch(args, protocol, touches_per_instruction, claimed)
    except BaseException:
        if claimed.get("placement") is not None:
            from sessions.session.study_folder import release_placement

            release_placement(claimed["placement"])
        elif claimed.get("session_dir") is not None:
            from recorder.folder import discard_unstarted

            discard_unstarted(claimed["session_dir"])
        raise


def _launch(args, protocol, touches_per_instruction: int, claimed: dict) -> int:
    from sessions.session.protocol import check_pseudonym
    from sessions.session import lifecycle
    from sessions.session.outcome import print_outcome
    from sessions.sources.config import open_source, source_config

    pseudonym = check_pseudonym(default_pseudonym(args), force=args.force_pseudonym)
    from recorder.lsl_markers import configure_liblsl

    # before any LSL stream of the session opens (liblsl reads its configuration once)
    uses_lsl = bool(getattr(args, "lsl_markers", None)) or str(args.source).startswith("lsl:")
    configure_liblsl(quiet=uses_lsl and (args.quiet or args.json))
    placement = None
    if getattr(args, "study", None):  # the study fixes the protocol and the counterbalancing index, and where the folder goes
        from sessions.session.study_folder import placement_for_run

        placement = claimed["placement"] = placement_for_run(args.study, pseudonym, args.group, args.participant_index)
        if protocol.decides:
            protocol = build_protocol(args, base=placement.protocol)
        else:  # a collection keeps its own plan; the study gives the participant's counterbalancing row
            from dataclasses import replace

            protocol = replace(protocol, participant_index=placement.participant.counterbalance_index)
    elif getattr(args, "group", None) is not None:
        from perception.errors import ConfigError

        raise ConfigError("--group needs --study")
    protocol = protocol.resolved()  # a drawn seed is recorded like a given one
    wrong_rate = _number(args.wrong_rate, "--wrong-rate")
    model, model_info = lifecycle.load_model(getattr(args, "model", None))
    adaptation = adaptation_from_args(args, model) if hasattr(args, "adapt") else None
    participant_seed = _number(args.participant_seed, "--participant-seed", int)
    if participant_seed is not None and participant_seed < 0:
        from perception.errors import ConfigError

        raise ConfigError("--participant-seed must be >= 0")
    if participant_seed is None:
        participant_seed = lifecycle.derive_participant_seed(
            protocol.seed, participant=placement.participant.label if placement is not None else None)
    if placement is not None and str(args.source).split(":", 1)[0] == "simulated":
        warn_shared_participant_seed(args.study, placement.participant.label, participant_seed)
    src_cfg = source_config(args.source, participant_seed=participant_seed,
                            realtime=args.realtime, wrong_rate=wrong_rate, parts=_list(args.parts),
                            yarp_server=args.yarp_server, simulated_participants=args.simulated_participants,
                            touches_per_instruction=touches_per_instruction, layout=getattr(args, "layout", None))
    if src_cfg.get("kind") == "yarp" and src_cfg.get("arrays"):
        # a YARP port announces no frame rate; contact length limits are counted in frames of it
        if getattr(args, "rate", None):
            src_cfg["nominal_rate_hz"] = float(args.rate)  # kept by resume (the recorded "rate_hz" is not)
        else:
            print(f"touch-emotion: warning: YARP does not announce the frame rate of {', '.join(src_cfg['arrays'])}; "
                  "assuming 50 Hz (give --rate HZ)", file=sys.stderr)
    # before the session folder exists: a refused --sensation auto leaves nothing behind
    from sessions.commands._args import sensation_for_recording

    sensation_params = sensation_for_recording(args, src_cfg["path"] if src_cfg.get("kind") == "recorded" else None,
                                               NAME if protocol.decides else "collect",
                                               base=getattr(model, "sensation", None))
    viewer = args.viewer
    if viewer == "spawn" and not display_available():
        print("touch-emotion: no display, running headless (the session is recorded as usual)", file=sys.stderr)
        viewer = None
    if placement is None:
        out = Path(args.out).resolve()
        out.mkdir(parents=True, exist_ok=True)
        session_id, session_dir = lifecycle.new_session_dir(out, pseudonym)
        claimed["session_dir"] = session_dir
    else:  # ses-NN was claimed under the study lock: the id carries it (unique in the study)
        session_id = lifecycle.new_session_id(pseudonym, f"-ses{placement.session}")
        session_dir = placement.session_dir
    markers = open_markers(args, session_id, pseudonym, src_cfg.get("kind"))
    source = open_source(src_cfg)
    if getattr(source, "recorded_protocol", None) and protocol.decides:  # a replay: the recorded plan, unless overridden
        protocol = build_protocol(args, base=source.recorded_protocol).resolved()
    seed = protocol.seed
    warn_rate(model, source)
    for text in getattr(source, "reconciliation_warnings", ()):  # a replayed session's records disagree
        print(f"touch-emotion: warning: {src_cfg.get('path')}: {text}", file=sys.stderr)
    try:
        metadata = lifecycle.new_metadata(pseudonym=pseudonym, protocol=protocol, seed=seed, source_cfg=src_cfg,
                                          source=source, model_info=model_info)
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
        remaining, labelled, scored = recorded_plan(args, source, src_cfg, protocol)
        if not protocol.decides and not labelled:
            # a collection instructs its own plan, unless a labelled recording says what each touch was
            remaining, scored = protocol.trials(), True
        if labelled:
            metadata["n_trials"] = len(labelled)
            metadata["labelled_trials"] = True
            metadata["threshold_assignment"] = threshold_assignment(labelled, args, source)
            # each trial's whole labelled window: a replay at another threshold goes on past the live decision
            metadata["labelled_windows"] = [[int(lt.trial), float(lt.t_start), float(lt.t_end)] for lt in labelled]
        outcome = lifecycle.execute(session_dir=session_dir, session_id=session_id, metadata=metadata, protocol=protocol,
                                    remaining=remaining, n_done=0, model=model, model_info=model_info,
                                    source=source, resumed=False, segment=0, ui=ui, viewer=viewer,
                                    mapping=getattr(args, "mapping", None), face_sink=face_sink,
                                    sensation_params=sensation_params, labelled=labelled, scored=scored,
                                    adaptation=adaptation, foxglove=getattr(args, "foxglove", None),
                                    stream_timeout_s=getattr(args, "stream_timeout", None),
                                    min_free_bytes=getattr(args, "min_free", None),
                                    markers=markers)
    except BaseException:
        source.close()
        raise
    return print_outcome(outcome, as_json=args.json)
