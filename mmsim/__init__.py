"""mmsim: coordinated trajectory following for a mobile manipulator on MuJoCo.

The Nomadic XR4000 base (driven as a unicycle) carries a Puma560 arm; the controller implements
Egerstedt & Hu, "Coordinated Trajectory Following for Mobile Manipulation" (ICRA 2000), with the
corrections in the project's NOTES.
"""

__version__ = "0.1.0"
