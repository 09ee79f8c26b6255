import numpy as np
import pytest

from perception.constants import SKIN_PART_SIZES, THERMAL_PAD_OFFSETS, TRIANGLE_SIZE
from perception.errors import ConfigError
from perception.layout import taxel_layout


@pytest.mark.parametrize("part", list(SKIN_PART_SIZES))
def test_layout_matches_port_length_and_excludes_thermal_pads(part):
    layout = taxel_layout(part)
    assert layout.size == SKIN_PART_SIZES[part]
    assert not np.any(layout.taxel & layout.thermal)
    assert layout.n_taxels > 0
    # every neighbour pair joins two pressure taxels, listed once
    assert np.all(layout.taxel[layout.neighbours].all(axis=1))
    assert np.all(layout.neighbours[:, 0] < layout.neighbours[:, 1])


@pytest.mark.parametrize("part", ["left_upper_arm", "left_forearm", "torso"])
def test_triangle_parts_have_thermal_pads_at_offsets_6_and_10(part):
    layout = taxel_layout(part)
    present = np.unique(layout.triangle[layout.taxel])
    for off in THERMAL_PAD_OFFSETS:
        assert layout.thermal[present * TRIANGLE_SIZE + off].all()
    # 10 pressure taxels per present triangle, distinct positions
    assert layout.n_taxels == 10 * len(present)
    pos = layout.positions[layout.taxel]
    assert len(np.unique(np.round(pos, 3), axis=0)) == len(pos)


def test_right_parts_mirror_left():
    left, right = taxel_layout("left_upper_arm"), taxel_layout("right_upper_arm")
    np.testing.assert_allclose(right.positions[:, 0], -left.positions[:, 0])


def test_unknown_part_is_a_clear_error():
    with pytest.raises(ConfigError, match="unknown skin part"):
        taxel_layout("left_tail")
