"""A sweep's trials: the draws from a scenario's [sweep] ranges, and the scenario each one runs.

A `Trial` is drawn from its own random stream, `SeedSequence(seed).spawn(n)[index]`, so trial k is the
same whatever the number of trials and whichever process runs it. The start offset, the windows and the
magnitudes come from that stream in a fixed order; each controller or task parameter ([sweep.gains],
ctrl_dt, path_scale) from a child stream of its own, numbered by its place in
`mmsim.scenario.parameters.SWEPT`, so its draws depend neither on which others are swept nor on the
scenario's disturbances, and scenarios that sweep none draw what they drew before these ranges existed.
`apply_trial` turns a trial into the scenario it runs (`mmsim.sweep` runs it).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mmsim.errors import UsageError
from mmsim.scenario.parameters import SWEPT, control_steps, with_parameters
from mmsim.scenario.types import ActuatorWeakness, Disturbance, Obstacle, OdometryNoise, Push, Scenario

MIN_WINDOW_S = 0.1  # [s] a scaled disturbance window is never shorter than this
SEED_BOUND = 2**31  # trial run seeds are drawn from [0, SEED_BOUND)
_INT64_STEPS = 2**62  # a ctrl_dt range of more physics steps than this is drawn in floats


@dataclasses.dataclass(frozen=True)
class Trial:
    """One draw of a sweep. Per-window tuples list the scenario's disturbances, then its obstacles;
    None where the value does not apply (an obstacle that is always there; a base hold's magnitude)."""

    index: int
    seed: int  # the run's seed (odometry noise)
    base_offset: tuple[float, float, float]  # added to the start pose: dx [m], dy [m], dyaw [rad]
    window_shift: tuple[float | None, ...]  # [s] added to the window's start
    window_scale: tuple[float | None, ...]  # factor on the window's length
    magnitude_scale: tuple[float | None, ...]  # factor per disturbance (force, noise, missing fraction)
    parameters: tuple[tuple[str, float], ...] = ()  # (name, value) of the drawn controller and task parameters

    @property
    def values(self) -> dict[str, float]:
        """The drawn controller and task parameters by name, in SWEPT's order and units
        (`mmsim.scenario.parameters.SWEPT`: gains and speeds, R_center and R_width [m], ctrl_dt [s], path_scale)."""
        return dict(self.parameters)


def window_names(scenario: Scenario) -> list[str]:
    """Names of the windows in a Trial's per-window tuples, in their order."""
    return ([f"disturbances[{i}] {d.kind}" for i, d in enumerate(scenario.disturbances)]
            + [f"obstacles[{i}] {ob.name}" for i, ob in enumerate(scenario.obstacles)])


def draw_trials(scenario: Scenario, n: int, seed: int) -> list[Trial]:
    """n trials of the scenario's [sweep] ranges; trial k depends only on (seed, k) and the scenario."""
    sw = scenario.sweep
    trials = []
    for index, stream in enumerate(np.random.SeedSequence(seed).spawn(n)):
        rng = np.random.default_rng(stream)
        # A fixed order of draws: every value is drawn, applicable or not, so streams stay aligned.
        run_seed = int(rng.integers(SEED_BOUND))
        a, b = sw.base_offset_xy, sw.base_offset_yaw
        offset = (float(rng.uniform(-a, a)), float(rng.uniform(-a, a)), float(rng.uniform(-b, b)))
        shift, scale, magnitude = [], [], []
        for d in scenario.disturbances:
            shift.append(float(rng.uniform(-sw.disturbance_shift, sw.disturbance_shift)))
            scale.append(float(rng.uniform(*sw.disturbance_duration_scale)))
            m = float(rng.uniform(*sw.disturbance_magnitude_scale))
            magnitude.append(m if isinstance(d, (Push, OdometryNoise, ActuatorWeakness)) else None)
        for ob in scenario.obstacles:
            s = float(rng.uniform(-sw.disturbance_shift, sw.disturbance_shift))
            k = float(rng.uniform(*sw.disturbance_duration_scale))
            shift.append(s if ob.timed else None)
            scale.append(k if math.isfinite(ob.end) else None)
        trials.append(Trial(index, run_seed, offset, tuple(shift), tuple(scale), tuple(magnitude),
                            _draw_parameters(scenario, stream)))
    return trials


def _draw_parameters(scenario: Scenario, trial_stream: np.random.SeedSequence) -> tuple[tuple[str, float], ...]:
    """Each declared parameter from the trial's child stream numbered by its place in SWEPT: U(lo, hi), and
    ctrl_dt uniform over the whole multiples of sim_dt in [lo, hi] (each admissible period equally likely)."""
    drawn = []
    streams = list(SWEPT)
    for name, lo, hi in scenario.sweep.parameters:
        key = (*trial_stream.spawn_key, streams.index(name))
        rng = np.random.default_rng(np.random.SeedSequence(trial_stream.entropy, spawn_key=key))
        if name == "ctrl_dt":
            sim_dt = scenario.rates.sim_dt
            n_lo, n_hi = control_steps(lo, hi, sim_dt)
            if n_hi < _INT64_STEPS:
                n = int(rng.integers(n_lo, n_hi, endpoint=True))
            else:  # beyond numpy's integers (periods the loader refuses, the trial infeasible): drawn as a float
                n = math.floor(rng.uniform(n_lo, float(n_hi) + 1.0))
            drawn.append((name, n * sim_dt))
        else:
            drawn.append((name, float(rng.uniform(lo, hi))))
    return tuple(drawn)


def _direction(angle: float) -> float:
    """The same direction in [-pi, pi] [rad], as the loader reads a file's angles (a yaw of 1e12 degrees is a
    yaw); an angle already there is kept to the last bit."""
    return angle if -math.pi <= angle <= math.pi else math.remainder(angle, 2.0 * math.pi)


def _window(start: float, end: float, shift: float | None, scale: float | None) -> tuple[float, float]:
    """[start, end) moved by shift (kept at t >= 0) and its length scaled (at least MIN_WINDOW_S)."""
    new_start = max(0.0, start + (shift or 0.0))
    if not math.isfinite(end):
        return new_start, end
    length = (end - start) * (1.0 if scale is None else scale)
    return new_start, new_start + max(MIN_WINDOW_S, length)


def _scaled(d: Disturbance, m: float | None) -> Disturbance:
    if m is None:
        return d
    if isinstance(d, Push):
        return dataclasses.replace(d, force=tuple(m * f for f in d.force))
    if isinstance(d, OdometryNoise):
        bx, by, byaw = d.bias
        return dataclasses.replace(d, sigma_xy=m * d.sigma_xy, sigma_yaw=m * d.sigma_yaw,
                                   bias=(m * bx, m * by, _direction(m * byaw)))
    if isinstance(d, ActuatorWeakness):
        missing = min(1.0, max(0.0, m * (1.0 - d.fraction)))
        return dataclasses.replace(d, fraction=1.0 - missing)
    return d


def apply_trial(scenario: Scenario, trial: Trial) -> Scenario:
    """The scenario as the trial perturbs it, with seed = trial.seed.

    The base starts at its pose plus trial.base_offset with the arm's joint angles unchanged; its
    reference stays where it was (a base reference left unset is pinned at the unperturbed base). The drawn
    parameters replace the scenario's (`mmsim.scenario.parameters.with_parameters`); whether the loader
    would accept the result is for `run_trial` to check.
    """
    st = scenario.start
    x, y, yaw = st.base_pose
    dx, dy, dyaw = trial.base_offset
    reference = st.base_reference if st.base_reference is not None else (x, y)
    start = dataclasses.replace(st, base_pose=(x + dx, y + dy, _direction(yaw + dyaw)), base_reference=reference)
    n_d = len(scenario.disturbances)
    n_w = n_d + len(scenario.obstacles)
    if (len(trial.window_shift), len(trial.window_scale), len(trial.magnitude_scale)) != (n_w, n_w, n_d):
        raise UsageError(f"trial {trial.index} was drawn for another scenario: {len(trial.window_shift)} windows "
                         f"and {len(trial.magnitude_scale)} disturbances, {scenario.name!r} has {n_w} and {n_d}")
    disturbances = []
    for i, d in enumerate(scenario.disturbances):
        a, b = _window(d.start, d.end, trial.window_shift[i], trial.window_scale[i])
        disturbances.append(dataclasses.replace(_scaled(d, trial.magnitude_scale[i]), start=a, end=b))
    obstacles: list[Obstacle] = []
    for i, ob in enumerate(scenario.obstacles):
        a, b = _window(ob.start, ob.end, trial.window_shift[n_d + i], trial.window_scale[n_d + i])
        obstacles.append(dataclasses.replace(ob, start=a, end=b))
    return dataclasses.replace(with_parameters(scenario, trial.values), start=start,
                               disturbances=tuple(disturbances), obstacles=tuple(obstacles), seed=trial.seed)
