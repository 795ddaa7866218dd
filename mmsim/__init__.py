"""mmsim: coordinated trajectory following for a mobile manipulator on MuJoCo.

The Nomadic XR4000 base (driven as a unicycle) carries a Puma560 arm; the controller implements
Egerstedt & Hu, "Coordinated Trajectory Following for Mobile Manipulation" (ICRA 2000), corrected where
its printed formulas are wrong (docs/paper.md), with a guarded variant that holds the workspace.

    import mmsim
    result = mmsim.Runner(mmsim.load_scenario("u_turn")).run()   # a shipped scenario, or a file's path

The names below are imported on first use, so `import mmsim.model.kinematics` stays free of MuJoCo.
"""

__version__ = "0.2.0"  # the one place the version is written (pyproject.toml and `mmsim --version` read it)
# The distribution's name on the package index, which install hints name ("mmsim" there is another project).
DISTRIBUTION = "mmsim-xr4000"

_EXPORTS = {
    "Runner": "mmsim.sim.runner",
    "Result": "mmsim.output.result",
    "Verdict": "mmsim.output.verdict",
    "load_scenario": "mmsim.scenario.loader",
    "Scenario": "mmsim.scenario.types",
    "Controller": "mmsim.control.api",
    "ControllerSetup": "mmsim.control.api",
    "Observation": "mmsim.control.api",
    "Command": "mmsim.control.api",
    "Tick": "mmsim.control.api",
}
__all__ = ["__version__", "DISTRIBUTION", *_EXPORTS]


def __getattr__(name: str):
    if name in _EXPORTS:
        import importlib

        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'mmsim' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
