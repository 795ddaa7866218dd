"""Records of a run that grow with what was simulated (never preallocated for the whole duration).

- `GrowingRows`: rows of an array; the capacity doubles when full (in place where the allocator can, so the
  peak is not two copies) and the array is trimmed to its length at the end.
- `TickRows`: the per-tick rows, one call a tick: the values are packed as float64 into a staging block of
  `TICK_CHUNK` rows (struct, no numpy call per tick), and each full block is stored in the row's dtype.
- `StepStats`: the per-physics-step workspace check. The runner writes the sensor's vector (wrist minus
  shoulder, base axes) of every step into a block; each full block is reduced exactly, in float64 (the
  violation count, the first violation, the extremes), and stored as float32 distances. A step whose
  distance is NaN (a state that is not finite) is a violation; the extremes are over the steps with a distance.
"""

from __future__ import annotations

import math
import struct

import numpy as np

STEP_BLOCK = 8192  # physics steps reduced at a time
FIRST_CAPACITY = 4096  # rows before the first growth
TICK_CHUNK = 256  # per-tick rows staged before they are stored


class GrowingRows:
    """A (capacity, width) array filled row by row; `rows()` returns the filled part."""

    def __init__(self, width: int, dtype=np.float64, capacity: int = FIRST_CAPACITY):
        self.a = np.empty((max(1, capacity), width), dtype=dtype)
        self.n = 0

    def reserve(self, k: int) -> None:
        """Make room for k more rows."""
        need = self.n + k
        if need > self.a.shape[0]:
            self.a.resize((max(need, 2 * self.a.shape[0]), self.a.shape[1]), refcheck=False)

    def extend(self, block: np.ndarray) -> None:
        self.reserve(block.shape[0])
        self.a[self.n:self.n + block.shape[0]] = block
        self.n += block.shape[0]

    def rows(self) -> np.ndarray:
        """The filled rows; the buffer is trimmed to them (no copy) and must not be appended to again."""
        self.a.resize((self.n, self.a.shape[1]), refcheck=False)
        return self.a


class TickRows:
    """Rows of `width` numbers, one `add` a tick, kept as `dtype` (float64 -> float32 rounds to nearest, as
    numpy's assignment does). Anything `float()` takes (ints, bools, numpy scalars) is a number."""

    def __init__(self, width: int, dtype=np.float64, chunk: int = TICK_CHUNK):
        self._stage = np.empty((chunk, width))
        self._view = memoryview(self._stage).cast("B")
        self._pack = struct.Struct(f"{width}d").pack_into
        self._row_bytes, self._chunk = 8 * width, chunk
        self._fill = 0
        self._rows = GrowingRows(width, dtype)

    def add(self, values) -> None:
        """Append one row (a sequence of `width` numbers)."""
        self._pack(self._view, self._fill * self._row_bytes, *values)
        self.commit()

    def stage(self, values) -> None:
        """Write the next row without keeping it yet (`commit` keeps it); raises struct.error (or
        OverflowError) for a value that is not a number, and nothing is kept."""
        self._pack(self._view, self._fill * self._row_bytes, *values)

    def commit(self) -> None:
        """Keep the row last staged."""
        self._fill += 1
        if self._fill == self._chunk:
            self._store()

    def _store(self) -> None:
        self._rows.extend(self._stage[:self._fill])
        self._fill = 0

    def rows(self) -> np.ndarray:
        """All rows; no row may be added after."""
        self._store()
        return self._rows.rows()


class StepStats:
    """The exact per-step statistics of the shoulder-wrist distance against [P_min, P_max] [m]."""

    def __init__(self, P_min: float, P_max: float, block: int = STEP_BLOCK):
        self.P_min, self.P_max = P_min, P_max
        self.block = np.full((block, 3), np.nan)  # the runner writes rows [0, fill)
        self.fill = 0
        self.distances = GrowingRows(2, np.float32)  # (distance, horizontal distance) per step
        self.steps = 0
        self.violations = 0
        self.first_violation: tuple[int, float] | None = None  # (step index, distance [m])
        self.min_distance = self.min_horizontal = math.inf
        self.max_distance = -math.inf

    def room(self, k: int) -> None:
        """Reduce the block if fewer than k rows are free in it."""
        if self.fill + k > self.block.shape[0]:
            self.reduce()

    def reduce(self) -> None:
        rel = self.block[:self.fill]
        P = np.sqrt(np.einsum("ij,ij->i", rel, rel))
        horizontal = np.hypot(rel[:, 0], rel[:, 1])
        if P.size:
            bad = ~((P >= self.P_min) & (P <= self.P_max))  # NaN counts as outside
            n_bad = int(np.count_nonzero(bad))
            if n_bad and self.first_violation is None:
                i = int(np.argmax(bad))
                self.first_violation = (self.steps + i, float(P[i]))
            self.violations += n_bad
            # The extremes are over the steps that have a distance: fmin/fmax pass NaN by (a NaN is counted
            # above, as a violation), where min(inf, nan) would keep inf and hide the block's extremes.
            self.min_distance = float(np.fmin(self.min_distance, np.fmin.reduce(P)))
            self.max_distance = float(np.fmax(self.max_distance, np.fmax.reduce(P)))
            self.min_horizontal = float(np.fmin(self.min_horizontal, np.fmin.reduce(horizontal)))
            self.distances.extend(np.column_stack([P, horizontal]))
        self.steps += P.size
        self.fill = 0

    @property
    def min_margin(self) -> float:
        """Smallest distance to either bound [m] over the steps with a distance (negative when violated); NaN
        before any step, or when no step had a distance."""
        if self.steps == 0 or not math.isfinite(self.min_distance):
            return math.nan
        return min(self.min_distance - self.P_min, self.P_max - self.max_distance)
