"""Old per-pose scalar IK reachability vs the batched check_many on the default part's candidates."""
import os

# The folder of this check's files (the old modules, the dumped pool): `export CHECK_DIR=$(mktemp -d)`.
CHECK_DIR = os.environ['CHECK_DIR']
import sys, time
import numpy as np
sys.path.insert(0, os.path.join(CHECK_DIR, 'oldk'))
import old_urk as old
from dataclasses import replace
from vpdrake.cell.config import CellConfig
from vpdrake.mesh.workpieces import load_workpiece
from vpdrake.cell.sensor import load_sensor_spec
from vpdrake.coverage.engine import CoverageEngine
from vpdrake.views.reference import reference_views
from vpdrake.planning.pipeline import make_candidates
from vpdrake.views.reachability import ReachabilityChecker, Reach, flange_target

config = CellConfig(); spec = load_sensor_spec()
wp = load_workpiece(config.workpiece, pose=config.workpiece_pose, table_z=config.table.top_z)
engine = CoverageEngine(replace(config, noise=False), wp, spec)
checker = ReachabilityChecker(config, wp, spec)
poses = np.concatenate([make_candidates("surface", engine).poses, reference_views(engine).poses])
print("poses", len(poses))

def old_check(X):
    X_BF = flange_target(X, checker.X_WB, checker.X_FS)
    b = old.ik(X_BF, old.UR10E, q_ref=old.Q_HOME)
    if len(b) == 0:
        st = old.ik_status(X_BF, old.UR10E)
        return Reach("out_of_reach" if st == "out_of_reach" else "joint_limits", None, np.zeros((0, 6)))
    free = np.array([checker.is_free(q) for q in b], dtype=bool)
    return Reach("ok", b[free][0], b[free]) if free.any() else Reach("collision", None, np.zeros((0, 6)))

t = time.perf_counter(); a = [old_check(X) for X in poses]; t_old = time.perf_counter() - t
t = time.perf_counter(); b = checker.check_many(poses); t_new = time.perf_counter() - t
same_reason = sum(x.reason == y.reason for x, y in zip(a, b))
maxd = max((np.abs(x.branches - y.branches).max() for x, y in zip(a, b) if x.branches.shape == y.branches.shape and x.branches.size), default=0)
shape_diff = sum(x.branches.shape != y.branches.shape for x, y in zip(a, b))
print(f"same reason {same_reason}/{len(poses)}, branch-count differences {shape_diff}, max joint difference {maxd:.2e} rad")
print(f"old per-pose check {t_old:.2f} s, new check_many {t_new:.2f} s")
t = time.perf_counter(); [old.ik(flange_target(X, checker.X_WB, checker.X_FS), q_ref=old.Q_HOME) for X in poses]; print(f"old ik alone {time.perf_counter() - t:.2f} s")
from vpdrake.robot.ur_kinematics import ik_solutions, ik
t = time.perf_counter(); ik_solutions(flange_target(poses, checker.X_WB, checker.X_FS), q_ref=old.Q_HOME); print(f"new ik_solutions alone {time.perf_counter() - t:.2f} s")
t = time.perf_counter(); [ik(flange_target(X, checker.X_WB, checker.X_FS), q_ref=old.Q_HOME) for X in poses]; print(f"new ik per pose alone {time.perf_counter() - t:.2f} s")
from vpdrake.robot.ur_kinematics import Q_HOME
for k, (x, y) in enumerate(zip(a, b)):
    if x.branches.size and np.abs(x.branches - y.branches).max() > 1e-9:
        d = np.abs(x.branches - y.branches); i, j = np.unravel_index(d.argmax(), d.shape)
        print(k, i, j, x.branches[i, j], y.branches[i, j], "ref", Q_HOME[j], "dist", abs(x.branches[i, j] - Q_HOME[j]), abs(y.branches[i, j] - Q_HOME[j]), "q chosen same:", np.abs(x.q - y.q).max())
