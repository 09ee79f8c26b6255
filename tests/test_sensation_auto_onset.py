"""``--sensation auto``'s onset where the idle frames cannot measure it (docs/CALIBRATION.md,
"--sensation auto"): on arrays whose frames outside the labelled touches reach the touches' own
level (spikes, hot taxels, touch tails), twice the idle activation's 99.9th percentile is above the
touches, the rule's onset is bounded by half the median touch peak, and light touches (soft, caress)
get no contact: with the gate chosen by the contact match that left about half of a realistic
array's touches without contact (``both`` in order at 0.9 fell from 47.4 to 27.0 % on the
realistic arrays). The onset is then halved while that finds touches the higher one missed, and
the contact match decides among those onsets."""

import pytest

from fixtures.realistic_array import ArraySpec, write_realistic_recordings
from sessions.analysis.evaluation.sensation_search import choose_sensation
from sessions.sources.recorded import read_recordings


@pytest.mark.parametrize("seed", [2, 4])
def test_auto_finds_the_light_touches_the_rules_onset_misses(tmp_path, seed):
    files = write_realistic_recordings(tmp_path, 2, 1, spec=ArraySpec(10, 12), touches_per_class=4, seed=seed)
    params, report = choose_sensation(read_recordings(files))
    rows = report["gate_candidates"]
    chosen = report["chosen_gate"]
    # the previous rule: each gate at the rule's own onset, the best contact match
    rule = max((r for r in rows if r["onset_halvings"] == 0), key=lambda r: (r["match"], -r["min_taxels"]))
    touches = 2 * 4 * 4
    assert rule["touches_without_contact"] >= touches // 4  # the regression, reproduced on this array
    assert chosen["touches_without_contact"] * 2 <= rule["touches_without_contact"]
    assert chosen["touches_one_contact"] > rule["touches_one_contact"]
    assert chosen["match"] > rule["match"]
    assert params.onset == chosen["onset"] < rule["onset"]
    # every lower onset was tried only while it found missed touches; the last one tried did not
    for k in {r["min_taxels"] for r in rows}:
        ladder = [r for r in rows if r["min_taxels"] == k]
        taken = [r for r in ladder if r["eligible"]]
        assert all(b["touches_without_contact"] < a["touches_without_contact"] for a, b in zip(taken, taken[1:]))
