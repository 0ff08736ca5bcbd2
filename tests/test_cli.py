import json
import subprocess
import sys

from ado_gym.cli import main
from ado_gym.terrain.courses import COURSE_NAMES


def test_courses_lists_every_course(capsys):
    assert main(["courses"]) == 0
    out = capsys.readouterr().out
    for name in COURSE_NAMES:
        assert name in out


def test_courses_json_is_parseable(capsys):
    assert main(["courses", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [d["name"] for d in data] == list(COURSE_NAMES)


def test_render_course_writes_a_png(tmp_path):
    out = tmp_path / "sub" / "tb.png"
    assert main(["render-course", "testbed", "--out", str(out), "--px-per-m", "20"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_unknown_course_is_a_clear_error(capsys, tmp_path):
    assert main(["render-course", "moon", "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert "unknown course 'moon'" in err and "testbed" in err
    assert not (tmp_path / "x.png").exists()


def test_console_script_help_is_quick_and_does_not_import_heavy_modules():
    code = (
        "import sys; from ado_gym.cli import build_parser; build_parser(); "
        "print(sorted(m for m in ('torch', 'pybullet', 'cv2') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_drive_prints_the_result_and_writes_the_picture(tmp_path, capsys):
    import re

    import cv2

    out = tmp_path / "drive.png"
    assert (
        main(
            [
                "drive",
                "--course",
                "flat",
                "--model",
                "M1",
                "--preset",
                "fast",
                "--perception",
                "privileged",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    m = re.search(
        r"flat with fixed-m1 \(fast planner, seed 0\): (\w+), traversal ([\d.]+) s, "
        r"mean cross-track ([\d.]+) m",
        text,
    )
    assert m, text
    assert m.group(1) == "success" and 0 < float(m.group(2)) < 30 and float(m.group(3)) < 0.2
    picture = cv2.imread(str(out))
    assert picture is not None and picture.shape[2] == 3 and picture.std() > 10
