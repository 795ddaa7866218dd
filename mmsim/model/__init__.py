"""Layer 1, the robot: the MJCF model and its named quantities (`robot`, the only module here that imports
MuJoCo), its constants as plain values (`spec`), and the analytic kinematics and workspace of the Puma560
on a unicycle base (`kinematics`, `workspace`)."""
