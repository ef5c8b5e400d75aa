"""Per-pose cost of the old scalar IK/FK twins against the batched implementation's thin wrappers and one batched call."""
import os

# The folder of this check's files (the old modules, the dumped pool): `export CHECK_DIR=$(mktemp -d)`.
CHECK_DIR = os.environ['CHECK_DIR']
import sys, timeit
import numpy as np
sys.path.insert(0, os.path.join(CHECK_DIR, 'oldk'))
import old_urk as old
from vpdrake.robot import ur_kinematics as new

rng = np.random.default_rng(0)
Q = rng.uniform(old.UR10E.lower, old.UR10E.upper, (1000, 6))
X = old.fk_batch(Q)
n = 1000
for _ in range(2):
    t_old = timeit.timeit(lambda: [old.ik(x, q_ref=old.Q_HOME) for x in X], number=1) / n * 1e6
    t_new = timeit.timeit(lambda: [new.ik(x, q_ref=new.Q_HOME) for x in X], number=1) / n * 1e6
    t_bat = timeit.timeit(lambda: new.ik_solutions(X, q_ref=new.Q_HOME), number=1) / n * 1e6
    f_old = timeit.timeit(lambda: [old.fk(q) for q in Q], number=1) / n * 1e6
    f_new = timeit.timeit(lambda: [new.fk(q) for q in Q], number=1) / n * 1e6
    print(f"ik per pose: old scalar {t_old:.1f} us, new wrapper {t_new:.1f} us, new ik_solutions over 1000 poses {t_bat:.1f} us;"
          f" fk: old scalar {f_old:.1f} us, new wrapper {f_new:.1f} us")
