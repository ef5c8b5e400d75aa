"""Run `vpdrake plan` while dumping every plan_views call's inputs (matrix, weights, kwargs) to $CHECK_DIR/pool.pkl."""
import os

# The folder of this check's files (the old modules, the dumped pool): `export CHECK_DIR=$(mktemp -d)`.
CHECK_DIR = os.environ['CHECK_DIR']
import pickle
import sys


def _main() -> int:
    import vpdrake.planning.pipeline as pl
    orig = pl.plan_views
    calls = []

    def wrapped(A, w, **kw):
        calls.append((A.copy(), w.copy(), kw))
        with open(os.path.join(CHECK_DIR, 'pool.pkl'), 'wb') as f:
            pickle.dump(calls, f)
        return orig(A, w, **kw)

    pl.plan_views = wrapped
    from vpdrake.cli.main import main
    return main(sys.argv[1:])


if __name__ == "__main__":
    sys.exit(_main())
