"""Labelled touches from a lab's own recordings: the training and evaluation data of ``train --from``
and ``evaluate --from`` (docs/PERCEPTION.md, "Calibrating to your robot").

The recordings (session folders, import files, yarpdatadumper folders with segments, the Epi
folder) are read by ``sessions.sources.recorded.read_recordings`` into ``Recording``s with labelled
windows (one unit = one labelled segment, or one completed trial of a session); here each is
segmented with the chosen sensation settings and its contacts assigned to its labelled *touches*.
A session's contacts are re-extracted from the recorded raw frames (MCAP) exactly as a live session
segments them (``perception.sensation.Sensation`` over the recorded frames), and a contact belongs
to the trial when it starts and ends inside the window (as in the runner).

Recordings are segmented as one stream (live style: what a session would see), and a contact
belongs to the labelled segment it overlaps longest in time (a session's: the trial it starts and
ends in, as the runner counts it). Contacts overlapping no segment are counted as *idle contacts*
(spikes, the participant moving, unlabelled touching), never trained on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from perception.constants import COMP_FULL_SCALE, FEATURES
from perception.errors import BadInputError, ConfigError
from perception.events import Contact
from perception.sensation import segment
from perception.sensation_settings import SensationParams, estimate_rate
from sessions.sources.formats.epi_touch import EPI_CLASSES
from sessions.sources.kinds import SESSION, recording_kind, session_folder
from sessions.sources.recorded import EPI_TOUCH, Recording, read_recordings


@dataclass(frozen=True, eq=False)
class LabelledTouch:
    """One labelled touch (a segment, or a session's trial) and the contacts found in it.

    Attributes:
        label: the recorded label (native class name, before any ``--label-mapping``).
        group: participant / session group (grouped folds).
        source: name of the source file or folder it came from.
        index: number of the touch within its source (segment or trial number).
        t_start, t_end: the labelled window, s (source clock).
        contacts: the contacts assigned to it, in time order.
        truncated_window: True when a contact was still going at the window's end.
    """

    label: str
    group: str
    source: str
    index: int
    t_start: float
    t_end: float
    contacts: tuple[Contact, ...]
    truncated_window: bool = False


@dataclass(eq=False)
class LabelledData:
    """Labelled touches from one or more sources, segmented with one set of sensation settings.

    Attributes:
        touches: every labelled touch, in source then time order.
        sources: per source: ``name``, ``sha256``, ``kind``, ``sensor``, ``part``/``layout``, ``rate_hz``,
            ``frames``, ``touches``, ``contacts`` (segmented in the whole stream), ``idle_contacts``.
        sensation: the settings used (rate filled in when all sources share one).
        sensation_report: how ``--sensation auto`` chose them (None otherwise).
        classes: the labels present, in first-seen order (or the Epi class order).
    """

    touches: list[LabelledTouch]
    sources: list[dict[str, Any]]
    sensation: SensationParams
    sensation_report: dict | None = None
    classes: tuple[str, ...] = ()
    stream_contacts: list[list[Contact]] = field(default_factory=list)
    #: shape ``(N, D)`` float64: each touch's mean raw frame over its labelled window (a session's
    #: parts side by side; the raw-frame baseline's input), or None (not asked for, or sources of
    #: different sizes: ``touch_means_note`` says which)
    touch_means: np.ndarray | None = None
    touch_means_note: str | None = None
    #: the opened sources (``fold_sensation`` segments them again with each fold's settings)
    streams: list = field(default_factory=list, repr=False)

    # -- arrays -----------------------------------------------------------------------------------
    def contact_arrays(self, features=FEATURES) -> tuple[np.ndarray, np.ndarray]:
        """``X`` shape ``(M, len(features))`` and ``touch`` shape ``(M,)`` int: every assigned contact."""
        rows, owner = [], []
        for i, t in enumerate(self.touches):
            for c in t.contacts:
                rows.append(c.features(tuple(features)))
                owner.append(i)
        X = np.array(rows, dtype=np.float64).reshape(len(rows), len(features))
        return X, np.asarray(owner, dtype=np.int64)

    @property
    def labels(self) -> np.ndarray:
        return np.array([t.label for t in self.touches])

    @property
    def groups(self) -> np.ndarray:
        return np.array([t.group for t in self.touches])

    @property
    def contacts_per_touch(self) -> np.ndarray:
        return np.array([len(t.contacts) for t in self.touches], dtype=np.int64)

    def counts(self, mapping: dict[str, str] | None = None) -> dict[str, dict[str, int]]:
        """Per (mapped) class: labelled touches, contacts, touches without any contact."""
        out: dict[str, dict[str, int]] = {}
        for t in self.touches:
            c = t.label if mapping is None else mapping.get(t.label)
            if c is None:
                continue
            row = out.setdefault(c, {"touches": 0, "contacts": 0, "touches_without_contact": 0})
            row["touches"] += 1
            row["contacts"] += len(t.contacts)
            row["touches_without_contact"] += int(not t.contacts)
        return out

    def segmentation_check(self) -> dict[str, Any]:
        """Contacts per labelled touch and the warnings that go with bad segmentation (one line each):
        each names the cause measured on the frames (``perception.segmentation_hints``) and only
        remedies the settings do not use yet."""
        n_touch = len(self.touches)
        per = self.contacts_per_touch
        n_contacts = int(per.sum())
        stream = sum(int(s.get("contacts", 0)) for s in self.sources)
        idle = sum(int(s.get("idle_contacts", 0)) for s in self.sources)
        durations = [c.duration for cs in self.stream_contacts for c in cs]
        med = float(np.median(durations)) if durations else float("nan")
        seg_len = float(np.median([t.t_end - t.t_start for t in self.touches])) if self.touches else float("nan")
        ratio = stream / n_touch if n_touch else float("nan")
        empty = int(np.sum(per == 0))
        few, many = bool(n_touch and ratio < 0.6), bool(n_touch and ratio > 4)
        spiky_idle = bool(idle and n_touch and idle > 0.2 * n_touch)
        m = self._measures() if (few or many or empty or spiky_idle) else None
        causes = m["idle_causes"] if m else []
        p = self.sensation
        auto = "" if self.sensation_report is not None else ", or --sensation auto"
        warnings = []
        if few and stream and med > 2 * seg_len:
            fix = (
                "; ".join(causes)
                if causes
                else (
                    f"no idle spikes or resting level measured: a higher --offset (now {p.offset:g}) ends contacts sooner"
                    + auto
                )
            )
            warnings.append(
                f"segmentation found far fewer contacts ({stream}) than labelled touches ({n_touch}), median contact "
                f"{med:.2f} s long (labelled touches {seg_len:.2f} s): contacts run across several touches; {fix}"
            )
        elif few:
            warnings.append(
                f"segmentation found far fewer contacts ({stream}) than labelled touches ({n_touch}): most "
                "touches make no contact (why: below)"
            )
        elif many:
            fix = (
                "; ".join(causes)
                if causes
                else (
                    f"touches split into pieces: a lower --offset (now {p.offset:g}) or a higher --min-frames "
                    f"(now {m['min_frames'] if m else p.min_frames})" + auto
                )
            )
            warnings.append(
                f"segmentation found far more contacts ({stream}) than labelled touches ({n_touch}, "
                f"{ratio:.1f} per touch): {fix}"
            )
        if empty:
            from perception.segmentation_hints import empty_touch_cause

            why = (
                empty_touch_cause(m["empty_peaks"], m["empty_above"], p, m["min_frames"], m["empty_held"])
                if m and len(m["empty_peaks"])
                else "their frames were not read"
            )
            warnings.append(f"{empty} of {n_touch} labelled touches have no contact: {why}")
        if spiky_idle:
            spikes = f": {causes[0]}" if causes and not few and not many else ""
            warnings.append(
                f"{idle} contacts start outside every labelled touch (idle spikes or unlabelled touching); "
                f"they are not trained on{spikes}"
            )
        return {
            "labelled_touches": n_touch,
            "contacts_in_stream": stream,
            "contacts_assigned": n_contacts,
            "contacts_per_labelled_touch": ratio,
            "touches_without_contact": empty,
            "idle_contacts": idle,
            "median_contact_s": med,
            "median_touch_s": seg_len,
            "warnings": warnings,
            **({"measured": {k: v for k, v in m.items() if not k.startswith("empty_")}} if m else {}),
        }

    def _measures(self, budget_bytes: int = 64 << 20) -> dict[str, Any] | None:
        """What the hints cite, from each stream's first frames (at most ``budget_bytes`` of them):
        the idle frames' noise (``IdleNoiseMeter``), the taxels a touch lights at its strongest
        frame, and the peak and frames above the onset of every touch without contact."""
        from perception.segmentation_hints import IdleNoise, IdleNoiseMeter, idle_causes

        if not self.streams:
            return None
        p = self.sensation
        level = p.deadband + p.onset_raw
        noises, taxels, peaks, above, held = [], [], [], [], []
        empty = {(t.source, t.index) for t in self.touches if not t.contacts}
        for k, s in enumerate(self.streams):
            v, t, idle = _first_frames(s, budget_bytes)
            # spikes are counted above each taxel's resting level: the learnt floor (hot taxels masked) the
            # settings take off, else the idle median (a resting level is a cause of its own)
            if p.taxel_floor is not None:
                from perception.layout import taxel_layout

                lay = taxel_layout(s.part)
                rest = p.taxel_floor.effective_floor(s.part, lay.size)[np.flatnonzero(lay.taxel)]
                seen = rest  # what segmentation takes off
            else:
                rest = np.median(v[idle], axis=0) if idle.sum() >= 10 else np.zeros(v.shape[1])
                seen = 0.0
            meter = IdleNoiseMeter(p, v.shape[1], rest=rest)
            meter.add(v[idle])
            noises.append(meter.result())
            cs = self.stream_contacts[k] if k < len(self.stream_contacts) else []
            c_start = np.array([c.t_start for c in cs])
            c_end = np.array([c.t_end for c in cs])
            for a, b, _label, idx in s.windows:
                i, j = np.searchsorted(t, a, "left"), np.searchsorted(t, b, "right")
                if j <= i:
                    continue
                w = v[i:j] - rest
                taxels.append(int((w[int(np.argmax(w.max(axis=1)))] > level).sum()))
                if (s.name, idx) in empty:
                    w = v[i:j] - seen
                    peaks.append(float(w.max()))
                    above.append(int(np.sum(w.max(axis=1) > level)))
                    held.append(bool(np.any((c_start < a) & (c_end >= a))))
        rate = next((x.get("rate_hz") for x in self.sources if x.get("rate_hz")), None)
        min_frames = (
            p.min_frames
            if p.min_frames is not None
            else (p.with_frame_limits(rate).min_frames if rate or p.rate_hz else None)
        )
        noise = IdleNoise.merge(noises)
        touch_taxels = float(np.median(taxels)) if taxels else None
        return {
            "idle_causes": idle_causes(noise, p, touch_taxels) if noise is not None else [],
            "idle_frames": noise.frames if noise else 0,
            "idle_spiky_share": noise.spiky_share if noise else 0.0,
            "idle_peak_raw": noise.peak if noise else None,
            "hot_taxels": noise.hot_taxels if noise else 0,
            "resting_taxels": noise.resting_taxels if noise else 0,
            "touch_taxels_median": touch_taxels,
            "min_frames": min_frames,
            "empty_peaks": peaks,
            "empty_above": above,
            "empty_held": held,
        }


# ================================================================================================
# segmentation
# ================================================================================================
class _WindowMeans:
    """Each labelled window's mean raw frame, accumulated frame by frame while a stream is read (its
    parts side by side), so a long recording's frames are never held: memory (windows x values)."""

    def __init__(self, s: Recording) -> None:
        from perception.layout import part_size

        parts = s.parts or (s.part,)
        sizes = [int(s.frames.shape[1])] if s.frames is not None else [int(part_size(p) or 0) for p in parts]
        self.offset = dict(zip(parts, np.cumsum([0, *sizes[:-1]]).tolist()))
        self.size = dict(zip(parts, sizes))
        self.starts = np.array([w[0] for w in s.windows], dtype=np.float64)
        self.ends = np.array([w[1] for w in s.windows], dtype=np.float64)
        self.sums = np.zeros((len(s.windows), int(sum(sizes))), np.float64)
        self.counts = np.zeros((len(s.windows), len(parts)), np.int64)
        self.column = {p: i for i, p in enumerate(parts)}

    def add(self, part: str, t: float, values) -> None:
        k = int(np.searchsorted(self.starts, t, side="right")) - 1
        if k < 0 or t > self.ends[k] or part not in self.offset:
            return
        o = self.offset[part]
        self.sums[k, o : o + self.size[part]] += values
        self.counts[k, self.column[part]] += 1

    def add_array(self, frames: np.ndarray, t: np.ndarray) -> None:
        for k, (a, b) in enumerate(zip(self.starts, self.ends)):  # one part, frames in memory
            i, j = np.searchsorted(t, a, "left"), np.searchsorted(t, b, "right")
            self.sums[k] = np.asarray(frames[i:j], np.float64).sum(axis=0)
            self.counts[k, 0] = j - i

    def means(self) -> np.ndarray:
        per_value = np.repeat(self.counts, list(self.size.values()), axis=1)
        return self.sums / np.maximum(per_value, 1)  # a window without frames: zeros


def _segment_stream(s: Recording, params: SensationParams, means: _WindowMeans | None = None) -> list[Contact]:
    if s.reader is None:
        if means is not None:
            means.add_array(s.frames, s.t)
        return segment(s.frames, s.t, s.part, params, seq=s.seq)
    from perception.sensation import Sensation

    rate = s.info.get("rate_hz") or None
    sens = Sensation(s.parts, params, rate_hz=rate)
    out: list[Contact] = []
    frames = 0
    for frame in s.reader.frames(flagged=False):
        frames += 1
        try:
            out += sens.update(frame)
        except BadInputError:
            continue  # a frame the live session rejected too
        if means is not None:
            means.add(frame.part, float(frame.t), frame.values)
    if s.kind != SESSION and s.t is None:
        s.info["frames"] = frames
    return out + sens.flush()


def _assign(s: Recording, contacts: list[Contact]) -> tuple[list[list[Contact]], int, list[bool]]:
    """Contacts per window, idle count, truncated flags. A session's contact belongs to the trial it
    starts in and must end inside it (the runner's rule). Any other recording's contact (and an
    annotated session's: its windows are coded by people, docs/ANNOTATE.md) belongs to
    the labelled window it overlaps longest in time (ties: the earlier), idle when it overlaps none:
    labelled bounds are set by people and a touch often presses a frame or more before its
    annotated start, which by start alone made it an idle contact and its touch one without contact."""
    starts = np.array([w[0] for w in s.windows], dtype=np.float64)
    ends = np.array([w[1] for w in s.windows], dtype=np.float64)
    per: list[list[Contact]] = [[] for _ in s.windows]
    cut = [False] * len(s.windows)
    idle = 0
    trials = s.kind == SESSION and not s.info.get("annotations")
    for c in contacts:
        if trials:
            k = int(np.searchsorted(starts, c.t_start, side="right")) - 1
            if k < 0 or c.t_start > ends[k]:
                idle += 1
                continue
            if c.t_end > ends[k] + 1e-9:
                continue  # the runner counts a contact for a trial only when it ends inside it
        else:
            overlap = np.minimum(ends, c.t_end) - np.maximum(starts, c.t_start)
            k = int(np.argmax(overlap)) if len(overlap) else -1
            if k < 0 or overlap[k] < 0:
                idle += 1
                continue
            cut[k] = cut[k] or c.t_end > ends[k] + 1e-9
        per[k].append(c)
    return per, idle, cut


def build(
    streams: list[Recording],
    params: SensationParams,
    report: dict | None = None,
    contacts: list[list[Contact]] | None = None,
    means: bool = False,
) -> LabelledData:
    """Segment every stream with ``params`` and assign the contacts to the labelled touches.

    ``contacts``: the streams' contacts already segmented with ``params`` (one list per stream, in
    time order), e.g. from a cache; then nothing is segmented here. ``means``: also each touch's
    mean raw frame (``LabelledData.touch_means``), accumulated in the same pass over the frames."""
    touches, sources, stream_contacts = [], [], []
    rates = set()
    window_means = [_WindowMeans(s) for s in streams] if means else [None] * len(streams)
    for k, s in enumerate(streams):
        if contacts is None:
            found = _segment_stream(s, params, window_means[k])
        else:
            found = contacts[k]
            if window_means[k] is not None:
                _segment_stream(s, params, window_means[k])  # nothing cached holds the frames

        per, idle, cut = _assign(s, found)
        rate = params.rate_hz or (estimate_rate(s.t) if s.t is not None and len(s.t) > 1 else s.info.get("rate_hz"))
        rates.add(rate)
        for (a, b, label, idx), cs, tr in zip(s.windows, per, cut):
            touches.append(
                LabelledTouch(
                    label=label,
                    group=s.group,
                    source=s.name,
                    index=idx,
                    t_start=a,
                    t_end=b,
                    contacts=tuple(cs),
                    truncated_window=tr,
                )
            )
        stream_contacts.append(found)
        frames = int(len(s.t)) if s.t is not None else s.info.get("frames")
        sources.append(
            {
                "name": s.name,
                "kind": s.kind,
                "sha256": s.sha256,
                **{k: v for k, v in s.info.items() if v is not None},
                "rate_hz": rate,
                "frames": frames,
                "touches": len(s.windows),
                "contacts": len(found),
                "idle_contacts": idle,
                "group": s.group,
            }
        )
    classes = tuple(dict.fromkeys(t.label for t in touches))
    if streams and streams[0].kind == EPI_TOUCH:
        classes = tuple(c for c in EPI_CLASSES if c in classes)
    used = params if params.rate_hz is not None or len(rates) != 1 or None in rates else params.with_rate(rates.pop())
    data = LabelledData(
        touches=touches,
        sources=sources,
        sensation=used,
        sensation_report=report,
        classes=classes,
        stream_contacts=stream_contacts,
        streams=list(streams),
    )
    if means and streams:
        widths = {m.sums.shape[1] for m in window_means}
        if len(widths) == 1:
            data.touch_means = np.concatenate([m.means() for m in window_means])
        else:
            data.touch_means_note = (
                f"the sources have frames of different sizes ({', '.join(map(str, sorted(widths)))} "
                "values): no raw-frame baseline across them"
            )
    return data


def default_sensation(streams: list[Recording]) -> SensationParams:
    """The settings a source asks for by default (Epi: its sensor's; a session: the ones it recorded)."""
    given = {s.default_sensation for s in streams if s.default_sensation is not None}
    return given.pop() if len(given) == 1 else SensationParams()


def load_labelled(
    paths,
    *,
    sensation: SensationParams | str | None = None,
    dataset: str | None = None,
    segments: str | None = None,
    group_by: str | None = None,
    overrides: dict | None = None,
    means: bool = False,
) -> LabelledData:
    """Read, segment and label every source: the one entry point of ``train --from`` / ``evaluate --from``.

    Args:
        paths: session folders, import files, dumper folders (with ``segments``), or the Epi folder.
        sensation: settings, ``"auto"`` (``choose_sensation``), or None (the sources' default).
        overrides: sensation fields given as flags (applied on top, also after ``auto``).
        means: also each touch's mean raw frame (``LabelledData.touch_means``; ``evaluate``'s raw-frame baseline).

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


def _idle_mask(t: np.ndarray, windows) -> np.ndarray:
    """Shape ``(T,)`` bool: the frames at times ``t`` outside every labelled window ``(start, end, ...)``."""
    inside = np.zeros(len(t), bool)
    for a, b, *_ in windows:
        inside[np.searchsorted(t, a, "left") : np.searchsorted(t, b, "right")] = True
    return ~inside


def idle_frames(streams: list[Recording], limit: int = 200_000) -> dict[str, np.ndarray]:
    """Per part, the raw frames ``(T, n)`` (every value of the port) outside every labelled window
    of ``streams`` (the first ``limit`` frames of each stream): what ``fit_taxel_floor`` learns from."""
    out: dict[str, list[np.ndarray]] = {}
    for s in streams:
        for part in s.parts or (s.part,):
            if s.reader is not None:
                _, t, v = s.reader.frame_arrays(part)
            else:
                t, v = s.t, s.frames
            t, v = np.asarray(t[:limit]), np.asarray(v[:limit])
            idle = _idle_mask(t, s.windows)
            if idle.any():
                out.setdefault(part, []).append(v[idle])
    return {p: np.concatenate(v) for p, v in out.items()}


def learn_floor(streams: list[Recording], params: SensationParams) -> SensationParams:
    """``params`` with its taxel floor learnt on the idle frames of ``streams`` (``idle_frames``)
    when it asks for one (``floor_quantile`` / ``hot_fraction``) and has none yet; else ``params``.
    In cross-validation give the training groups' streams only."""
    from perception.frame_filters import fit_taxel_floor

    if not params.needs_floor or params.taxel_floor is not None:
        return params
    idle = idle_frames(streams)
    parts = {p for s in streams for p in (s.parts or (s.part,))}
    missing = sorted(parts - set(idle))
    if missing:
        raise BadInputError(
            f"the taxel floor (--floor-quantile / --hot-fraction) is learnt from idle frames, and "
            f"{', '.join(missing)} has none outside the labelled touches"
        )
    return fit_taxel_floor(params, idle)


# ================================================================================================
# --sensation auto
# ================================================================================================
def auto_sensation(path, *, command: str, overrides: dict | None = None) -> tuple[SensationParams, dict]:
    """``--sensation auto`` for a command that reads one recording (``import --check``, ``run --source
    recorded:``, ``replay``): ``choose_sensation`` on that recording's labelled touches and idle frames,
    then the flags given (``overrides``) on top, as ``train --from`` does.

    Raises a one-line ``ConfigError`` when the recording cannot tell: no labelled touches (an
    unlabelled recording, a dumper folder) or too few idle frames to measure the noise.
    """
    path = Path(path)
    if recording_kind(path) == SESSION:
        path = session_folder(path)  # a session's .mcap: its folder
    try:
        streams = read_recordings([path])
    except (BadInputError, ConfigError) as exc:
        raise ConfigError(
            f"{command} --sensation auto chooses from a labelled recording's touches and idle frames, "
            f"and {path.name} gives none ({exc}); choose them where the labels are "
            "(train --from REC --sensation auto writes them into the model file) or give --sensation FILE"
        ) from None
    idle = sum(int(_stream_arrays(s)[2].sum()) for s in streams)
    if idle < AUTO_MIN_IDLE_FRAMES:
        raise ConfigError(
            f"{command} --sensation auto: {path.name} has {idle} idle frame(s) outside its labelled touches, "
            f"fewer than the {AUTO_MIN_IDLE_FRAMES} that measure the noise; give --sensation FILE (e.g. a "
            "model file trained with --sensation auto on a recording with idle time)"
        )
    params, report = choose_sensation(streams)
    if overrides:
        try:
            params = params.updated(**overrides)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"bad sensation setting: {exc}") from None
        report = {**report, "overrides": dict(overrides)}
    return learn_floor(streams, params), report


class _WithoutWindows:
    """A stream's frame reader with the frames of some labelled windows cut out (``held_out``:
    ``(start, end)`` s): what a fold's training side may look at."""

    def __init__(self, reader, held_out) -> None:
        self.reader = reader
        self.starts = np.array([a for a, _ in held_out], dtype=np.float64)
        self.ends = np.array([b for _, b in held_out], dtype=np.float64)

    def _keep(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        k = np.searchsorted(self.starts, t, side="right") - 1
        return ~((k >= 0) & (t <= self.ends[np.maximum(k, 0)]))

    def frames(self, flagged: bool = False):
        return (f for f in self.reader.frames(flagged=flagged) if self._keep(f.t)[0])

    def frame_arrays(self, part: str, *args, **kwargs):
        seq, t, values = self.reader.frame_arrays(part, *args, **kwargs)
        keep = self._keep(t)
        return np.asarray(seq)[keep], np.asarray(t)[keep], np.asarray(values)[keep]


def training_streams(streams: list[Recording], train_touch: np.ndarray) -> list[Recording]:
    """The streams as a fold's training side sees them: only the training touches' windows, and the
    frames of the held-out touches cut out (neither counted as touch nor as idle).

    ``train_touch``: shape ``(N,)`` bool over the touches in ``build`` order (stream, then window)."""

    out, n = [], 0
    for s in streams:
        keep = np.asarray(train_touch[n : n + len(s.windows)], dtype=bool)
        n += len(s.windows)
        if not keep.any():
            continue  # a held-out group's stream: nothing of it is seen
        held = sorted((w[0], w[1]) for w, k in zip(s.windows, keep) if not k)
        windows = [w for w, k in zip(s.windows, keep) if k]
        if not held:
            out.append(s)
        elif s.reader is None:
            cut = _WithoutWindows(None, held)._keep(s.t)
            out.append(
                replace(
                    s,
                    frames=np.asarray(s.frames)[cut],
                    t=np.asarray(s.t)[cut],
                    seq=None if s.seq is None else np.asarray(s.seq)[cut],
                    windows=windows,
                )
            )
        else:
            out.append(replace(s, reader=_WithoutWindows(s.reader, held), windows=windows))
    return out


def fold_sensation(data: LabelledData, touch_fold: np.ndarray, overrides: dict | None = None):
    """``--sensation auto`` chosen inside each fold of a cross-validation, on its training touches
    only (``training_streams``; chosen on all data, the held-out touches would leak into the settings),
    then every stream segmented with that fold's settings (a test fold's contacts come from its
    stream segmented so).

    A taxel floor the settings ask for is learnt on the training side's idle frames too.

    Yields ``(fold, params, report, LabelledData)`` per fold of ``touch_fold`` (shape ``(N,)`` int)."""
    touch_fold = np.asarray(touch_fold)
    for f in np.unique(touch_fold):
        train = training_streams(data.streams, touch_fold != f)
        params, report = choose_sensation(train)
        if overrides:
            params = params.updated(**overrides)
        params = learn_floor(train, params)
        yield int(f), params, report, build(data.streams, params, report)


#: Idle frames (outside every labelled touch) ``auto_sensation`` needs to measure a recording's noise
#: (``choose_sensation`` ignores a stream with fewer).
AUTO_MIN_IDLE_FRAMES = 10


def _first_frames(s: Recording, budget_bytes: int):
    """Like ``_stream_arrays``: (pressure-taxel frames, t, idle mask) of a stream's first frames,
    at most ``budget_bytes`` of them (a lazily read file reads no more)."""
    from perception.layout import taxel_layout

    idx = np.flatnonzero(taxel_layout(s.part).taxel)
    limit = max(1000, budget_bytes // (4 * max(1, len(idx))))
    if s.reader is None:
        t, v = s.t[:limit], s.frames[:limit]
    elif s.kind == SESSION:  # a session's reader reads a part whole
        _, t, v = s.reader.frame_arrays(s.part)
    else:
        _, t, v = s.reader.frame_arrays(s.part, limit)
    v, t = np.asarray(v[:limit])[:, idx], np.asarray(t[:limit])
    return v, t, _idle_mask(t, s.windows)


def _full_arrays(s: Recording, limit: int = 200_000):
    """(frames (T, n) of every port value, t, idle mask) of a stream's first part, first ``limit`` frames."""
    if s.reader is not None:
        _, t, v = s.reader.frame_arrays(s.part)
    else:
        t, v = s.t, s.frames
    v, t = np.asarray(v[:limit]), np.asarray(t[:limit])
    return v, t, _idle_mask(t, s.windows)


def _stream_arrays(s: Recording, limit: int = 200_000):
    """(frames (T, n) of the pressure taxels, t, idle mask) of a stream (sessions: first part only)."""
    from perception.layout import taxel_layout

    v, t, idle = _full_arrays(s, limit)
    return v[:, np.flatnonzero(taxel_layout(s.part).taxel)], t, idle


#: ``choose_sensation``: the share of idle frames with an isolated taxel above the onset that counts
#: as "the idle stream has spikes" (the rule of version 1, kept), and the spread of the robust
#: noise estimate (median + 3 MAD-sigmas: 99.9 % of Gaussian noise).
AUTO_SPIKE_SHARE = 0.005
AUTO_NOISE_SIGMAS = 3.0


def _gate_candidates(k_max: int) -> list[int]:
    """1, then 2, 3, 4, 6, 8, 11, 16, ... (about sqrt 2 apart) up to ``k_max``."""
    out = [1]
    k = 2.0
    while round(k) <= k_max:
        if round(k) not in out:
            out.append(int(round(k)))
        k *= math.sqrt(2)
    return out


def segmentation_score(data: LabelledData) -> tuple[int, int, int]:
    """How well contacts match the labelled touches, best first when sorted descending: (touches with
    exactly one contact, - touches without contact, - contacts outside every touch)."""
    per = data.contacts_per_touch
    idle = sum(int(s.get("idle_contacts", 0)) for s in data.sources)
    return int(np.sum(per == 1)), -int(np.sum(per == 0)), -idle


def choose_sensation(streams: list[Recording]) -> tuple[SensationParams, dict]:
    """Settings from the idle frames and the labelled touches of the data (``--sensation auto``).

    *Idle frames* are the frames outside every labelled touch; they may hold unlabelled touching,
    so every idle statistic is robust to a minority of such frames. In order:

    1. taxel floor: each taxel's median idle value (``floor_quantile`` 0.5: its resting level, right
       however the idle frames are touched as long as it is not touched in half of them);
    2. dead band: the noise above the floor, median + 3 MAD-sigmas of the idle values minus their floor
       (``AUTO_NOISE_SIGMAS``; robust to spikes and to unlabelled touching), rounded up;
    3. hot taxels: a taxel is hot when it fires (above the default onset after its floor) on a
       share of the idle frames that is a far outlier among the taxels' shares (above Q3 + 3 IQR,
       Tukey); then ``hot_fraction`` is that fence and the floor is learnt with the mask, else no mask;
    4. spikes: the share of idle frames with an *isolated* taxel (no neighbour on the layout above
       the dead band) above the default onset; above ``AUTO_SPIKE_SHARE`` the idle stream has spikes;
       spatial gate and onset: without spikes no gate (1); with spikes each candidate gate K in
       1, 2, 3, 4, 6, 8, ... up to the median number of taxels above the dead band at the labelled
       touches' fullest frames (``_gate_candidates``) gets an onset (below), the whole data are segmented with
       it and the K whose contacts match the labelled touches best (``segmentation_score``: most
       touches with exactly one contact, then fewest without, then fewest outside) is kept (the
       candidates stop once two in a row match fewer touches than the best before them);
    5. onset (per K): twice the 99.9th percentile of the idle activation after floor, mask and
       gate, within [0.01, half the median labelled-touch peak after them] (the report says when a
       bound decided); offset = onset / 2;
    6. min frames: 2 when the idle stream has spikes and fewer than a tenth of the labelled touches
       are shorter than 3 frames above the onset, else 1; max frames: the longest labelled touch
       (at least 500); baseline tracker (tau 30 s) when the idle level drifts by more than the dead band.

    With too few idle frames (< 10) there is no floor, mask or gate.
    Returns ``(params, report)``: ``params`` with the taxel floor learnt on these streams' idle
    frames (in cross-validation: the training streams'); the report gives the numbers each choice
    came from.
    """
    from perception.layout import taxel_layout
    from perception.frame_filters import fit_taxel_floor, FramePrefilter

    arrays = [_full_arrays(s) for s in streams]
    idx_of = {s.part: np.flatnonzero(taxel_layout(s.part).taxel) for s in streams}
    n_idle = int(sum(idle.sum() for _, _, idle in arrays))
    enough = all(idle.sum() >= 10 for _, _, idle in arrays) and n_idle >= 10
    report: dict[str, Any] = {"idle_frames": n_idle}

    # 1. floor (on every stream's idle frames)
    def idle_of(part):
        return np.concatenate([v[idle] for (v, _, idle), s in zip(arrays, streams) if s.part == part])

    def floored_frames(params):
        return [
            FramePrefilter(s.part, params).apply_block(v)[:, idx_of[s.part]]
            if params.filtered
            else np.asarray(v, np.float32)[:, idx_of[s.part]]
            for (v, _, _), s in zip(arrays, streams)
        ]

    base = SensationParams()
    if enough:
        base = fit_taxel_floor(SensationParams(floor_quantile=0.5), {p: idle_of(p) for p in idx_of})
        floors = np.concatenate([np.asarray(pf.floor)[idx_of[pf.part]] for pf in base.taxel_floor.parts])
        report["floor_median_raw"], report["floor_max_raw"] = float(np.median(floors)), float(np.max(floors))
    floored = floored_frames(base)
    drift = 0.0
    for (v, t, idle), s in zip(arrays, streams):
        if idle.sum() >= 10:
            iv = v[idle][:, idx_of[s.part]]
            tenth = max(1, len(iv) // 10)
            drift = max(drift, abs(float(np.median(iv[-tenth:])) - float(np.median(iv[:tenth]))))
    windows = [
        [
            (i, j)
            for a, b, *_ in s.windows
            for i, j in [(np.searchsorted(t, a, "left"), np.searchsorted(t, b, "right"))]
            if j > i
        ]
        for (_, t, _), s in zip(arrays, streams)
    ]
    if not any(windows):
        raise BadInputError("--sensation auto: no frames inside the labelled touches")
    # 2. dead band: robust noise above the floor
    # residuals v - floor, signed (the floored values are clipped at 0: half of them would be 0)
    floor_of = {pf.part: np.asarray(pf.floor)[idx_of[pf.part]] for pf in base.taxel_floor.parts} if enough else {}
    idle_vals = (
        np.concatenate(
            [
                (v[idle][:, idx_of[s.part]] - floor_of.get(s.part, 0.0)).ravel()
                for (v, _, idle), s in zip(arrays, streams)
            ]
        )
        if n_idle
        else np.zeros(1)
    )
    med = float(np.median(idle_vals))
    mad_sigma = 1.4826 * float(np.median(np.abs(idle_vals - med)))
    deadband = float(max(0.0, math.ceil(med + AUTO_NOISE_SIGMAS * mad_sigma))) if n_idle else 0.0
    report.update(
        noise_median_raw=med,
        noise_mad_sigma_raw=mad_sigma,
        idle_p99_raw=float(np.percentile(idle_vals, 99)) if n_idle else None,
    )
    if deadband >= COMP_FULL_SCALE:
        raise BadInputError(
            f"--sensation auto: the idle noise ({deadband:g} raw) reaches full scale: no touch can be told "
            "from it; check that the frames outside the labelled touches are idle"
        )
    scale = COMP_FULL_SCALE - deadband
    default_onset_raw = SensationParams().onset * scale
    # 3. hot taxels: far outliers of the taxels' firing shares (above the default onset after the floor)
    hot_fraction = None
    if enough:
        shares = np.concatenate(
            [
                np.mean(
                    np.concatenate([f[idle] for f, (_, _, idle), s in zip(floored, arrays, streams) if s.part == part])
                    > deadband + default_onset_raw,
                    axis=0,
                )
                for part in idx_of
            ]
        )
        q1, q3 = np.percentile(shares, [25, 75])
        fence = float(q3 + 3 * (q3 - q1))
        if fence < 1 and np.any(shares > fence):
            hot_fraction = fence
            base = fit_taxel_floor(
                SensationParams(deadband=deadband, floor_quantile=0.5, hot_fraction=fence),
                {p: idle_of(p) for p in idx_of},
            )
            floored = floored_frames(base)
        report.update(
            taxel_firing_share_q1=float(q1),
            taxel_firing_share_q3=float(q3),
            hot_fence=fence,
            hot_taxels=sum(sum(pf.hot) for pf in base.taxel_floor.parts) if hot_fraction is not None else 0,
        )

    def activation(k: int) -> list[np.ndarray]:
        """Per stream, each frame's max floored value above the dead band, over the taxels a gate of k keeps."""
        out = []
        for f, s in zip(floored, streams):
            x = f
            if k > 1:
                pre = FramePrefilter(s.part, SensationParams(deadband=deadband, onset=0.5, offset=0.0, min_taxels=k))
                x = np.where(pre.gate(f > np.float32(deadband)), f, 0.0)
            out.append(x.max(axis=1).astype(np.float64) - deadband)
        return out

    # 4. spikes: idle frames with an isolated taxel above the default onset
    spike_share = 0.0
    if enough:
        isolated = []
        for f, (_, _, idle), s in zip(floored, arrays, streams):
            x = f[idle]
            pre = FramePrefilter(s.part, SensationParams(deadband=deadband, onset=0.5, offset=0.0, min_taxels=2))
            paired = pre.gate(x > np.float32(deadband))
            isolated.append(((x > deadband + default_onset_raw) & ~paired).any(axis=1))
        spike_share = float(np.mean(np.concatenate(isolated)))
    spikes = enough and spike_share > AUTO_SPIKE_SHARE
    report.update(idle_frames_with_isolated_spike=spike_share)

    def onset_for(k: int) -> tuple[float, str, float, float, list]:
        acts = activation(k)
        idle_act = np.concatenate([a[idle] for a, (_, _, idle) in zip(acts, arrays)]) if n_idle else np.zeros(1)
        peaks = np.array([a[i:j].max() for a, w in zip(acts, windows) for i, j in w])
        peak_med = float(np.median(peaks)) / scale
        noise = float(np.percentile(np.maximum(idle_act, 0), 99.9)) / scale if enough else 0.0
        lo, hi = 0.01, max(0.01, 0.5 * peak_med)
        onset = min(max(2 * noise, lo), hi, 0.9)
        why = (
            "2 x idle activation p99.9"
            if lo < 2 * noise < hi
            else f"bounded by {'half the median touch peak' if 2 * noise >= hi else 'the minimum 0.01'} "
            f"(2 x idle activation p99.9 = {2 * noise:.3g})"
        )
        above = [int(np.sum(a[i:j] > onset * scale)) for a, w in zip(acts, windows) for i, j in w]
        return round(onset, 4), why, noise, peak_med, above

    n_frames = [int(j - i) for w in windows for i, j in w]
    max_frames = int(max(500, max(n_frames)))
    tau = 30.0 if drift > max(deadband, 1.0) else 0.0

    def settings(k: int, onset: float, min_frames: int) -> SensationParams:
        return SensationParams(
            onset=onset,
            offset=round(onset / 2, 4),
            deadband=deadband,
            min_frames=min_frames,
            max_frames=max_frames,
            baseline_tau_s=tau,
            min_taxels=k,
            hot_fraction=hot_fraction,
            floor_quantile=0.5 if enough else None,
            taxel_floor=base.taxel_floor,
        )

    # 5. gate and onset, K by the segmentation match
    if spikes:
        areas = [int(np.max((f[i:j] > deadband).sum(axis=1))) for f, w in zip(floored, windows) for i, j in w]
        k_max = max(1, int(np.median(areas)))
        candidates = _gate_candidates(k_max)
    else:
        k_max, candidates = 1, [1]
    tried = []
    for k in candidates:
        if len(tried) >= 3 and max(r["touches_one_contact"] for r in tried[-2:]) < max(
            r["touches_one_contact"] for r in tried[:-2]
        ):
            break  # the match fell on the last two gates: larger ones only lose touches
        onset, why, noise, peak_med, above = onset_for(k)
        short = float(np.mean(np.asarray(above) < 3))
        mf = 2 if spikes and short < 0.1 else 1  # a one-frame contact is a spike where the idle stream has spikes
        score = segmentation_score(build(streams, settings(k, onset, mf))) if len(candidates) > 1 else None
        tried.append(
            {
                "min_taxels": k,
                "onset": onset,
                "onset_rule": why,
                "idle_activation_p999": noise,
                "median_touch_peak": peak_med,
                "min_frames": mf,
                "touches_shorter_than_3_frames": short,
                **(
                    {}
                    if score is None
                    else {
                        "touches_one_contact": score[0],
                        "touches_without_contact": -score[1],
                        "contacts_outside_touches": -score[2],
                    }
                ),
            }
        )
    best = max(
        tried,
        key=lambda r: (
            r.get("touches_one_contact", 0),
            -r.get("touches_without_contact", 0),
            -r.get("contacts_outside_touches", 0),
            -r["min_taxels"],
        ),
    )
    params = settings(best["min_taxels"], best["onset"], best["min_frames"])
    report.update(
        spikes=bool(spikes),
        gate_candidates=tried,
        gate_max=k_max,
        chosen_gate=best,
        median_touch_peak=best["median_touch_peak"],
        touches_shorter_than_3_frames=best["touches_shorter_than_3_frames"],
        longest_touch_frames=max(n_frames),
        idle_drift_raw=drift,
        chosen=params.to_dict(),
    )
    return params, report


def report_lines(report: dict) -> list[str]:
    """``choose_sensation``'s report as lines for the terminal (what it chose and why)."""
    p = SensationParams.from_dict(report["chosen"])
    fmt = lambda v: "n/a" if v is None else f"{v:.3g}"  # noqa: E731
    g = report["chosen_gate"]
    lines = [f"sensation auto: {p.describe()}"]
    if p.floor_quantile is not None:
        lines.append(
            f"  taxel floor: each taxel's median over {report['idle_frames']} idle frames (median floor "
            f"{fmt(report.get('floor_median_raw'))} raw, largest {fmt(report.get('floor_max_raw'))})"
        )
    else:
        lines.append(f"  taxel floor off: {report['idle_frames']} idle frames are too few to learn it")
    lines += [
        f"  dead band {p.deadband:g}: idle noise above the floor, median {fmt(report['noise_median_raw'])} + "
        f"{AUTO_NOISE_SIGMAS:g} MAD-sigmas ({fmt(report['noise_mad_sigma_raw'])}) raw"
        + (
            f" (idle 99th percentile {fmt(report['idle_p99_raw'])} raw: spikes or unlabelled touching, not noise)"
            if (report["idle_p99_raw"] or 0) > p.deadband
            else ""
        ),
        f"  spikes: {100 * report['idle_frames_with_isolated_spike']:.2f} % of idle frames have an isolated taxel above "
        f"the default onset ({'spikes' if report['spikes'] else 'no spikes'}: above {100 * AUTO_SPIKE_SHARE:g} % they count)",
    ]
    if len(report["gate_candidates"]) > 1:
        lines.append(
            "  spatial gate "
            + str(p.min_taxels)
            + ": best match with the labelled touches of "
            + ", ".join(
                f"K={r['min_taxels']} ({r['touches_one_contact']} one contact / {r['touches_without_contact']} none / "
                f"{r['contacts_outside_touches']} outside)"
                for r in report["gate_candidates"]
            )
        )
    else:
        lines.append("  spatial gate off (no spikes in the idle frames)")
    lines += [
        f"  onset {p.onset:g}: {g['onset_rule']} (idle activation p99.9 {fmt(g['idle_activation_p999'])}, median "
        f"touch peak {fmt(report['median_touch_peak'])}); offset = onset / 2",
        (
            f"  hot taxels: {report['hot_taxels']} fire on more than {p.hot_fraction:.3g} of the idle frames (Tukey far "
            f"outliers of the taxels' shares above the default onset, Q3 {fmt(report['taxel_firing_share_q3'])})"
            if p.hot_fraction is not None
            else "  hot taxels: none (no taxel's firing share is a far outlier)"
        ),
        f"  min frames {p.min_frames}: {100 * report['touches_shorter_than_3_frames']:.0f} % of labelled touches shorter than "
        f"3 frames above the onset; max frames {p.max_frames} (longest touch {report['longest_touch_frames']} frames)",
        f"  baseline tracker {'tau %g s' % p.baseline_tau_s if p.baseline_tau_s else 'off'}: idle level drift "
        f"{fmt(report['idle_drift_raw'])} raw",
    ]
    return lines
