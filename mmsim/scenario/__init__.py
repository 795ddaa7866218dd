"""Layer 3, the task: scenarios as frozen dataclasses (`types`), read from TOML files (`loader`, with the
typed reader `toml_table`) and checked against the robot (`feasibility`)."""

from mmsim.scenario.loader import load_scenario, parse_scenario, with_overrides
from mmsim.scenario.types import (ActuatorWeakness, BaseHold, Gains, Guard, Obstacle, OdometryNoise, Push, Rates,
                                  Scenario, Start, Sweep, Workspace)

__all__ = ["ActuatorWeakness", "BaseHold", "Gains", "Guard", "Obstacle", "OdometryNoise", "Push", "Rates",
           "Scenario", "Start", "Sweep", "Workspace", "load_scenario", "parse_scenario", "with_overrides"]
