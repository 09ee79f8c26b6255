"""``--sensation auto``: sensation settings chosen from labelled recordings' idle frames and touches
(docs/CALIBRATION.md, "--sensation auto"), and the terminal lines that say why.

``choose_sensation`` measures the idle noise, the hot taxels and the spikes, and picks the spatial
gate whose contacts match the labelled touches best (``segmentation_score`` over
``labelled_touches.build``); ``report_lines`` explains its choice. Which data it is given (one
recording, or a fold's training side only): ``auto_sensation``; the taxel floor the settings ask
for: ``idle.learn_floor``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from perception.constants import COMP_FULL_SCALE
from perception.errors import BadInputError
from perception.sensation_settings import SensationParams
from sessions.sources.recorded import Recording
from perception.frame_filters import fit_taxel_floor, FramePrefilter
from perception.layout import taxel_layout

from .idle import full_arrays
from .labelled_touches import TouchSet, build
from .calibration_scores import match_scores
from .calibration_streams import Touches


#: ``choose_sensation``: the share of idle frames with an isolated taxel above the onset that counts
#: as "the idle stream has spikes" (the rule of version 1, kept), and the spread of the robust
#: noise estimate (median + 3 MAD-sigmas: 99.9 % of Gaussian noise).
AUTO_SPIKE_SHARE = 0.005
AUTO_NOISE_SIGMAS = 3.0
#: ``choose_sensation``: the lowest onset it sets or tries (fraction of the scale above the dead band).
AUTO_MIN_ONSET = 0.01


def _gate_candidates(k_max: int) -> list[int]:
    """1, then 2, 3, 4, 6, 8, 11, 16, ... (about sqrt 2 apart) up to ``k_max``."""
    out = [1]
    k = 2.0
    while round(k) <= k_max:
        if round(k) not in out:
            out.append(int(round(k)))
        k *= math.sqrt(2)
    return out


def segmentation_score(data: TouchSet, idle_s) -> dict:
    """How well contacts match the labelled touches: calibrate's contact match
    (``calibration_scores.match_scores``: ``one`` - ``missed`` - ``outside``, the false contacts a
    touch's window would hold at each stream's rate of contacts in its unlabelled time ``idle_s``
    (S,) s), with the counts behind it (``touches_one_contact``, ``touches_without_contact``,
    ``contacts_outside_touches``). One score for both searches: ranked by touches with one contact
    first, a gate that won one more touch with twice the contacts outside (a real grid's unlabelled
    hugs and grabs) beat one that matched the touches as well without them."""
    per = data.contacts_per_touch
    outside = {i: int(src.get("idle_contacts", 0)) for i, src in enumerate(data.sources)}
    touches = Touches.of(data.streams, None, idle_s=idle_s)
    return {
        **match_scores(per, outside, touches, np.ones(len(per), bool)),
        "touches_one_contact": int(np.sum(per == 1)),
        "touches_without_contact": int(np.sum(per == 0)),
        "contacts_outside_touches": int(sum(outside.values())),
    }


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
       it and the K whose contacts match the labelled touches best (``segmentation_score``: calibrate's
       contact match, touches with one contact - touches without - the false contacts a touch's
       window would hold; ties: the smaller K) is kept (the candidates stop once two in a row match
       worse than the best before them);
    5. onset (per K): twice the 99.9th percentile of the idle activation after floor, mask and
       gate, within [0.01, half the median labelled-touch peak after them] (the report says when a
       bound decided); offset = onset / 2. When the idle activation reaches the touches' own level
       (the onset bounded by half the median touch peak: spikes, hot taxels, touch tails or
       unlabelled touching outside the labels), the idle frames do not measure the onset: it is
       halved down to 0.01 as long as each halving leaves fewer labelled touches without contact
       (a lower onset is taken only for touches a higher one missed), and the contact match
       decides among the onsets so taken, with the gates (ties: the smaller K, then the higher onset);
    6. min frames: 2 when the idle stream has spikes and fewer than a tenth of the labelled touches
       are shorter than 3 frames above the onset, else 1; max frames: the longest labelled touch
       (at least 500); baseline tracker (tau 30 s) when the idle level drifts by more than the dead band.

    With too few idle frames (< 10) there is no floor, mask or gate.
    Returns ``(params, report)``: ``params`` with the taxel floor learnt on these streams' idle
    frames (in cross-validation: the training streams'); the report gives the numbers each choice
    came from.
    """
    arrays = [full_arrays(s) for s in streams]
    idle_s = [float(idle.sum()) * (float(np.median(np.diff(t))) if len(t) > 1 else 0.0) for _, t, idle in arrays]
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

    def onset_for(k: int) -> tuple[list[tuple[float, str]], float, float, list]:
        """The onsets tried with a gate of k, each with its rule, (idle noise, median touch peak),
        and the per-touch activations (for the frames above each onset)."""
        acts = activation(k)
        idle_act = np.concatenate([a[idle] for a, (_, _, idle) in zip(acts, arrays)]) if n_idle else np.zeros(1)
        peaks = np.array([a[i:j].max() for a, w in zip(acts, windows) for i, j in w])
        peak_med = float(np.median(peaks)) / scale
        noise = float(np.percentile(np.maximum(idle_act, 0), 99.9)) / scale if enough else 0.0
        lo, hi = AUTO_MIN_ONSET, max(AUTO_MIN_ONSET, 0.5 * peak_med)
        onset = min(max(2 * noise, lo), hi, 0.9)
        if lo < 2 * noise < hi:
            return [(round(onset, 4), "2 x idle activation p99.9")], noise, peak_med, acts
        why = (
            f"bounded by {'half the median touch peak' if 2 * noise >= hi else 'the minimum 0.01'} "
            f"(2 x idle activation p99.9 = {2 * noise:.3g})"
        )
        ladder = [(round(onset, 4), why)]
        if 2 * noise >= hi:
            # the idle frames reach the touches' own level (unlabelled touching, touch tails): they do
            # not measure the onset, so the labelled touches decide among onsets halving down to the minimum
            o = onset / 2
            while o >= lo:
                ladder.append((round(o, 4), f"{why}, halved: the contact match decides"))
                o /= 2
        return ladder, noise, peak_med, acts

    def frames_above(acts, onset: float) -> list[int]:
        return [int(np.sum(a[i:j] > onset * scale)) for a, w in zip(acts, windows) for i, j in w]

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
    tried: list[dict] = []

    def fell(rows: list[dict]) -> bool:
        """The match fell on the last two rows below the best before them."""
        return len(rows) >= 3 and max(r["match"] for r in rows[-2:]) < max(r["match"] for r in rows[:-2])

    per_gate: list[dict] = []
    for k in candidates:
        if fell(per_gate):
            break  # the match fell on the last two gates: larger ones only lose touches
        ladder, noise, peak_med, acts = onset_for(k)
        rows: list[dict] = []
        rejected: list[dict] = []
        for halvings, (onset, why) in enumerate(ladder):
            short = float(np.mean(np.asarray(frames_above(acts, onset)) < 3))
            mf = 2 if spikes and short < 0.1 else 1  # a one-frame contact is a spike where the idle stream has spikes
            several = len(candidates) > 1 or len(ladder) > 1
            score = segmentation_score(build(streams, settings(k, onset, mf)), idle_s) if several else None
            row = {
                "min_taxels": k,
                "onset": onset,
                "onset_rule": why,
                "onset_halvings": halvings,
                "idle_activation_p999": noise,
                "median_touch_peak": peak_med,
                "min_frames": mf,
                "touches_shorter_than_3_frames": short,
                **({"match": 0.0} if score is None else score),
            }
            if rows and row["touches_without_contact"] >= rows[-1]["touches_without_contact"]:
                # a lower onset is taken only for the touches the higher one missed: once halving finds
                # no more of them it only splits, merges or adds contacts, which a search on these
                # touches can rank but not carry to other sittings (docs/CALIBRATION.md)
                rejected.append({**row, "eligible": False})
                break
            rows.append({**row, "eligible": True})
        tried += rows + rejected
        per_gate.append(max(rows, key=lambda r: (r["match"], r["onset"])))
    # ties: the smaller gate, then the higher onset (the rule's own, before any halving)
    best = max((r for r in tried if r["eligible"]), key=lambda r: (r["match"], -r["min_taxels"], r["onset"]))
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
            (
                f"  spatial gate {p.min_taxels}"
                if report["spikes"]
                else "  spatial gate off (no spikes in the idle frames)"
            )
            + f", onset {p.onset:g}: best match with the labelled touches of "
            + ", ".join(
                f"K={r['min_taxels']} onset {r['onset']:g} (match {r['match']:.2f}: {r['touches_one_contact']} one "
                f"contact / {r['touches_without_contact']} none / {r['contacts_outside_touches']} outside)"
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
