import subprocess
import sys

import numpy as np
import pytest

from spacp.cli import main
from spacp.datasets import load_aligned


def test_help_lists_commands(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "route" in out and "extract-frames" in out


def test_console_script_runs():
    out = subprocess.run([sys.executable, "-m", "spacp", "--version"], capture_output=True,
                         text=True, check=True)
    assert out.stdout.startswith("spacp ")


def test_route_writes_aligned_folders_and_resumes(tmp_path, capsys):
    args = ["route", "--out", str(tmp_path), "--n-frames", "5", "--size", "32x56",
            "--conditions", "summer", "winter", "--quiet"]
    assert main(args) == 0
    data = load_aligned({c: tmp_path / c for c in ("summer", "winter")})
    assert data.n_frames == 5 and data.image_shape == (32, 56, 3)
    assert (tmp_path / "montage.png").is_file()
    before = np.asarray(data["winter"])
    (tmp_path / "winter" / "00003.png").unlink()  # an interrupted run
    capsys.readouterr()
    assert main(args) == 0
    assert "wrote 1 frames (9 already there)" in capsys.readouterr().out
    np.testing.assert_array_equal(np.asarray(data["winter"]), before)


def test_bad_input_gives_a_clear_message(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["route", "--size", "huge"])
    assert "HEIGHTxWIDTH" in capsys.readouterr().err
    assert main(["extract-frames", str(tmp_path / "missing.avi"), str(tmp_path)]) == 2
    assert "does not exist" in capsys.readouterr().err
