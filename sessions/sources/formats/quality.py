"""The quality check of a valid recording (``import --check``'s warnings): its clock, its idle
frames and how its labelled segments segment under given sensation settings."""

from __future__ import annotations

import numpy as np

from perception.events import SkinFrame
from perception.segmentation_hints import IdleNoiseMeter, empty_touch_cause, idle_causes
from perception.sensation import Sensation
from perception.sensation_settings import SensationParams
from .layout_naming import array_layout_name
from .reader import load_recording
from .recording import ImportRecording, frame_rows


def check_recording(
    path, params=None, allow_unknown_labels: bool = False, recording: ImportRecording | None = None
) -> tuple[ImportRecording, list[str]]:
    """The warnings of ``import --check`` for a valid import file (one line each), frames read in
    chunks (memory: a few chunks, whatever the recording's length):

    - timestamps that look like milliseconds, a rate below 5 Hz, or an irregular rate;
    - idle frames (outside every labelled segment) with a taxel above the onset: spikes;
    - labelled segments with no contact, or with many (> 3), under the sensation settings ``params``
      (``perception.sensation_settings.SensationParams``; default: the iCub defaults).

    ``recording``: the file already loaded (``load_checked``), so it is not validated again.
    """
    rec = recording or load_recording(path, allow_unknown_labels=allow_unknown_labels, lazy=True)
    warn: list[str] = []
    t = rec.t
    if len(t) > 1:
        d = np.diff(t)
        med = float(np.median(d))
        if med >= 1.0:
            warn.append(
                f"timestamps look like milliseconds or frame counts (median interval {med:g} 's'); 't' must be seconds"
            )
        elif med > 0.2:
            warn.append(
                f"frame rate {1 / med:.3g} Hz is below 5 Hz: contacts shorter than {2 * med:.2g} s cannot be segmented"
            )
        irregular = float(np.mean(np.abs(d - med) > 0.5 * med))
        if irregular > 0.05:
            warn.append(
                f"irregular frame rate: {100 * irregular:.1f} % of intervals differ from the median "
                f"({med * 1e3:.3g} ms) by more than half (dropped frames or a jittery clock)"
            )
    params = params or SensationParams()
    part = rec.part or array_layout_name(rec)
    sens = Sensation([part], params, rate_hz=rec.rate_hz)
    starts = np.array([s.start for s in rec.segments])
    ends = np.array([s.end for s in rec.segments])
    per_segment = np.zeros(len(rec.segments), dtype=np.int64)
    onset_level = params.deadband + params.onset_raw

    # what segmentation takes off each taxel: the learnt floor (hot taxels masked), else nothing
    seen = params.taxel_floor.effective_floor(part, rec.n_taxels) if params.taxel_floor is not None else 0.0
    meter = None  # spikes counted above each taxel's resting level, the first chunk's idle median
    seg_peak = np.full(len(rec.segments), -np.inf)
    seg_above = np.zeros(len(rec.segments), np.int64)
    seg_strength = np.full(len(rec.segments), -np.inf)
    seg_taxels = np.zeros(len(rec.segments), np.int64)
    contacts = []
    seq = rec.seq
    for i, rows in frame_rows(rec.frames):
        tt = t[i : i + len(rows)]
        k = np.searchsorted(starts, tt, side="right") - 1
        idle = (k < 0) | (tt > ends[np.maximum(k, 0)]) if len(starts) else np.ones(len(tt), bool)
        if meter is None and idle.sum() >= 10:
            meter = IdleNoiseMeter(
                params, rec.n_taxels, rest=(seen if params.taxel_floor is not None else np.median(rows[idle], axis=0))
            )
        if meter is not None:
            meter.add(rows[idle])
        inside = ~idle
        if inside.any():
            peak = (rows[inside] - seen).max(axis=1)
            np.maximum.at(seg_peak, k[inside], peak)
            np.add.at(seg_above, k[inside], peak > onset_level)
            rested = rows[inside] - (meter.rest if meter is not None else 0.0)
            strength, lit = rested.max(axis=1), (rested > onset_level).sum(axis=1)
            for seg in np.unique(k[inside]):  # taxels lit at each segment's strongest frame
                m = k[inside] == seg
                j = int(np.argmax(strength[m]))
                if strength[m][j] > seg_strength[seg]:
                    seg_strength[seg], seg_taxels[seg] = strength[m][j], lit[m][j]
        for j, row in enumerate(rows):
            contacts += sens.update(SkinFrame(part, int(seq[i + j]), float(tt[j]), 0.0, row))
    contacts += sens.flush()
    held = np.zeros(len(rec.segments), bool)
    idle_contacts = 0
    for c in contacts:
        k = int(np.searchsorted(starts, c.t_start, side="right")) - 1
        if k >= 0 and c.t_start <= ends[k]:
            per_segment[k] += 1
        else:
            idle_contacts += 1
        held |= (c.t_start < starts) & (c.t_end >= starts)
    touched = np.isfinite(seg_strength)
    causes = (
        idle_causes(meter.result(), params, float(np.median(seg_taxels[touched])) if touched.any() else None)
        if meter is not None
        else []
    )
    harm = idle_contacts > 0.2 * max(1, len(rec.segments)) or held.any()  # the idle frames made contacts
    if causes and harm:
        warn.append(
            f"{idle_contacts} contacts start outside the labelled segments"
            + (f" and {int(held.sum())} segments fall inside a contact begun before them" if held.any() else "")
            + ": "
            + "; ".join(
                c.replace("idle frames have", "idle frames (outside the labelled segments) have", 1) for c in causes
            )
        )
    elif meter is not None and meter.spiky:
        noise = meter.result()
        warn.append(
            f"{noise.spiky} of {noise.frames} idle frames (outside the labelled segments) have a taxel above the "
            f"onset level ({onset_level:.3g} raw; up to {noise.peak:.3g} raw above the resting level, median "
            f"{int(np.median(noise.active_counts))} taxel(s)): spikes or unlabelled touching; "
            f"{idle_contacts} contact(s) start there under these settings"
        )
    if len(rec.segments):
        empty, many = per_segment == 0, int(np.sum(per_segment > 3))
        if empty.any():
            lo = (
                params.min_frames if params.min_frames is not None else params.with_frame_limits(rec.rate_hz).min_frames
            )
            warn.append(
                f"{int(empty.sum())} of {len(rec.segments)} labelled segments have no contact under these sensation "
                f"settings ({params.describe()}): "
                + empty_touch_cause(seg_peak[empty], seg_above[empty], params, lo, held[empty])
            )
        if many:
            fix = (
                "; ".join(causes)
                if causes
                else (
                    f"touches split into pieces: a lower --offset (now {params.offset:g}) or a higher --min-frames "
                    f"(now {params.min_frames if params.min_frames is not None else params.with_frame_limits(rec.rate_hz).min_frames})"
                )
            )
            warn.append(
                f"{many} of {len(rec.segments)} labelled segments have more than 3 contacts (max "
                f"{int(per_segment.max())}): {fix}"
            )
    return rec, warn
