"""Layer 4, control: the tick's contract (`api`), the paper's pipeline and its parts (`coordinated`,
`coordination`, `paper`, `guard`, `guarded`), the IK strategies (`ik`, `ik_mink`), a whole-body baseline
(`resolved_rate`) and the one place that resolves `--controller` and `--ik` (`registry`). Nothing here
touches the simulation; only `ik_mink` imports MuJoCo, for mink's own copy of the model."""

from mmsim.control.api import Command, Controller, ControllerSetup, IKSolution, IKStrategy, Observation, Tick

__all__ = ["Command", "Controller", "ControllerSetup", "IKSolution", "IKStrategy", "Observation", "Tick"]
