"""The segmentation check of labelled data (``segmentation_check``): contacts per labelled touch and
the warnings that go with bad segmentation, each naming the cause measured on the frames
(``perception.segmentation_hints``); printed by ``train / evaluate / calibrate --from`` and kept in
their reports."""

from __future__ import annotations

from typing import Any

import numpy as np

from perception.layout import taxel_layout
from perception.segmentation_hints import empty_touch_cause, idle_causes, IdleNoise, IdleNoiseMeter

from .idle import stream_arrays
from .labelled_touches import TouchSet


def segmentation_check(data: TouchSet) -> dict[str, Any]:
    """Contacts per labelled touch and the warnings that go with bad segmentation (one line each):
    each names the cause measured on the frames (``perception.segmentation_hints``) and only
    remedies the settings do not use yet."""
    n_touch = len(data.touches)
    per = data.contacts_per_touch
    n_contacts = int(per.sum())
    stream = sum(int(s.get("contacts", 0)) for s in data.sources)
    idle = sum(int(s.get("idle_contacts", 0)) for s in data.sources)
    durations = [c.duration for cs in data.stream_contacts for c in cs]
    med = float(np.median(durations)) if durations else float("nan")
    seg_len = float(np.median([t.t_end - t.t_start for t in data.touches])) if data.touches else float("nan")
    ratio = stream / n_touch if n_touch else float("nan")
    empty = int(np.sum(per == 0))
    few, many = bool(n_touch and ratio < 0.6), bool(n_touch and ratio > 4)
    spiky_idle = bool(idle and n_touch and idle > 0.2 * n_touch)
    m = _measures(data) if (few or many or empty or spiky_idle) else None
    causes = m["idle_causes"] if m else []
    p = data.sensation
    auto = "" if data.sensation_report is not None else ", or --sensation auto"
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


def _frames_within(part: str, budget_bytes: int) -> int:
    """How many of a stream's first frames the check reads: ``budget_bytes`` of its pressure taxels
    as float32, at least 1000."""
    n = int(np.count_nonzero(taxel_layout(part).taxel))
    return max(1000, budget_bytes // (4 * max(1, n)))


def _measures(data: TouchSet, budget_bytes: int = 64 << 20) -> dict[str, Any] | None:
    """What the hints cite, from each stream's first frames (at most ``budget_bytes`` of them):
    the idle frames' noise (``IdleNoiseMeter``), the taxels a touch lights at its strongest
    frame, and the peak and frames above the onset of every touch without contact."""
    if not data.streams:
        return None
    p = data.sensation
    level = p.deadband + p.onset_raw
    noises, taxels, peaks, above, held = [], [], [], [], []
    empty = {(t.source, t.index) for t in data.touches if not t.contacts}
    for k, s in enumerate(data.streams):
        v, t, idle = stream_arrays(s, _frames_within(s.part, budget_bytes))
        # spikes are counted above each taxel's resting level: the learnt floor (hot taxels masked) the
        # settings take off, else the idle median (a resting level is a cause of its own)
        if p.taxel_floor is not None:
            lay = taxel_layout(s.part)
            rest = p.taxel_floor.effective_floor(s.part, lay.size)[np.flatnonzero(lay.taxel)]
            seen = rest  # what segmentation takes off
        else:
            rest = np.median(v[idle], axis=0) if idle.sum() >= 10 else np.zeros(v.shape[1])
            seen = 0.0
        meter = IdleNoiseMeter(p, v.shape[1], rest=rest)
        meter.add(v[idle])
        noises.append(meter.result())
        cs = data.stream_contacts[k] if k < len(data.stream_contacts) else []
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
    rate = next((x.get("rate_hz") for x in data.sources if x.get("rate_hz")), None)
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
