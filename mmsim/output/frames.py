"""What a recorder receives from the runner: a narrow context once, then a frame every control tick.

The runner calls `recorder.begin(context)`, `recorder.frame(frame)` at every control tick (each recorder
keeps its own rate: the rerun recorder logs every `Rates.log_dt`) and `recorder.end()` once, also when
the run fails or is interrupted (so files are closed whole). `Recorders` hands the calls to several.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import mujoco
import numpy as np

from mmsim.errors import OutputError
from mmsim.model.workspace import Shell
from mmsim.scenario.types import Rates, Scenario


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
    rates: Rates  # the scenario's physics, control and logging periods


class Frame(NamedTuple):
    """The state at one logged time. The arrays are views of the simulation, valid during the call only."""

    t: float  # simulated time [s]
    qpos: np.ndarray  # (nq,) the simulation's joint positions (a renderer can pose its own MjData with them)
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


class Recorders:
    """Several recorders as one: each call goes to every recorder, in order; end() reaches them all."""

    def __init__(self, *recorders: Recorder):
        self.recorders = tuple(recorders)

    def begin(self, context: RunContext) -> None:
        for r in self.recorders:
            r.begin(context)

    def frame(self, frame: Frame) -> None:
        for r in self.recorders:
            r.frame(frame)

    def end(self) -> None:
        errors = []
        for r in self.recorders:
            try:
                r.end()
            except Exception as err:  # close the others whole before reporting the failures
                errors.append(err)
        if len(errors) == 1 or (errors and not all(isinstance(e, OutputError) for e in errors)):
            raise errors[0]
        if errors:
            raise OutputError(*(m for e in errors for m in e.messages))
