"""Labelled touches from a lab's own recordings and the contacts assigned to them: the training and
evaluation data of ``train --from``, ``evaluate --from`` and ``calibrate`` (docs/CALIBRATION.md).

The recordings (session folders, import files, yarpdatadumper folders with segments, the Epi
folder) are read by ``sessions.sources.recorded.read_recordings`` into ``Recording``s with labelled
windows (one unit = one labelled segment, or one completed trial of a session); here each is
segmented with given sensation settings (``build``) and its contacts assigned to its labelled
*touches*. A session's contacts are re-extracted from the recorded raw frames (MCAP) exactly as a
live session segments them (``perception.sensation.Sensation`` over the recorded frames), and a
contact belongs to the trial when it starts and ends inside the window (as in the runner).

Recordings are segmented as one stream (live style: what a session would see), and a contact
belongs to the labelled segment it overlaps longest in time (a session's: the trial it starts and
ends in, as the runner counts it). Contacts overlapping no segment are counted as *idle contacts*
(spikes, the participant moving, unlabelled touching), never trained on.

Choosing the settings from the data is ``sensation_search``'s job; reading and segmenting in one
call is ``labelled.load_labelled``'s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from perception.constants import FEATURES
from perception.errors import BadInputError
from perception.events import Contact
from perception.sensation import segment
from perception.sensation_settings import SensationParams, estimate_rate
from sessions.sources.formats.epi_touch import EPI_CLASSES
from sessions.sources.kinds import SESSION
from sessions.sources.recorded import EPI_TOUCH, Recording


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


def segment_stream(s: Recording, params: SensationParams, means: _WindowMeans | None = None) -> list[Contact]:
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
            found = segment_stream(s, params, window_means[k])
        else:
            found = contacts[k]
            if window_means[k] is not None:
                segment_stream(s, params, window_means[k])  # nothing cached holds the frames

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


def idle_mask(t: np.ndarray, windows) -> np.ndarray:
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
            idle = idle_mask(t, s.windows)
            if idle.any():
                out.setdefault(part, []).append(v[idle])
    return {p: np.concatenate(v) for p, v in out.items()}


def _first_frames(s: Recording, budget_bytes: int):
    """Like ``sensation_search.stream_arrays``: (pressure-taxel frames, t, idle mask) of a stream's first frames,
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
    return v, t, idle_mask(t, s.windows)
