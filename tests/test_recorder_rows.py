"""The recorder's prebuilt Rerun rows are the SDK's own rows (descriptors, Arrow types, values)."""

import numpy as np
import pytest
import rerun as rr

from recorder import rerun_rows as R


def rows_equal(mine, sdk):
    return R.same_rows(mine, R.sdk_rows(sdk))


@pytest.mark.parametrize("x", [0.0, 0.25, -1.5, 1e-300, float("nan"), float("inf")])
def test_scalars(x):
    assert R._scalars(x) and rows_equal(R._scalars(x), rr.Scalars(x))


@pytest.mark.parametrize("level", [rr.TextLogLevel.INFO, rr.TextLogLevel.WARN, rr.TextLogLevel.ERROR])
def test_text_log(level):
    text = "trial 3: decided caress (p=0.93, 4 contacts); instructed caress: correct ✓"
    assert rows_equal(R._text(text, level), rr.TextLog(text, level=level))


@pytest.mark.parametrize(
    "args",
    [
        (0.1, -0.2, (1, 2, 3), -5.0, "#3", False),
        (123.456789, 0.0, (80, 220, 255), -6.0, "#12 p=0.50 d=1.20s", True),
        (-3.0, 1e6, (0, 0, 0), 2.5, "", False),
    ],
)
def test_points(args):
    x, y, color, radius, label, show = args
    assert rows_equal(
        R._points(*args), rr.Points2D([[x, y]], colors=color, radii=radius, labels=[label], show_labels=show)
    )


@pytest.mark.parametrize("n", [1, 37])
def test_line_strips(n):
    rng = np.random.default_rng(n)
    points = rng.normal(size=(n, 2, 2))
    colors = tuple((int(i) % 256, 20, 200) for i in range(n))
    radii = tuple(float(r) for r in rng.uniform(0.01, 1.0, n))
    labels = tuple(f"hard {i / n:.2f}" if i % 3 else "" for i in range(n))
    assert rows_equal(
        R._strips(points, colors, radii, labels, True),
        rr.LineStrips2D(list(points), colors=list(colors), radii=list(radii), labels=list(labels), show_labels=True),
    )


def test_encoded_image():
    png = bytes(range(256)) * 40
    assert rows_equal(R._image(png, "image/png"), rr.EncodedImage(contents=png, media_type="image/png"))


def test_a_builder_that_differs_from_the_sdk_falls_back_to_it():
    wrong = R.Checked(lambda x: R._scalars(x + 1.0), lambda x: rr.Scalars(x))
    first, later = wrong(0.5), wrong(0.75)
    assert wrong.ok is False
    assert rows_equal(first, rr.Scalars(0.5)) and rows_equal(later, rr.Scalars(0.75))


def test_any_values_equal_the_sdk_for_every_value_kind():
    # unique names: the SDK fixes each name's type process-wide at its first use
    values = [
        dict(
            rows_t_part="left_forearm",
            rows_t_index=3,
            rows_t_p=0.5,
            rows_t_flag=False,
            rows_t_cmds=["set mou sur", "set leb neu"],
        ),
        dict(
            rows_t_part="torso", rows_t_index=-7, rows_t_p=float("inf"), rows_t_flag=True, rows_t_cmds=["set all hap"]
        ),
        dict(rows_t_part="", rows_t_index=2**40, rows_t_p=-0.0, rows_t_flag=True, rows_t_cmds=[]),
    ]
    for kw in values:
        expected = R.sdk_rows(rr.AnyValues(**kw))  # (the first round also registers the names' types)
        assert R.same_rows(R.any_values(**kw), expected), kw
    assert R._ANY[("rows_t_p", float)] is not None and R._ANY[("rows_t_cmds", list)] is not None


def test_any_values_of_a_changed_type_go_through_the_sdk():
    first = R.any_values(rows_t_mixed=True)
    assert R.same_rows(first, R.sdk_rows(rr.AnyValues(rows_t_mixed=True)))
    with pytest.warns(Warning):  # the SDK's own verdict on a name changing type: warned and left out
        mixed = R.any_values(rows_t_mixed="unknown")
    assert mixed == [] and R._ANY[("rows_t_mixed", str)] is None
    assert R.any_values(rows_t_none=None) == R.sdk_rows(rr.AnyValues(rows_t_none=None)) == []
