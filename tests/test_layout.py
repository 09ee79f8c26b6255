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


def _layouts_in_the_repo():
    """(name, positions float64, neighbour distance) of every layout the product builds or registers:
    the iCub parts (their pressure taxels, and every slot), the EPI array, grids as the tests and
    the import register them (at, just above and just below a pitch or diagonal) and the
    grid-touch-dev recording's grid when the shared data is there."""
    from perception.layout import grid_positions
    from sessions.sources.formats.epi_touch import EPI_POSITIONS
    from sessions.sources.formats.layout_naming import neighbour_distance
    from tests.fixtures.shared_data import shared_data

    for part in SKIN_PART_SIZES:
        lay = taxel_layout(part)
        yield part, np.asarray(lay.positions, np.float64)[lay.taxel], lay.neighbour_distance
        yield f"{part}/all", np.asarray(lay.positions, np.float64), lay.neighbour_distance
    yield "epi", np.asarray(EPI_POSITIONS, np.float64), 45.0
    yield "epi/float32", np.asarray(EPI_POSITIONS, np.float32).astype(np.float64), 45.0
    for rows, cols, pitch in [(4, 4, 10.0), (5, 5, 5.0), (16, 16, 5.0), (19, 27, 10.0), (7, 9, 1 / 3), (10, 10, 0.7)]:
        grid = grid_positions(rows, cols, pitch)
        diagonal = pitch * np.sqrt(2)
        for nd in (pitch, np.nextafter(pitch, np.inf), np.nextafter(pitch, 0), 1.2 * pitch, diagonal, 7.5, 10.5, 15.0):
            yield f"grid {rows}x{cols} at {pitch}, {nd}", grid, float(nd)
        yield f"grid {rows}x{cols}", grid, neighbour_distance(grid)
    path = shared_data("grid-touch-dev") / "sitting0.npz"
    if path.exists():
        pos = np.load(path)["positions"].astype(np.float64)
        yield "grid-touch-dev", pos, neighbour_distance(pos)
    rng = np.random.default_rng(0)
    for t in range(30):  # ties (integer positions), duplicates, a bound that is exactly a pair's distance
        pos = rng.uniform(-50, 50, (int(rng.integers(2, 200)), 2))
        pos = np.round(pos) if t % 2 else pos
        pos[: len(pos) // 4] = pos[len(pos) // 4 : 2 * (len(pos) // 4)]
        yield f"random {t}", pos, float(np.hypot(*(pos[0] - pos[-1]))) if t % 3 else 5.0


def test_neighbour_search_is_the_k_d_tree_s_to_the_bit():
    """perception.layout finds nearest distances and neighbour pairs with numpy (scipy.spatial costs
    every process ~0.5 s to import); on every layout in the repo, and on boundary cases, the results
    are scipy's ``cKDTree`` ones bit for bit (what the pitch, a contact's area and the segmenter's
    neighbours were computed from before)."""
    from scipy.spatial import cKDTree

    from perception.layout import _nearest_distances, _pairs_closer_than, taxel_pitch

    for name, pos, nd in _layouts_in_the_repo():
        tree = cKDTree(pos)
        for k in sorted({2, min(len(pos), 8)}):
            assert _nearest_distances(pos, k).tobytes() == tree.query(pos, k=k)[0].tobytes(), (name, k)
        pairs = tree.query_pairs(np.nextafter(nd, 0.0), output_type="ndarray")
        pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))] if len(pairs) else np.zeros((0, 2), np.int64)
        i, j = _pairs_closer_than(pos, nd)
        assert np.array_equal(np.stack([i, j], -1), pairs) and i.dtype == np.int64, name
        d = tree.query(pos, k=2)[0][:, 1]
        assert taxel_pitch(pos) == (float(np.median(d)) or 1.0), name
    for part in SKIN_PART_SIZES:
        lay = taxel_layout(part)
        dist = cKDTree(pos := np.asarray(lay.positions, np.float64)[lay.taxel]).query(pos, k=8)[0]
        assert lay.pitch == float(np.median([row[row > 0][0] for row in dist])), part
