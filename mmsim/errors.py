"""The project's exceptions. Everything mmsim raises on purpose derives from MmsimError."""

from __future__ import annotations


class MmsimError(Exception):
    """Base of mmsim's own errors."""


class ModelError(MmsimError):
    """The MJCF model lacks a name the project relies on, or its geometry is not the expected DH chain."""


class ScenarioError(MmsimError):
    """A scenario file is invalid. The message names the file and the field; the CLI exits with 2."""

    def __init__(self, path: str, field: str, message: str):
        self.path, self.field, self.message = path, field, message
        super().__init__(f"{path}: {field}: {message}" if field else f"{path}: {message}")


class PathError(MmsimError, ValueError):
    """A path constructor's parameter is invalid. `parameter` names it (and `index` the element of a list
    parameter such as waypoints), so the scenario loader can name the file's key."""

    def __init__(self, parameter: str, message: str, index: int | None = None):
        self.parameter, self.index, self.message = parameter, index, message
        where = parameter if index is None else f"{parameter}[{index}]"
        super().__init__(f"{where} {message}")


class UsageError(MmsimError):
    """A choice that does not exist or does not fit (a controller, an IK, an output); the CLI exits with 2."""


class SimulationFault(MmsimError):
    """The physics diverged (NaN, instability warning). The CLI exits with 3."""

    def __init__(self, sim_time_s: float, message: str):
        self.sim_time_s = sim_time_s
        super().__init__(f"simulation fault at t = {sim_time_s:.3f} s: {message}")


class SingularJacobianError(MmsimError):
    """The arm's position Jacobian is (near) singular, so its inverse is refused."""

    def __init__(self, kind: str, measure_m: float, tol_m: float):
        self.kind, self.measure_m, self.tol_m = kind, measure_m, tol_m
        super().__init__(f"{kind} singularity: measure {measure_m:.2e} m below {tol_m:.2e} m")
