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
call is ``labelled.load_labelled``'s; the check of the segmentation is ``segmentation_check``'s, the
frames outside the touches ``idle``'s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from perception.constants import FEATURES
from perception.errors import BadInputError
from perception.events import Contact
from perception.sensation import segment, Sensation
from perception.sensation_settings import SensationParams, estimate_rate
from sessions.sources.formats.epi_touch import EPI_CLASSES
from sessions.sources.kinds import SESSION
from sessions.sources.recorded import EPI_TOUCH, Recording
from perception.layout import part_size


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
class TouchSet:
    """The training and evaluation data of ``--from``: every ``LabelledTouch`` of one or more
    recordings, segmented with one set of sensation settings, with what each source holds.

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


# ================================================================================================
# segmentation
# ================================================================================================
class _WindowMeans:
    """Each labelled window's mean raw frame, accumulated frame by frame while a stream is read (its
    parts side by side), so a long recording's frames are never held: memory (windows x values)."""

    def __init__(self, s: Recording) -> None:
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
) -> TouchSet:
    """Segment every stream with ``params`` and assign the contacts to the labelled touches.

    ``contacts``: the streams' contacts already segmented with ``params`` (one list per stream, in
    time order), e.g. from a cache; then nothing is segmented here. ``means``: also each touch's
    mean raw frame (``TouchSet.touch_means``), accumulated in the same pass over the frames."""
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
    data = TouchSet(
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
