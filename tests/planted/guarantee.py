"""Planted errors in the workspace guarantee: the guard, the safety filter, the per-step check, the records,
the verdict and the loader's acceptance checks (issue: the guarantee's own tests catch a broken guarantee)."""

from planted import Plant

PLANTS = [
    Plant("barrier rate doubled in the filter", "mmsim/control/guarded.py",
          "joint_stages=(WorkspaceSafetyFilter(setup.geometry, setup.limits, self.bounds, kappa,",
          "joint_stages=(WorkspaceSafetyFilter(setup.geometry, setup.limits, self.bounds, 2 * kappa,",
          ("tests/test_safety_filter.py",)),
]
