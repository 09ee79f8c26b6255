"""Reading, segmenting and labelling recordings in one call: the entry point of ``train --from`` and
``evaluate --from`` (docs/CALIBRATION.md). Above both of its halves: ``labelled_touches`` (touches
and their contacts), ``sensation_search`` (``--sensation auto``) and ``idle`` (the taxel floor).
"""

from __future__ import annotations

from perception.errors import ConfigError
from perception.sensation_settings import SensationParams
from sessions.sources.recorded import read_recordings

from .labelled_touches import TouchSet, build, default_sensation
from .idle import learn_floor
from .sensation_search import choose_sensation


def load_labelled(
    paths,
    *,
    sensation: SensationParams | str | None = None,
    dataset: str | None = None,
    segments: str | None = None,
    group_by: str | None = None,
    overrides: dict | None = None,
    means: bool = False,
) -> TouchSet:
    """Read, segment and label every source: the one entry point of ``train --from`` / ``evaluate --from``.

    Args:
        paths: session folders, import files, dumper folders (with ``segments``), or the Epi folder.
        sensation: settings, ``"auto"`` (``choose_sensation``), or None (the sources' default).
        overrides: sensation fields given as flags (applied on top, also after ``auto``).
        means: also each touch's mean raw frame (``TouchSet.touch_means``; ``evaluate``'s raw-frame baseline).

    A taxel floor the settings ask for (``floor_quantile`` / ``hot_fraction``) is learnt on the
    sources' idle frames (``learn_floor``).
    """
    streams = read_recordings(paths, dataset=dataset, segments=segments, group_by=group_by)
    report = None
    if sensation == "auto":
        params, report = choose_sensation(streams)
    else:
        params = sensation if isinstance(sensation, SensationParams) else default_sensation(streams)
    if overrides:
        try:
            params = params.updated(**overrides)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"bad sensation setting: {exc}") from None
    return build(streams, learn_floor(streams, params), report, means=means)
