"""Old set_cover.plan_views vs new selection.plan_views on the default part's pool matrix (same inputs)."""
import os

# The folder of this check's files (the old modules, the dumped pool): `export CHECK_DIR=$(mktemp -d)`.
CHECK_DIR = os.environ['CHECK_DIR']
import pickle, sys, time
import numpy as np
sys.path.insert(0, os.path.join(CHECK_DIR, 'oldsc'))
import old_set_cover as old
from vpdrake.planning import selection as new

calls = pickle.load(open(os.path.join(CHECK_DIR, 'pool.pkl'), 'rb'))
for A, w, kw in calls:
    print(A.shape, A.nnz, kw)
    for label, mod in (("old", old), ("new", new), ("old", old), ("new", new)):
        t = time.perf_counter()
        p = mod.plan_views(A, w, **kw)
        print(f"{label}: views {sorted(p.views.tolist())} covered {p.covered_area:.9f} bound {p.bound} gap {p.gap:.4f} "
              f"optimal {p.optimal} solver {p.solver} {time.perf_counter() - t:.1f} s")
    for k in (3, 5, 10):
        for label, mod in (("old", old), ("new", new)):
            p = mod.plan_views(A, w, k=k, time_limit=10)
            print(f"k={k} {label}: views {sorted(p.views.tolist())} covered {p.covered_area:.9f} bound {p.bound:.9f} gap {p.gap:.4f}")
