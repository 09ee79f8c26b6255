"""A skin source as session metadata: the JSON description ``run`` records and ``resume`` reopens."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from perception.errors import ConfigError, SessionError
from perception.layout import layout_from_dict, layout_to_dict, load_layout
from recorder.folder import file_sha256
from sessions.sources.simulated import DEFAULT_PARTS, SimulatedParticipant


def source_config(
    spec: str,
    *,
    participant_seed: int,
    realtime: bool,
    wrong_rate: float,
    parts: tuple[str, ...] | None,
    yarp_server: str | None = None,
    simulated_participants: str | None = None,
    touches_per_instruction: int = 0,
    free: bool = False,
    ambiguous_rate: float = 0.15,
    layout: str | None = None,
) -> dict[str, Any]:
    """The JSON description of a source (kept in the metadata, so ``resume`` can reopen it).

    Simulated only: ``simulated_participants`` (a ``perception.population`` file, recorded under
    ``"simulated_participants"`` with its SHA-256, checked again by ``open_source``; sessions before
    the rename recorded it as ``"participant_model"``, still read), ``touches_per_instruction`` (1
    for data collection).
    ``layout``: a layout file (``perception.layout.load_layout``) of a tactile array that is not
    an iCub part: the live stream (lsl / yarp) or the simulated participant streams that array;
    the description itself (name, positions) goes into the config, not the file's path.
    """
    if layout is not None:
        if spec.startswith("recorded:"):
            raise ConfigError("--layout is for live and simulated sources; a recording carries its own layout")
        array = layout_to_dict(load_layout(layout))
        if spec.startswith("yarp:"):  # the one port that is not an iCub skin port carries the array
            from sessions.sources.live import live_source_config  # each source kind's modules only when asked for

            cfg = live_source_config(spec, yarp_server=yarp_server, arrays=(array["name"],))
        else:
            cfg = source_config(
                spec,
                participant_seed=participant_seed,
                realtime=realtime,
                wrong_rate=wrong_rate,
                parts=(array["name"],),
                yarp_server=yarp_server,
                simulated_participants=simulated_participants,
                touches_per_instruction=touches_per_instruction,
            )
            if cfg["kind"] == "lsl":
                cfg["parts"] = [array["name"]]
        cfg["layout"] = array
        return cfg
    if spec == "simulated":
        if not 0.0 <= wrong_rate <= 1.0:
            raise ConfigError(f"wrong-touch rate must be in [0, 1], not {wrong_rate}")
        cfg = {
            "kind": "simulated",
            "participant_seed": int(participant_seed),
            "realtime": bool(realtime),
            "wrong_rate": float(wrong_rate),
            "parts": list(parts or DEFAULT_PARTS),
        }
        if touches_per_instruction:
            cfg["touches_per_instruction"] = int(touches_per_instruction)
        if free:  # a free session's participant touches unprompted (sessions.sources.simulated_free)
            cfg["free"] = {"ambiguous_rate": float(ambiguous_rate)}
            del cfg["wrong_rate"]
        if simulated_participants:
            from perception.population import load_population

            load_population(simulated_participants)  # a bad file is a one-line error before anything starts
            path = Path(simulated_participants).resolve()
            cfg["simulated_participants"] = {"file": str(path), "sha256": file_sha256(path)}
        return cfg
    if simulated_participants:
        raise ConfigError("--simulated-participants describes a simulated participant; it needs --source simulated")
    from sessions.sources.live import is_live_spec, live_source_config

    if is_live_spec(spec):  # lsl:<name>, yarp:<port>[,<port>...] (the live-sources module)
        return live_source_config(spec, yarp_server=yarp_server)
    if spec.startswith("recorded:"):
        path = spec.split(":", 1)[1]
        if not path:
            raise ConfigError("--source recorded:<path> needs a path")
        return {"kind": "recorded", "path": str(Path(path).resolve()), "realtime": bool(realtime)}
    raise ConfigError(f"unknown source {spec!r}; use simulated, recorded:<path>, lsl:<name> or yarp:<port>")


def open_source(config: dict[str, Any], *, t0: float = 0.0, seq0: int = 0):
    """Open the source a ``source_config`` describes, starting at source time ``t0``."""
    kind = config.get("kind")
    if config.get("layout") is not None:  # an array of the lab's own, described in the config
        layout_from_dict(config["layout"], "the session's source layout")
    if kind == "simulated":
        population = None
        pm = config.get("simulated_participants") or config.get("participant_model")  # the key before the rename
        if pm:
            from perception.population import load_population

            path = Path(pm["file"])
            if not path.is_file():
                raise ConfigError(f"the session's simulated-participants file is gone: {path}")
            if file_sha256(path) != pm.get("sha256"):
                raise ConfigError(
                    f"the simulated-participants file {path} changed since the session started (SHA-256 differs)"
                )
            population = load_population(path)
        if isinstance(config.get("free"), dict):
            from sessions.sources.simulated_free import FreeParticipant

            return FreeParticipant(
                parts=tuple(config["parts"]),
                seed=config["participant_seed"],
                realtime=config["realtime"],
                t0=t0,
                seq0=seq0,
                population=population,
                ambiguous_rate=float(config["free"].get("ambiguous_rate", 0.0)),
            )
        return SimulatedParticipant(
            parts=tuple(config["parts"]),
            seed=config["participant_seed"],
            wrong_rate=config["wrong_rate"],
            realtime=config["realtime"],
            t0=t0,
            seq0=seq0,
            population=population,
            touches_per_instruction=int(config.get("touches_per_instruction", 0)),
        )
    if kind == "recorded":
        from sessions.sources.recorded_source import open_recorded

        return open_recorded(config["path"], realtime=bool(config.get("realtime", False)))
    if kind in ("lsl", "yarp"):
        from sessions.sources.live import open_live_source

        return open_live_source(config)
    raise SessionError(f"unknown source kind {kind!r} in the session metadata")
