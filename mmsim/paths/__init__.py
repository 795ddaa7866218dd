"""Layer 2, paths: gripper reference paths r_Ad(s) in the world frame, with exact derivatives (`mmsim.paths.base` has the
conventions), and the measures of how an actual wrist follows one (`mmsim.paths.tracking`)."""

from mmsim.paths.base import Path
from mmsim.paths.curves import Arc, FigureEight, Line, Sine
from mmsim.paths.piecewise import Polyline, Spline
from mmsim.paths.scaled import Scaled

__all__ = ["Arc", "FigureEight", "Line", "Path", "Polyline", "Scaled", "Sine", "Spline"]
