"""What a recorder receives from the runner: a narrow context once, then a frame per logging period.

The runner calls `recorder.begin(context)`, `recorder.frame(frame)` every `Rates.log_dt` of simulated time
and `recorder.end()` once, also when the run fails or is interrupted (so files are closed whole).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import mujoco
import numpy as np

from mmsim.model.workspace import Shell
from mmsim.scenario.types import Scenario


class RunContext(NamedTuple):
    """The run a recorder records: what it is and the model's static geometry."""

    scenario: Scenario
    controller: str  # the controller's name (or MODULE:CLASS)
    ik: str
    seed: int
    model: mujoco.MjModel  # read-only: the geometry to draw
    telemetry_fields: tuple[str, ...]  # the names of Frame.telemetry
    shell: Shell  # the arm's dextrous shell
    shoulder_radius: float  # d3: the horizontal shoulder-wrist distance of the shoulder singularity [m]
    shoulder_site: int  # site ids and the base body id in model
    base_body: int
    base_height_m: float  # the base body's origin above the floor


class Frame(NamedTuple):
    """The state at one logged time. The arrays are views of the simulation, valid during the call only."""

    t: float  # simulated time [s]
    body_xpos: np.ndarray  # (nbody - 1, 3) every body but the world, world frame [m]
    body_xquat: np.ndarray  # (nbody - 1, 4) their orientations (w, x, y, z)
    wrist: np.ndarray  # (3,) wrist centre, world [m]
    base: np.ndarray  # (3,) base body origin, world [m]
    wrist_from_shoulder: np.ndarray  # (3,) the workspace sensor: wrist minus shoulder, base axes [m]
    telemetry: tuple[float, ...]  # the controller's telemetry this tick, by RunContext.telemetry_fields
    windows: tuple[bool, ...]  # per WINDOW_KINDS name: is such a disturbance window active?


class Recorder(Protocol):
    def begin(self, context: RunContext) -> None: ...
    def frame(self, frame: Frame) -> None: ...
    def end(self) -> None: ...
