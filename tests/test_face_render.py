import cv2
import numpy as np
import pytest

from face_renderer import render
from face_renderer.expressions import EXPRESSIONS, FaceCode
from perception.errors import ConfigError

OPEN = 0x70  # eyelids wide open


def lit_mask(img: np.ndarray) -> np.ndarray:
    """Pixels drawn in (nearly) the lit-LED red."""
    return np.abs(img.astype(int) - render.LED_ON).sum(axis=2) < 60


@pytest.mark.parametrize("name", list(EXPRESSIONS))
def test_every_expression_renders_an_rgb_face_with_lit_leds(name):
    img = render.render_face(name, 256)
    assert img.shape == (256, 256, 3) and img.dtype == np.uint8
    assert lit_mask(img).sum() > 200
    png = render.render_png(name, 256)
    decoded = cv2.cvtColor(cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    assert np.array_equal(decoded, img)


def test_different_expressions_give_different_images():
    images = {n: render.render_face(n, 128).tobytes() for n in EXPRESSIONS}
    assert len(set(images.values())) == len(images)
    pngs = {render.render_png(n, 128) for n in EXPRESSIONS}
    assert len(pngs) == len(EXPRESSIONS)


def test_same_code_gives_identical_bytes_even_after_the_caches_are_dropped():
    code = EXPRESSIONS["dis"].code
    first, first_png = render.render_face(code, 200).copy(), render.render_png(code, 200)
    render.clear_caches()
    again = render.render_face(FaceCode(code.leb, code.reb, code.mou, code.eli), 200)
    assert again.tobytes() == first.tobytes()
    assert render.render_png("leb=08,reb=01,mou=1A,eli=38", 200) == first_png


def test_rendered_faces_are_read_only_so_the_cache_cannot_be_corrupted():
    img = render.render_face("hap")
    with pytest.raises(ValueError):
        img[0, 0] = 0


@pytest.mark.parametrize("size", [64, 65, 100, 257, 512])
def test_any_size_from_64_px(size):
    img = render.render_face("sur", size)
    assert img.shape == (size, size, 3)
    assert lit_mask(img).any()


@pytest.mark.parametrize("size", [63, 0, -5, 5000, 2.5, "256"])
def test_bad_sizes_are_rejected(size):
    with pytest.raises(ConfigError, match="size"):
        render.render_face("hap", size)


def _box(mask):
    ys, xs = np.nonzero(mask)
    return xs.min(), xs.max(), ys.min(), ys.max()


def test_m08_lights_only_the_mouth_centre_bar():
    # docs/icub.md 4.5: centre bar x 189-319, y 376-392 in the 512 px texture
    img = render.render_face(FaceCode(0, 0, 0x08, OPEN), 512)
    lit = lit_mask(img)
    x0, x1, y0, y1 = _box(lit)
    assert 185 <= x0 and x1 <= 323 and 372 <= y0 and y1 <= 396
    assert x1 - x0 > 100  # a long bar, not a dot
    assert lit[384, 254]


def test_eyebrow_bits_light_their_bar_on_the_documented_side():
    # The robot's left eyebrow (L) is on the right of the image.
    left = lit_mask(render.render_face(FaceCode(0x01, 0, 0, OPEN), 512))
    x0, x1, y0, y1 = _box(left)
    assert x0 >= 296 and x1 <= 458 and 140 <= y0 and y1 <= 190
    assert left[178, 310] and left[154, 444]  # inner end low, outer end high: the frown bar
    right = lit_mask(render.render_face(FaceCode(0, 0x08, 0, OPEN), 512))
    x0, x1, y0, y1 = _box(right)
    assert x0 >= 48 and x1 <= 210 and 68 <= y0 and y1 <= 100  # top bar, raised
    assert right[80, 129]


def test_mouth_corner_dots_and_outline():
    up = lit_mask(render.render_face(FaceCode(0, 0, 0x01, OPEN), 512))
    assert up[366, 176] and up[366, 332] and not up[403, 176]
    low = lit_mask(render.render_face(FaceCode(0, 0, 0x20, OPEN), 512))
    assert low[403, 176] and low[403, 332] and not low[366, 176]
    outline = lit_mask(render.render_face(FaceCode(0, 0, 0x04, OPEN), 512))
    x0, x1, y0, y1 = _box(outline)
    assert 160 <= x0 and x1 <= 347 and 351 <= y0 and y1 <= 417  # x 169-338, y 360-408
    assert not outline[384, 254]  # open in the middle


def test_bits_without_leds_light_nothing_and_unlit_leds_stay_faintly_visible():
    blank = render.render_face(FaceCode(0, 0, 0, OPEN), 256)
    assert not lit_mask(blank).any()
    assert np.array_equal(render.render_face(FaceCode(0xF0, 0xF0, 0xC0, OPEN), 256), blank)
    # an unlit LED differs from the bare face cover, but only faintly
    big = render.render_face(FaceCode(0, 0, 0, OPEN), 512)
    off, cover = big[384, 254].astype(int), big[440, 254].astype(int)
    assert 0 < np.abs(off - cover).sum() < 60


def test_eyelid_value_only_changes_the_eyes_and_closes_them():
    open_ = render.render_face(FaceCode(2, 2, 8, 0x70), 512).astype(int)
    half = render.render_face(FaceCode(2, 2, 8, 0x38), 512).astype(int)
    changed = np.abs(open_ - half).sum(axis=2) > 0
    ys, xs = np.nonzero(changed)
    assert changed.any()
    # every changed pixel lies within an eye (centres (129, 252), (377, 252), radius ~46)
    d = np.minimum(np.hypot(xs - 129, ys - 252), np.hypot(xs - 377, ys - 252))
    assert d.max() <= 50
    # near the top of the eye: dark eyeball when open, lid colour when half closed
    assert open_[215, 129].sum() < 200 and half[215, 129].sum() > 500


def test_contact_sheet_holds_every_expression():
    sheet = render.contact_sheet(size=96, columns=3)
    assert sheet.dtype == np.uint8 and sheet.shape[1] == 3 * (96 + 2 * 4)
    # each face is pasted unchanged
    n_found = 0
    for e in EXPRESSIONS.values():
        face = render.render_face(e.code, 96)
        res = cv2.matchTemplate(sheet, face, cv2.TM_SQDIFF)
        y, x = np.unravel_index(np.argmin(res), res.shape)
        n_found += np.array_equal(sheet[y : y + 96, x : x + 96], face)
    assert n_found == len(EXPRESSIONS)
    with pytest.raises(ConfigError):
        render.contact_sheet([], size=96)


def test_face_cache_is_bounded_in_bytes_and_still_returns_the_right_faces():
    one = render.render_face("hap", 64).nbytes
    cache = render._ImageCache(max_bytes=2 * one)
    names = ["hap", "sad", "ang", "hap"]
    for name in names:
        code = EXPRESSIONS[name].code
        assert np.array_equal(cache.get(code, 64), render.render_face(code, 64))
        assert cache._bytes <= 2 * one and len(cache._items) <= 2
    huge = render._ImageCache(max_bytes=one - 1)  # an image larger than the budget is not kept
    huge.get(EXPRESSIONS["hap"].code, 64)
    assert not huge._items
