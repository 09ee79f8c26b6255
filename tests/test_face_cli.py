from pathlib import Path

import cv2
import numpy as np
import pytest

from face_renderer.expressions import EXPRESSIONS
from face_renderer.render import render_face

from tests.fixtures.cli import cli

ROOT = Path(__file__).resolve().parents[1]


def run(*args, cwd):
    return cli("face", *args, cwd=cwd)


def read_rgb(path):
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert img is not None, f"{path} is not a readable image"
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def test_emotion_to_png_matches_the_renderer_and_prints_robot_commands(tmp_path):
    r = run("--emotion", "disgust", "--out", "face.png", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert np.array_equal(read_rgb(tmp_path / "face.png"), render_face("disgust", 256))
    assert "set raw L08; set raw R01; set raw M1A; set raw S38" in r.stdout


def test_code_and_expression_with_size(tmp_path):
    r = run("--code", "leb=04,reb=01,mou=38,eli=38", "--size", "96", "--out", "code.png", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert np.array_equal(read_rgb(tmp_path / "code.png"), render_face("cun", 96))
    assert "set all cun" in r.stdout
    mapping = tmp_path / "map.json"
    mapping.write_text('{"hard": "anger", "soft": "happiness", "caress": "shyness", "pinch": "disgust"}')
    r = run("--touch", "hard", "--emotion-mapping", str(mapping), "--out", "touch.png", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert np.array_equal(read_rgb(tmp_path / "touch.png"), render_face("anger", 256))
    r = run("--expression", "hap", "--out", "hap.png", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    # same code, same bytes, across processes
    assert (tmp_path / "hap.png").read_bytes() == run_bytes(tmp_path, "--emotion", "happiness")


def run_bytes(tmp_path, *args):
    out = tmp_path / "again.png"
    r = run(*args, "--out", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    return out.read_bytes()


def test_all_writes_a_contact_sheet_of_every_expression(tmp_path):
    r = run("--all", "--size", "80", "--out", "sheet.png", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    sheet = read_rgb(tmp_path / "sheet.png")
    for e in EXPRESSIONS.values():
        face = render_face(e.code, 80)
        res = cv2.matchTemplate(sheet, face, cv2.TM_SQDIFF)
        y, x = np.unravel_index(np.argmin(res), res.shape)
        assert np.array_equal(sheet[y : y + 80, x : x + 80], face), e.name


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--emotion", "joy"], "unknown emotion 'joy'"),
        (["--code", "leb=04,reb=01,mou=38"], "missing eli"),
        (["--size", "10", "--emotion", "anger"], "out of range"),
        (["--emotion", "anger", "--code", "L01,R01,M38,S70"], "only one of"),
        ([], "say which face"),
        (["--expression", "hap", "--out", "no/such/dir/f.png"], "file not found"),
        (["--touch", "caress", "--emotion-mapping", "hard=happiness"], "no emotion for touch soft"),
    ],
)
def test_bad_arguments_give_one_line_error_and_nonzero_exit(tmp_path, args, needle):
    r = run(*args, cwd=tmp_path)
    assert r.returncode != 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert "Traceback" not in r.stderr
    assert not list(tmp_path.glob("*.png"))
