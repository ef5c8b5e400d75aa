"""Roll search with the old per-pose scalar IK vs the batched ik_solutions, same checker, 400 candidates, alternating."""
import os

# The folder of this check's files (the old modules, the dumped pool): `export CHECK_DIR=$(mktemp -d)`.
CHECK_DIR = os.environ['CHECK_DIR']
import sys, time
import numpy as np
sys.path.insert(0, os.path.join(CHECK_DIR, 'oldk'))
import old_urk
import old_roll_search
old_roll_search.ik = old_urk.ik                      # the old scalar IK, pose by pose
from dataclasses import replace
from vpdrake.cell.config import CellConfig
from vpdrake.mesh.workpieces import load_workpiece
from vpdrake.cell.sensor import load_sensor_spec
from vpdrake.coverage.engine import CoverageEngine
from vpdrake.planning.pipeline import make_candidates
from vpdrake.views.candidates import CandidateSet
from vpdrake.views.reachability import ReachabilityChecker
from vpdrake.views import roll_search as new_roll_search

config = CellConfig(); spec = load_sensor_spec()
wp = load_workpiece(config.workpiece, pose=config.workpiece_pose, table_z=config.table.top_z)
engine = CoverageEngine(replace(config, noise=False), wp, spec)
checker = ReachabilityChecker(config, wp, spec)
surf = make_candidates("surface", engine)
sub = CandidateSet(surf.name, surf.poses[::10][:400], surf.labels[::10][:400] if surf.labels else ())
for label, mod in (("old", old_roll_search), ("new", new_roll_search)) * 2:
    t = time.perf_counter(); r = mod.search_rolls(checker, sub); dt = time.perf_counter() - t
    print(label, f"{dt:.2f} s", "kept rolls", np.round(r.rolls_deg[:8], 1).tolist(), "ok", sum(x.reachable for x in r.reaches))
