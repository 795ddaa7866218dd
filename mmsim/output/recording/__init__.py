"""Recording a run to rerun (`recorder`), with its layout (`blueprint`), its shapes (`shapes`) and its
columns built from numpy (`columns`)."""

from mmsim.output.recording.recorder import RerunRecorder, make_recorder

__all__ = ["RerunRecorder", "make_recorder"]
