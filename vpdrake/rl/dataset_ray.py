"""`vpdrake dataset build --ray`: the generalist's parts built as Ray tasks, one part per task.

Each task builds its part with vpdrake.rl.dataset.build_part in the worker's temporary folder and sends
the part's files (its mesh, then its .npz) back; the driver writes them into the dataset folder as they
arrive, so an interrupted build keeps every part done, and the workers need no shared file system.
Once every part is there, vpdrake.rl.dataset.build_dataset finds them all and writes dataset.json.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

from vpdrake.util.atomic import atomic_path


def _build_remote(config, spec, seed: int, index: int) -> dict[str, bytes]:
    """A Ray task: build part `index` in a temporary folder; its files by path relative to the dataset."""
    from vpdrake.rl.dataset import build_part

    tmp = Path(tempfile.mkdtemp(prefix="vpdrake-dataset-"))
    try:
        npz = build_part(config, spec, seed, index, tmp)
        files = sorted(p for p in (tmp / "meshes").iterdir() if p.is_file())
        # The mesh first, the .npz last: a part file on disk always has its mesh beside it.
        return {str(p.relative_to(tmp)): p.read_bytes() for p in [*files, npz]}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def build_dataset_ray(out: Path, parts: int, seed: int, config, spec,
                      progress: Callable[[int, int], None] | None = None) -> dict:
    """build_dataset with the missing parts built in parallel on the connected Ray cluster; dataset.json."""
    import ray

    from vpdrake.rl.dataset import build_dataset, existing_parts

    out = Path(out)
    have = existing_parts(out, seed)
    task = ray.remote(num_cpus=1, max_retries=2)(_build_remote)
    running = [task.remote(config, spec, seed, i) for i in range(parts) if i not in have]
    done = parts - len(running)
    if progress:
        progress(done, parts)
    while running:
        ready, running = ray.wait(running, num_returns=1)
        for name, data in ray.get(ready[0]).items():
            with atomic_path(out / name) as tmp:
                tmp.write_bytes(data)
        done += 1
        if progress:
            progress(done, parts)
    return build_dataset(out, parts, seed, config, spec)
