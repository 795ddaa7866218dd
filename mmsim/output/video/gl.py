"""Offscreen OpenGL for MuJoCo, headless: which backend works here, and a small renderer on it.

MuJoCo's Python bindings choose their OpenGL backend from MUJOCO_GL once, when `mujoco` is imported, and
`mujoco.Renderer` always uses that one. Here the backend is chosen when a video is asked for, whatever was
imported before: MUJOCO_GL when the user set it (egl, osmesa, glfw, cgl), otherwise the first that works of
egl and osmesa (glfw first when there is a display; cgl on macOS). Each candidate is tried in a short child
process (a missing or broken driver can crash a process, and PyOpenGL binds its platform once per process),
so the run never starts on a backend that cannot render. `OffscreenRenderer` then creates that backend's
context itself and renders with MuJoCo's own functions (mjv_updateScene, mjr_render, mjr_readPixels).
"""

from __future__ import annotations

import copy
import functools
import os
import subprocess
import sys

import mujoco
import numpy as np

from mmsim.errors import MmsimError

PROBE_TIMEOUT_S = 60.0
MAX_GEOMS = 4000  # the scene's capacity: the model's geoms plus the paths and markers drawn into it
SHADOW_MAP_PX = 1024  # MuJoCo's default 4096 costs several times more in a software renderer, for no visible gain

# Create a context, render a sphere, read it back: what a video needs, in a child process.
_PROBE = """
import sys, mujoco, numpy as np
backend = sys.argv[1]
if backend == "egl":
    from mujoco.egl import GLContext
elif backend == "osmesa":
    from mujoco.osmesa import GLContext
elif backend == "cgl":
    from mujoco.cgl import GLContext
else:
    from mujoco.glfw import GLContext
ctx = GLContext(32, 32)
ctx.make_current()
m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><light pos='0 0 3'/><geom size='0.5'/></worldbody></mujoco>")
d = mujoco.MjData(m)
mujoco.mj_forward(m, d)
con = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_100)
mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, con)
scn, cam = mujoco.MjvScene(m, 100), mujoco.MjvCamera()
cam.distance = 3.0
mujoco.mjv_updateScene(m, d, mujoco.MjvOption(), None, cam, mujoco.mjtCatBit.mjCAT_ALL, scn)
rect = mujoco.MjrRect(0, 0, 32, 32)
mujoco.mjr_render(rect, scn, con)
rgb = np.zeros((32, 32, 3), np.uint8)
mujoco.mjr_readPixels(rgb, None, rect, con)
print("rendered", int(rgb.max()))
"""


def candidates() -> tuple[str, ...]:
    """The backends to try, in order (see the module docstring)."""
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    if chosen in ("egl", "osmesa", "cgl"):
        return (chosen,)
    if chosen in ("glfw", "glx", "wgl"):
        return ("glfw",)
    if sys.platform == "darwin":
        return ("cgl", "glfw")
    if sys.platform == "win32":
        return ("glfw",)
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return ("glfw", "egl", "osmesa")
    return ("egl", "osmesa")


def _environment(backend: str) -> dict[str, str]:
    env = dict(os.environ, MUJOCO_GL=backend)
    if backend in ("egl", "osmesa"):
        env["PYOPENGL_PLATFORM"] = backend
    else:
        env.pop("PYOPENGL_PLATFORM", None)
    return env


def _probe(backend: str) -> str | None:
    """None if `backend` renders in a child process, else the reason it does not (one line)."""
    try:
        done = subprocess.run([sys.executable, "-c", _PROBE, backend], env=_environment(backend), capture_output=True,
                              text=True, timeout=PROBE_TIMEOUT_S, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        return f"no answer in {PROBE_TIMEOUT_S:.0f} s"
    if done.returncode == 0 and "rendered" in done.stdout:
        if done.stdout.split()[-1] == "0":
            return "rendered a black image"
        return None
    lines = [ln.strip() for ln in done.stderr.splitlines() if ln.strip()]
    return lines[-1] if lines else f"exit status {done.returncode}"


@functools.lru_cache(maxsize=1)
def choose_backend() -> str:
    """The first backend of candidates() that renders; MmsimError naming each one's failure if none does."""
    failures = []
    for backend in candidates():
        reason = _probe(backend)
        if reason is None:
            return backend
        failures.append(f"{backend}: {reason}")
    hint = ("install EGL (Debian/Ubuntu: apt-get install libegl1) or OSMesa (libosmesa6), or set MUJOCO_GL"
            if sys.platform.startswith("linux") else "set MUJOCO_GL to a backend that works here")
    raise MmsimError(f"MuJoCo cannot render offscreen here ({'; '.join(failures)}); {hint}")


def _context_class(backend: str):
    if backend in ("egl", "osmesa"):
        os.environ.setdefault("PYOPENGL_PLATFORM", backend)  # what the child process had
    if backend == "egl":
        from mujoco.egl import GLContext
    elif backend == "osmesa":
        from mujoco.osmesa import GLContext
    elif backend == "cgl":
        from mujoco.cgl import GLContext
    else:
        from mujoco.glfw import GLContext
    return GLContext


class OffscreenRenderer:
    """Renders a model's scene to RGB arrays (height, width, 3) uint8, on its own copy of the model.

    `scene` is the MjvScene of the last `update(data)`: add user geoms to it (scene.ngeom) before `render()`.
    `camera` and `option` are MuJoCo's free camera and visualisation options. close() frees the context.
    """

    def __init__(self, model: mujoco.MjModel, width: int, height: int, backend: str | None = None):
        self.model = copy.deepcopy(model)  # the offscreen buffer size is a model setting; the caller's stays as is
        vis = self.model.vis.global_
        vis.offwidth, vis.offheight = max(vis.offwidth, width), max(vis.offheight, height)
        self.model.vis.quality.shadowsize = min(self.model.vis.quality.shadowsize, SHADOW_MAP_PX)
        self.width, self.height = width, height
        try:
            self._gl = _context_class(backend or choose_backend())(width, height)
            self._gl.make_current()
            self._context = mujoco.MjrContext(self.model, mujoco.mjtFontScale.mjFONTSCALE_100)
        except MmsimError:
            raise
        except Exception as err:  # a driver that worked in the probe but not here (PyOpenGL bound elsewhere, ...)
            raise MmsimError(f"cannot render offscreen: {' '.join(str(err).split())}") from None
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self.scene = mujoco.MjvScene(self.model, MAX_GEOMS)
        # no mirror image in the floor: in a video it reads as a second path below the real one
        self.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self.camera = mujoco.MjvCamera()
        self.option = mujoco.MjvOption()
        self._perturb = mujoco.MjvPerturb()
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._rgb = np.empty((height, width, 3), np.uint8)

    def update(self, data: mujoco.MjData) -> None:
        """The scene of `data` (its kinematics computed) from `camera`, with `option`."""
        mujoco.mjv_updateScene(self.model, data, self.option, self._perturb, self.camera,
                               mujoco.mjtCatBit.mjCAT_ALL, self.scene)

    def render(self) -> np.ndarray:
        """The scene as an image, top row first. The array is reused by the next call: copy to keep it."""
        self._gl.make_current()
        mujoco.mjr_render(self._rect, self.scene, self._context)
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._context)
        return self._rgb[::-1]

    def close(self) -> None:
        if getattr(self, "_gl", None) is not None:
            self._gl.make_current()
            self._context.free()
            self._gl.free()
            self._gl = None
