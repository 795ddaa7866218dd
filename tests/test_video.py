"""`mmsim run --video`: the file decodes with the right number of frames and size, shows the task, is checked
before the run (exit 2, one line, nothing written), and nothing is rendered unless asked."""

from __future__ import annotations

import importlib.util
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mmsim.cli import main
from mmsim.output.frames import Recorders
from mmsim.output.video import VideoRecorder, VideoSettings, gl
from mmsim.output.video import scene as marks
from mmsim.scenario.loader import load_scenario, with_overrides
from mmsim.sim.runner import Runner

ROOT = Path(__file__).resolve().parent.parent
U_TURN = str(ROOT / "scenarios" / "u_turn.toml")


def _renders() -> bool:
    try:
        gl.choose_backend()
        return True
    except Exception:
        return False


needs_gl = pytest.mark.skipif(not _renders(), reason="no OpenGL backend renders offscreen here")
needs_pillow = pytest.mark.skipif(importlib.util.find_spec("PIL") is None, reason="Pillow is not installed (extra `video`)")


def _run(tmp_path, out: str, *flags: str) -> int:
    return main(["run", U_TURN, "--duration", "2", "--quiet", "--video", str(tmp_path / out), *flags])


def _path_pixels(rgb: np.ndarray) -> int:
    """Yellow pixels, the gripper path's colour, in a frame (H.264 blurs colours: a wide tolerance)."""
    r, g, b = (rgb[..., i].astype(int) for i in range(3))
    return int(np.sum((r > 150) & (g > 120) & (b < 110)))


@needs_gl
@needs_pillow
def test_mp4_has_the_frames_and_the_size_asked_for(tmp_path):
    av = pytest.importorskip("av")
    assert _run(tmp_path, "u.mp4", "--video-fps", "10", "--video-size", "320x180") == 1  # 2 s: path not finished
    with av.open(str(tmp_path / "u.mp4")) as container:
        stream = container.streams.video[0]
        assert stream.average_rate == 10
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    assert len(frames) == 20  # ticks at 0 .. 1.99 s, a frame every 0.1 s
    assert frames[0].shape == (180, 320, 3)
    assert _path_pixels(frames[-1]) > 100  # the gripper path is drawn (a 3 px line across a third of the frame)
    assert frames[0].std() > 10  # a picture, not a blank frame
    assert list(tmp_path.iterdir()) == [tmp_path / "u.mp4"]  # no temporary file left


@needs_gl
@needs_pillow
def test_gif_frames_follow_the_simulated_time_and_the_speed(tmp_path):
    from PIL import Image

    assert _run(tmp_path, "u.gif", "--video-fps", "10", "--video-size", "160x90", "--video-speed", "2") == 1
    with Image.open(tmp_path / "u.gif") as gif:
        assert gif.size == (160, 90) and gif.n_frames == 10  # 2 s simulated, 2x: 1 s of video at 10 fps
        durations = []
        for k in range(gif.n_frames):
            gif.seek(k)
            durations.append(gif.info["duration"])
        assert sum(durations) == 1000
        assert gif.info.get("loop") == 0


@needs_gl
@needs_pillow
def test_video_beside_a_recording_and_after_a_failure(tmp_path):
    """A video and another recorder share the run; a run that fails keeps the frames recorded until then."""

    class Boom:
        def begin(self, context):
            pass

        def frame(self, frame):
            if frame.t >= 0.5:
                raise RuntimeError("boom")

        def end(self):
            pass

    sc = with_overrides(load_scenario(U_TURN), duration=2.0)
    video = VideoRecorder(VideoSettings(str(tmp_path / "f.gif"), fps=10, width=64, height=48))
    with pytest.raises(RuntimeError, match="boom"):
        Runner(sc, recorder=Recorders(video, Boom())).run()
    from PIL import Image

    with Image.open(tmp_path / "f.gif") as gif:
        assert gif.n_frames == video.frames == 6  # 0.0 .. 0.5 s


@pytest.mark.parametrize("flags, words", [
    (["--video", "{tmp}/u.avi"], "is .mp4 or .gif"),
    (["--video", "{tmp}/u.mp4", "--video-size", "321x180"], "must be even"),
    (["--video", "{tmp}/u.gif", "--video-fps", "60"], "at most 50"),
    (["--video", "{tmp}/missing/u.mp4"], "does not exist"),
    (["--video-fps", "10"], "needs --video"),
    (["--video", "{tmp}/u.mp4", "--video-size", "big"], "not WIDTHxHEIGHT"),
    (["--video", "{tmp}/u.gif", "--video-size", "1920x1080"], "or write .mp4"),  # 70 s x 30 fps: 4.4 GB
])
def test_bad_video_input_exits_2_with_one_line_before_the_run(tmp_path, capsys, monkeypatch, flags, words):
    monkeypatch.setattr(Runner, "run", lambda self, *a: pytest.fail("the run started"))
    args = [f.replace("{tmp}", str(tmp_path)) for f in flags]
    with pytest.raises(SystemExit) if "big" in flags else _no_exit() as caught:
        status = main(["run", U_TURN, "--quiet", *args])
    status = caught.value.code if isinstance(caught, pytest.ExceptionInfo) else status
    err = capsys.readouterr().err
    assert status == 2 and words in err and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []


class _no_exit:
    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False


@needs_pillow
def test_a_missing_package_or_no_opengl_is_exit_2_naming_the_fix(tmp_path, capsys, monkeypatch):
    from mmsim.output.video import writers

    monkeypatch.setattr(Runner, "run", lambda self, *a: pytest.fail("the run started"))
    real = writers.importlib.util.find_spec
    monkeypatch.setattr(writers.importlib.util, "find_spec", lambda name, *a: None if name == "av" else real(name, *a))
    assert main(["run", U_TURN, "--video", str(tmp_path / "u.mp4")]) == 2
    err = capsys.readouterr().err
    assert "--video" in err and "PyAV" in err and "pip install 'mmsim-xr4000[video]'" in err and err.count("\n") == 1
    monkeypatch.undo()

    monkeypatch.setattr(Runner, "run", lambda self, *a: pytest.fail("the run started"))
    monkeypatch.setattr(gl, "_probe", lambda backend: f"{backend} is broken")
    gl.choose_backend.cache_clear()
    try:
        assert main(["run", U_TURN, "--video", str(tmp_path / "u.gif")]) == 2
    finally:
        gl.choose_backend.cache_clear()
    err = capsys.readouterr().err
    assert "cannot render offscreen" in err and "egl is broken" in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_backend_candidates(monkeypatch):
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    assert gl.candidates() == ("egl", "osmesa")
    monkeypatch.setenv("DISPLAY", ":0")
    assert gl.candidates()[0] == "glfw"
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    assert gl.candidates() == ("osmesa",)  # the user's choice, and only it


def test_nothing_is_rendered_unless_asked():
    code = ("import sys; from mmsim.cli import main; "
            f"main(['run', {U_TURN!r}, '--duration', '0.3', '--quiet']); "
            "print(sorted(m for m in ('mmsim.output.video', 'av', 'PIL', 'OpenGL') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.stdout.strip().splitlines()[-1] == "[]", done.stderr


def test_the_camera_frames_the_task():
    """Every corner of the box around the path and the robot is in the picture, and the picture is filled."""
    sc = load_scenario(U_TURN)
    path = sc.path.sample(200)
    aspect, fovy = 16 / 9, 45.0
    cam = marks.frame_task(path, fovy, aspect)
    forward, right, up = marks.camera_axes(cam.azimuth, cam.elevation)
    eye = np.array(cam.lookat) - cam.distance * forward
    lo, hi = path.min(axis=0) - marks.REACH_M, path.max(axis=0) + marks.REACH_M
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (0.0, marks.ROBOT_TOP_M)])
    rel = corners - eye
    depth = rel @ forward
    h = (rel @ right) / depth / (math.tan(math.radians(fovy) / 2) * aspect)
    v = (rel @ up) / depth / math.tan(math.radians(fovy) / 2)
    assert np.all(depth > 0) and np.all(np.abs(h) <= 1) and np.all(np.abs(v) <= 1)
    assert max(np.ptp(h), np.ptp(v)) > 1.8  # filled to within the margin, on one axis at least


def test_trail_merges_straight_runs():
    trail = marks.Trail(spacing=0.02, tolerance=0.003)
    for x in np.linspace(0, 1, 41):  # a straight line, then a right angle, in steps of 25 mm
        trail.add(float(x), 0.0, 0.0)
    for y in np.linspace(0, 1, 41)[1:]:
        trail.add(1.0, float(y), 0.0)
    assert trail.points[0] == (0.0, 0.0, 0.0) and trail.points[-1] == (1.0, 1.0, 0.0)
    assert len(trail.points) == 3  # two segments
    circle = np.column_stack([np.cos(np.linspace(0, 2 * np.pi, 1001)), np.sin(np.linspace(0, 2 * np.pi, 1001)),
                              np.zeros(1001)])
    kept = marks.simplified(circle, 0.003)
    assert 20 < len(kept) < 100  # a circle of 1 m radius within 3 mm


def test_the_marks_stand_out_from_the_floor_and_from_each_other():
    """The floor's checks (the scene's groundplane) are dark blue: no mark is drawn in a colour near them, and
    the marks differ from each other (the base path was once blue on that blue floor)."""
    from mmsim.model.robot import load_scene

    m = load_scene(meshes=False)
    tex = m.tex("groundplane")
    floor = np.asarray(m.tex_data[tex.adr[0]:tex.adr[0] + tex.width[0] * tex.height[0] * tex.nchannel[0]], float)
    floor = floor.reshape(-1, tex.nchannel[0])[:, :3] / 255.0
    colours, counts = np.unique(np.round(floor, 2), axis=0, return_counts=True)
    floor_colours = colours[np.argsort(counts)[-2:]]  # the two checks (not the thin edge lines between them)
    marks_rgb = {name: np.array(getattr(marks, name)[:3]) for name in
                 ("PATH_RGBA", "BASE_PATH_RGBA", "GRIPPER_REF_RGBA", "BASE_REF_RGBA")}
    import colorsys

    def hue_deg(rgb) -> float:
        return 360.0 * colorsys.rgb_to_hsv(*rgb)[0]

    for name, rgb in marks_rgb.items():
        for f in floor_colours:
            gap = abs(hue_deg(rgb) - hue_deg(f)) % 360.0
            assert min(gap, 360.0 - gap) > 45.0, (name, rgb, f)  # not the floor's hue
    distinct = [marks_rgb["PATH_RGBA"], marks_rgb["BASE_PATH_RGBA"], marks_rgb["GRIPPER_REF_RGBA"]]
    assert min(np.linalg.norm(a - b) for i, a in enumerate(distinct) for b in distinct[i + 1:]) > 0.4
