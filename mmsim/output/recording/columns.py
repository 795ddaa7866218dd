"""rerun's columns (`Transform3D/Scalars/LineStrips3D.columns()`) built straight from numpy arrays."""

from __future__ import annotations

import dataclasses

import numpy as np
import pyarrow as pa
import rerun as rr


@dataclasses.dataclass(frozen=True)
class _Arrow:
    """A ready arrow array as a component batch (what `rr.ComponentColumn` wraps)."""

    array: pa.Array

    def as_arrow_array(self) -> pa.Array:
        return self.array


def _template(columns) -> dict[str, tuple]:
    """Component name -> (descriptor, arrow type of one instance), from columns rerun built itself."""
    return {str(c.component_descriptor()).split(":")[-1]: (c.component_descriptor(), c.as_arrow_array().type.value_type)
            for c in columns}


class Columns:
    """The columns `Transform3D/Scalars/LineStrips3D.columns()` build, made straight from numpy arrays.

    The archetypes convert their input in Python on every call (about 10x the cost of this); descriptors and
    arrow types come from the archetypes once, so the bytes are the same (tests/test_recording.py checks).
    """

    def __init__(self):
        self.tf = _template(rr.Transform3D.columns(translation=[[0.0] * 3], quaternion=[[0.0, 0.0, 0.0, 1.0]]))
        self.scalars = _template(rr.Scalars.columns(scalars=[0.0]))["scalars"]
        self.strips = _template(rr.LineStrips3D.columns(strips=np.zeros((1, 2, 3))))["strips"]

    @staticmethod
    def _vectors(a: np.ndarray, typ: pa.DataType) -> pa.Array:  # (n, k) -> n fixed-size float32 lists
        return pa.FixedSizeListArray.from_arrays(pa.array(np.ascontiguousarray(a, dtype=np.float32).ravel()), type=typ)

    def transforms(self, translation: np.ndarray, quaternion_xyzw: np.ndarray | None = None) -> list:
        """One transform a row: (n, 3) [m] and optionally (n, 4) quaternions (x, y, z, w)."""
        rows = np.arange(len(translation) + 1, dtype=np.int32)
        parts = [("translation", translation)] + ([("quaternion", quaternion_xyzw)] if quaternion_xyzw is not None else [])
        return [rr.ComponentColumn(self.tf[k][0], _Arrow(self._vectors(v, self.tf[k][1])), offsets=rows) for k, v in parts]

    def scalar_rows(self, values: np.ndarray) -> list:
        """(n, k): k scalars a row."""
        n, k = values.shape
        desc, typ = self.scalars
        batch = pa.array(np.ascontiguousarray(values, dtype=np.float64).ravel(), type=typ)
        return [rr.ComponentColumn(desc, _Arrow(batch), offsets=np.arange(0, n * k + 1, k, dtype=np.int32))]

    def strip_rows(self, points: np.ndarray) -> list:
        """(n, m, 3): one strip of m points a row [m]."""
        n, m, _ = points.shape
        desc, typ = self.strips
        strips = pa.ListArray.from_arrays(pa.array(np.arange(0, n * m + 1, m, dtype=np.int32)),
                                          self._vectors(points.reshape(-1, 3), typ.value_type), type=typ)
        return [rr.ComponentColumn(desc, _Arrow(strips), offsets=np.arange(n + 1, dtype=np.int32))]
