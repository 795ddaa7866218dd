"""plot_result draws Figures 3 and 4 to a PNG of the asked size (or PDF, SVG by the extension), atomically,
without pyplot, with the disturbance windows and the completion in the legend."""

from __future__ import annotations

import os
import struct
import sys

import pytest

from mmsim.errors import MmsimError, UsageError
from mmsim.paths import Line
from mmsim.output.plotting import FIGSIZE_IN, figure, plot_result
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


@pytest.mark.parametrize("ext, magic", [(".pdf", b"%PDF"), (".svg", b"<?xml"), (".PNG", b"\x89PNG")])
def test_the_extension_decides_the_format(tmp_path, run, ext, magic):
    result, sc = run
    out = str(tmp_path / f"fig{ext}")
    plot_result(result, sc, out, dpi=30)
    with open(out, "rb") as f:
        assert f.read(len(magic)) == magic


def test_other_extensions_are_usage_errors(tmp_path, run):
    result, sc = run
    for name in ("fig.jpg", "fig", "fig.png.txt"):
        with pytest.raises(UsageError, match=r"\.png, \.pdf or \.svg"):
            plot_result(result, sc, str(tmp_path / name))
    assert list(tmp_path.iterdir()) == []


def test_legend_names_the_windows_and_the_completion(run):
    result, sc = run
    fig = figure(result, sc, dpi=30)
    figure3, tracking = fig.axes[0], fig.axes[1]
    names = [t.get_text() for t in tracking.get_legend().get_texts()]
    assert "base hold (disturbance)" in names
    assert not result.completed  # 3 s: the path is not done, so no completion line
    colours = {line.get_label(): line.get_color() for line in figure3.get_lines()}
    assert colours["planned base path (base reference)"] != colours["base (actual)"]


def test_completion_is_in_the_legend():
    sc = Scenario(name="short", source="", path=Line((0.55, -0.15, 0.95), (0.9, -0.15, 0.95)), duration=8.0)
    result = Runner(sc, controller="guarded").run()
    assert result.completed
    names = [t.get_text() for t in figure(result, sc, dpi=30).axes[1].get_legend().get_texts()]
    assert f"path completed ({result.completed_at:.1f} s)" in names


LINE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "scenarios", "line.toml")
WITHOUT_MATPLOTLIB = "import sys; sys.modules['matplotlib'] = None; from mmsim.cli import main; sys.exit(main())"


def test_cli_plot_with_another_extension_exits_2_before_the_run(tmp_path, capsys):
    from mmsim.cli import main

    summary = tmp_path / "s.json"
    assert main(["run", LINE, "--plot", str(tmp_path / "fig.jpg"), "--summary", str(summary)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mmsim: --plot ") and ".png, .pdf or .svg" in err
    assert list(tmp_path.iterdir()) == []  # nothing ran, nothing written


def test_cli_plot_without_matplotlib_exits_2_before_the_run(tmp_path):
    import subprocess

    summary, fig = tmp_path / "s.json", tmp_path / "fig.png"
    proc = subprocess.run([sys.executable, "-c", WITHOUT_MATPLOTLIB, "run", LINE, "--plot", str(fig),
                           "--summary", str(summary)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "needs matplotlib" in proc.stderr and "pip install" in proc.stderr
    assert not summary.exists() and not fig.exists()
