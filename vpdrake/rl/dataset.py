"""The generalist's training data: generated parts placed on the table, each with what training needs.

`build_dataset(out, parts, seed)` writes per part `meshes/<name>.obj` (m, part frame) and
`parts/<name>.npz`: its pose, the part-relative actions after the roll search (poses, reachability
mask, joints), the surface samples (for the voxel observation) and the visibility of every reachable
action with the robot rendered, bit-packed (training rewards come from it instead of re-rendering:
the same engine renders the same pose and joints, so it is what a rendered episode would measure).
A part already in the folder with the same recipe is kept, so an interrupted build resumes.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from vpdrake.cell.config import CellConfig
from vpdrake.cell.sensor import SensorSpec
from vpdrake.mesh.loading import write_obj_with_normals
from vpdrake.mesh.part_generator import generate_part
from vpdrake.mesh.workpieces import Workpiece, load_workpiece
from vpdrake.rl.generalist.actions import N_DIRECTIONS
from vpdrake.util.atomic import atomic_path, write_json_atomic
from vpdrake.util.errors import VpdrakeError

log = logging.getLogger(__name__)

# Bump when what a part file holds or how it is computed changes: older files are rebuilt.
DATASET_VERSION = 1
# Training samples every 8 mm instead of the planner's 4: each sample stands for the same area
# (systematic sampling), so coverage fractions agree to well under a point at a quarter of the samples.
TRAIN_SPACING_M = 0.008
# A placement whose part less than this share of the actions can reach is drawn again (at the edge of reach).
MIN_REACHABLE_SHARE = 0.1
MAX_ATTEMPTS = 12


@dataclass(frozen=True)
class PartData:
    """One part of the dataset, as training reads it (arrays in the world frame, m)."""

    name: str
    poses: np.ndarray        # (A, 4, 4) X_WS of each action (the roll the search kept)
    mask: np.ndarray         # (A,) reachable
    joints: np.ndarray       # (A, 6) configuration per reachable action (NaN elsewhere)
    points: np.ndarray       # (n, 3) surface samples
    normals: np.ndarray      # (n, 3)
    weights: np.ndarray      # (n,) area of each inspectable sample (0 on the table), m^2
    bounds: np.ndarray       # (2, 3) world AABB of the part
    visibility: np.ndarray   # (A, n) bool: samples each action measures with the robot rendered

    def coverage(self, covered: np.ndarray) -> float:
        """Fraction of the inspectable area a sample mask (n,) covers."""
        return float(self.weights[covered].sum() / self.weights.sum())


def part_recipe(seed: int, index: int, n_directions: int = N_DIRECTIONS) -> dict:
    """What decides a part file's content; a file with another recipe is rebuilt."""
    return {"version": DATASET_VERSION, "seed": int(seed), "index": int(index), "spacing_m": TRAIN_SPACING_M,
            "n_directions": int(n_directions)}


def load_part(path: Path) -> PartData:
    """Read one part file written by build_part."""
    with np.load(path) as z:
        n = len(z["weights"])
        vis = np.unpackbits(z["visibility_bits"], axis=1, count=n).astype(bool)
        return PartData(str(z["name"]), z["poses"], z["mask"], z["joints"], z["points"].astype(np.float64),
                        z["normals"].astype(np.float64), z["weights"].astype(np.float64), z["bounds"], vis)


def _recipe_of(path: Path) -> dict | None:
    try:
        with np.load(path) as z:
            # Version-1 files written before the direction count was a parameter all had the default.
            return {"n_directions": N_DIRECTIONS, **json.loads(str(z["recipe"]))}
    except (OSError, ValueError, KeyError):
        return None


def place_part(config: CellConfig, spec: SensorSpec, seed: int, index: int, mesh_dir: Path,
               first_attempt: int = 0) -> tuple[Workpiece, int]:
    """The part's first draw from `first_attempt` on that the cell's sanity checks accept; (workpiece, attempt)."""
    from vpdrake.cell.sanity import check_cell

    base_xy = tuple(config.robot_base_xyzrpy[:2])
    for attempt in range(first_attempt, MAX_ATTEMPTS):
        part = generate_part(seed, index, base_xy, config.table.top_z, attempt)  # type: ignore[arg-type]
        path = write_obj_with_normals(part.mesh, mesh_dir / f"{part.name}.obj", header=f"vpdrake generated {part.name}")
        wp = load_workpiece(path, pose=part.pose_xyzrpy, table_z=config.table.top_z)
        try:
            check_cell(config, wp, spec)
        except VpdrakeError as e:
            log.info("%s attempt %d refused: %s", part.name, attempt, e)
            path.unlink()
            continue
        return wp, attempt
    raise RuntimeError(f"part {index} of seed {seed}: no accepted placement in {MAX_ATTEMPTS} draws")


def build_part(config: CellConfig, spec: SensorSpec, seed: int, index: int, out: Path,
               n_directions: int = N_DIRECTIONS) -> Path:
    """Generate, place, check reach and render part `index`; returns its .npz path."""
    from vpdrake.coverage.engine import CoverageEngine
    from vpdrake.rl.generalist.actions import build_actions
    from vpdrake.views.reachability import ReachabilityChecker
    from vpdrake.views.roll_search import search_rolls

    mesh_dir = out / "meshes"
    mesh_dir.mkdir(parents=True, exist_ok=True)
    attempt = 0
    while True:
        wp, attempt = place_part(config, spec, seed, index, mesh_dir, attempt)
        engine = CoverageEngine(replace(config, noise=False), wp, spec, spacing=TRAIN_SPACING_M)
        checker = ReachabilityChecker(config, wp, spec)
        bounds = wp.mesh_in_world().bounds
        actions = build_actions(engine.samples.points, bounds, spec, n_directions)
        found = search_rolls(checker, actions.candidates())
        mask = np.array([r.reachable for r in found.reaches])
        if mask.sum() >= MIN_REACHABLE_SHARE * len(mask):
            break
        log.info("%s: only %d reachable actions, drawn again", wp.name, int(mask.sum()))
        wp.source.unlink()
        attempt += 1
    s = engine.samples
    joints = np.full((len(mask), 6), np.nan)
    vis = np.zeros((len(mask), len(s)), dtype=bool)
    for a in np.flatnonzero(mask):
        joints[a] = found.reaches[a].q
        vis[a] = engine.measure(found.candidates.poses[a], joints[a])
    path = out / "parts" / f"{wp.name}.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(
            f, name=wp.name, recipe=json.dumps(part_recipe(seed, index, n_directions)), mesh=wp.source.name,
            pose=np.array(wp.pose_xyzrpy), poses=found.candidates.poses, mask=mask, joints=joints,
            points=s.points.astype(np.float32), normals=s.normals.astype(np.float32),
            weights=(s.areas * s.inspectable).astype(np.float32), bounds=bounds,
            visibility_bits=np.packbits(vis, axis=1))
    return path


def existing_parts(out: Path, seed: int, n_directions: int = N_DIRECTIONS) -> dict[int, Path]:
    """Part files in `out` built with this seed and the current recipe, by index."""
    found = {}
    for path in sorted((out / "parts").glob("*.npz")):
        recipe = _recipe_of(path)
        if recipe and recipe == part_recipe(seed, recipe.get("index", -1), n_directions):
            found[int(recipe["index"])] = path
    return found


def build_dataset(out: Path, parts: int, seed: int, config: CellConfig, spec: SensorSpec,
                  progress: Callable[[int, int], None] | None = None, n_directions: int = N_DIRECTIONS) -> dict:
    """Build (or finish) a dataset of `parts` generated parts (n_directions x the stand-offs actions each);
    writes out/dataset.json and returns it."""
    out = Path(out)
    if parts < 1:
        raise VpdrakeError("--parts must be at least 1")
    have = existing_parts(out, seed, n_directions)
    done = [have[i] for i in range(parts) if i in have]
    if progress:
        progress(len(done), parts)
    for i in range(parts):
        if i in have:
            continue
        done.append(build_part(config, spec, seed, i, out, n_directions))
        index = _index(seed, parts, n_directions, done)
        write_json_atomic(out / "dataset.json", index)  # after each part: an interrupted build says how far it got
        if progress:
            progress(len(done), parts)
    index = _index(seed, parts, n_directions, done)
    write_json_atomic(out / "dataset.json", index)
    return index


def _index(seed: int, parts: int, n_directions: int, done: list[Path]) -> dict:
    """dataset.json: the recipe, the part files and the held-out parts."""
    return {"seed": seed, "version": DATASET_VERSION, "spacing_m": TRAIN_SPACING_M, "n_directions": n_directions,
            "parts_requested": parts, "parts": sorted(p.name for p in done), "held_out": held_out_names()}


def held_out_names() -> list[str]:
    """The parts never generated nor trained on: the bundled catalog and the seed paper's two meshes."""
    from vpdrake.mesh.workpieces import bundled_names
    from vpdrake.util.folders import SEED_MESHES_DIR

    return bundled_names() + sorted(p.name for p in SEED_MESHES_DIR.glob("*.STL"))


def dataset_files(folder: Path) -> list[Path]:
    """The part files a dataset folder's dataset.json lists."""
    folder = Path(folder)
    index = folder / "dataset.json"
    if not index.is_file():
        raise VpdrakeError(f"{index} not found; build the dataset with `vpdrake dataset build --out {folder}`")
    names = json.loads(index.read_text())["parts"]
    return [folder / "parts" / n for n in names]
