"""docs/results/dashboard_picture.py: a results folder's page drawn to a PNG in headless Chromium.

The script runs as its README command does (a fresh interpreter on a folder), here on
the hand-built fixture folder; the PNG is decoded and checked for its size and for the
charts' own colours at the top of the page (the headline and outcome-share bars).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import dashboard_fixtures as fx
import numpy as np
import pytest
from PIL import Image

pytestmark = pytest.mark.browser

SCRIPT = Path(__file__).resolve().parents[2] / "docs" / "results" / "dashboard_picture.py"
#: the page's colours of a collision and of a safe stop (dashboards/dashboard.js)
COLLISION_RGB = (0xD6, 0x27, 0x28)
SAFE_STOP_RGB = (0x2C, 0xA0, 0x2C)


def run_script(*args: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(SCRIPT), *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
    )


def pixels_of(img: np.ndarray, rgb: tuple[int, int, int]) -> int:
    return int(np.all(img == np.array(rgb, dtype=img.dtype), axis=-1).sum())


def test_draws_the_top_of_the_fixture_page(tmp_path: Path) -> None:
    batch = fx.write_batch(tmp_path / "results")
    out = tmp_path / "picture.png"
    proc = run_script(batch.path, out, "--width", 1100, "--height", 1300)
    assert proc.returncode == 0, proc.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with Image.open(out) as im:
        assert im.size == (1100, 1300)
        img = np.asarray(im.convert("RGB"))
    colours = np.unique(img.reshape(-1, 3), axis=0)
    assert len(colours) > 200, f"only {len(colours)} distinct colours: a blank page?"
    # the fixture has collisions and safe stops (dashboard_fixtures._outcome): the
    # headline's bars, drawn at the top, fill solid areas of their colours
    assert pixels_of(img, COLLISION_RGB) > 2000
    assert pixels_of(img, SAFE_STOP_RGB) > 2000
    # a white page with a few marks would pass the counts above only by chance: most
    # of the picture is the page's white background, not all of it
    white = pixels_of(img, (255, 255, 255)) / (img.shape[0] * img.shape[1])
    assert 0.3 < white < 0.98
    assert not list(tmp_path.glob("*.tmp"))


def test_a_folder_without_runs_writes_no_picture(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    out = tmp_path / "picture.png"
    proc = run_script(tmp_path / "empty", out)
    assert proc.returncode != 0
    assert "runs.csv" in proc.stderr
    assert not out.exists()


def test_a_size_out_of_range_is_refused_by_name(tmp_path: Path) -> None:
    batch = fx.write_batch(tmp_path / "results", traces=[])
    out = tmp_path / "picture.png"
    proc = run_script(batch.path, out, "--height", 50)
    assert proc.returncode == 2
    assert "height must be in 200..10000" in proc.stderr
    assert not out.exists()
