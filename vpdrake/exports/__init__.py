"""Plan exports: plan.json and the program folder, the seed's pose CSV, the MCAP log, the review page and report.

The robot programs themselves are written by the controller plug-ins (vpdrake.controllers).
"""

from vpdrake.exports.mcap_log import write_mcap_log
from vpdrake.views.poses_csv import read_poses_csv, write_poses_csv

__all__ = ["read_poses_csv", "write_mcap_log", "write_poses_csv"]
