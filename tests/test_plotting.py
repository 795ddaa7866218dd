"""plot_result draws Figures 3 and 4 to a PNG of the asked size, atomically, without pyplot."""

from __future__ import annotations

import os
import struct
import sys

import pytest

from mmsim.errors import MmsimError
from mmsim.paths import Line
from mmsim.output.plotting import FIGSIZE_IN, plot_result
from mmsim.sim.runner import Runner
from mmsim.scenario.types import BaseHold, Obstacle, Scenario


def png_size(path: str) -> tuple[int, int]:
    """(width, height) [pixels] from the PNG signature and IHDR chunk."""
    with open(path, "rb") as f:
        head = f.read(24)
    assert head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR", "not a PNG"
    return struct.unpack(">II", head[16:24])


@pytest.fixture(scope="module")
def run():
    sc = Scenario(name="plot_line", source="", path=Line((0.55, -0.15, 0.95), (6.0, 1.0, 0.95)), duration=3.0,
                  disturbances=(BaseHold(1.0, 1.5),), obstacles=(Obstacle("crate", (3.0, 2.0, 0.3), (0.2, 0.3, 0.3), 0.4),))
    return Runner(sc, controller="paper").run(), sc


@pytest.mark.parametrize("dpi", [40, 80])
def test_png_has_the_figure_size(tmp_path, run, dpi):
    result, sc = run
    out = str(tmp_path / "fig.png")
    assert plot_result(result, sc, out, dpi=dpi) == out
    assert os.path.getsize(out) > 10_000
    assert png_size(out) == (round(FIGSIZE_IN[0] * dpi), round(FIGSIZE_IN[1] * dpi))


def test_write_replaces_atomically(tmp_path, run):
    result, sc = run
    out = tmp_path / "fig.png"
    out.write_bytes(b"old")
    plot_result(result, sc, str(out), dpi=30)
    assert png_size(str(out)) == (round(FIGSIZE_IN[0] * 30), round(FIGSIZE_IN[1] * 30))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig.png"], "no temporary file left behind"


def test_does_not_touch_pyplot(tmp_path, run):
    result, sc = run
    before = sys.modules.get("matplotlib.pyplot")
    plot_result(result, sc, str(tmp_path / "fig.png"), dpi=30)
    assert sys.modules.get("matplotlib.pyplot") is before


def test_missing_matplotlib_is_a_clear_error(tmp_path, run, monkeypatch):
    result, sc = run
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)  # makes the import fail
    with pytest.raises(MmsimError, match=r"needs matplotlib: pip install 'mmsim-xr4000\[plot\]'"):
        plot_result(result, sc, str(tmp_path / "fig.png"))
    assert not (tmp_path / "fig.png").exists()
