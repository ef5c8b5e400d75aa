"""The samples x views visibility matrix: built over all cores with progress, cached on disk by content."""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from vpdrake import __version__
from vpdrake.util.folders import cache_dir

ProgressFn = Callable[[int, int], None]

_WORKER: dict = {}


@dataclass(frozen=True)
class VisibilityMatrix:
    """Boolean (n_samples, n_views) CSC matrix: column j = samples measured by view j."""

    matrix: sp.csc_matrix
    key: str

    @property
    def shape(self) -> tuple[int, int]:
        return self.matrix.shape

    def column(self, j: int) -> np.ndarray:
        """Sample indices (sorted) measured by view j."""
        m = self.matrix
        return m.indices[m.indptr[j]:m.indptr[j + 1]]


def cache_key(engine, poses: np.ndarray, qs: np.ndarray | None) -> str:
    """Hash of everything the matrix depends on: mesh, pose, sensor, camera model, samples, views, joints."""
    h = hashlib.sha256()
    wp = engine.workpiece
    h.update(np.ascontiguousarray(wp.mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(wp.mesh.faces, dtype=np.int64).tobytes())
    h.update(np.asarray(wp.X_WP(), dtype=np.float64).tobytes())
    meta = {"sensor": engine.spec.to_dict(), "camera": engine.camera_model,
            "occlusion_width": engine.occlusion_spec.width, "cell": engine.config.to_dict(),
            "spacing": engine.samples.spacing, "version": __version__}
    for k in ("workpiece", "workpiece_pose", "noise", "noise_seed"):
        meta["cell"].pop(k, None)  # geometry above, and the occlusion images are noise-free
    h.update(json.dumps(meta, sort_keys=True, default=str).encode())
    h.update(np.ascontiguousarray(engine.samples.points).tobytes())
    h.update(np.ascontiguousarray(poses, dtype=np.float64).tobytes())
    h.update(b"none" if qs is None else np.ascontiguousarray(qs, dtype=np.float64).tobytes())
    return h.hexdigest()[:32]


def _init_worker(config, workpiece, spec, samples, occlusion_width, camera_model) -> None:
    from vpdrake.coverage.engine import CoverageEngine

    _WORKER["engine"] = CoverageEngine(config, workpiece, spec, samples=samples,
                                       occlusion_width=occlusion_width, camera_model=camera_model)


def _joints(qs: np.ndarray | None, i: int) -> np.ndarray | None:
    """Row i of qs, or None (the sensor alone) where qs is None or the row is NaN."""
    if qs is None or not np.all(np.isfinite(qs[i])):
        return None
    return qs[i]


def _measure_chunk(start: int, poses: np.ndarray, qs: np.ndarray | None) -> tuple[int, list[np.ndarray]]:
    engine = _WORKER["engine"]
    cols = [np.flatnonzero(engine.measure(X, _joints(qs, i))).astype(np.int32)
            for i, X in enumerate(poses)]
    return start, cols


def _to_csc(cols: list[np.ndarray], n_samples: int) -> sp.csc_matrix:
    indptr = np.zeros(len(cols) + 1, dtype=np.int64)
    indptr[1:] = np.cumsum([len(c) for c in cols])
    indices = np.concatenate(cols) if cols else np.zeros(0, dtype=np.int32)
    data = np.ones(len(indices), dtype=bool)
    return sp.csc_matrix((data, indices, indptr), shape=(n_samples, len(cols)))


def build_visibility_matrix(engine, poses: np.ndarray, qs: np.ndarray | None = None, *,
                            workers: int | None = None, use_cache: bool = True,
                            progress: ProgressFn | None = None, chunk: int = 24) -> VisibilityMatrix:
    """Measure every view into a sparse matrix: the robot at qs[j], or the sensor alone where qs is None / row j NaN."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 4, 4)
    key = cache_key(engine, poses, qs)
    path = cache_dir() / "visibility" / f"{key}.npz"
    if use_cache and path.is_file():
        m = sp.load_npz(path).tocsc()
        if progress:
            progress(len(poses), len(poses))
        return VisibilityMatrix(m, key)
    n = len(poses)
    workers = workers if workers is not None else (os.cpu_count() or 1)
    # Each worker process builds its own Drake cell (a couple of seconds): only worth it for many views.
    workers = max(1, min(workers, n // (2 * chunk) or 1))
    cols: list[np.ndarray | None] = [None] * n
    done = 0
    if workers == 1:
        for j in range(n):
            cols[j] = np.flatnonzero(engine.measure(poses[j], _joints(qs, j))).astype(np.int32)
            done += 1
            if progress:
                progress(done, n)
    else:
        import multiprocessing as mp

        args = (engine.config, engine.workpiece, engine.spec, engine.samples, engine.occlusion_spec.width,
                engine.camera_model)
        with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_init_worker,
                                 initargs=args) as pool:
            futures = [pool.submit(_measure_chunk, s, poses[s:s + chunk], None if qs is None else qs[s:s + chunk])
                       for s in range(0, n, chunk)]
            for f in as_completed(futures):
                start, chunk_cols = f.result()
                cols[start:start + len(chunk_cols)] = chunk_cols
                done += len(chunk_cols)
                if progress:
                    progress(done, n)
    m = _to_csc(cols, len(engine.samples))  # type: ignore[arg-type]
    if use_cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".tmp{os.getpid()}.npz")
        sp.save_npz(tmp, m)
        os.replace(tmp, path)
    return VisibilityMatrix(m, key)
