"""vpdrake: view planning for robot-held 3D inspection on a Drake model of a UR10e + Ensenso N35 cell."""

__version__ = "0.1.0"
