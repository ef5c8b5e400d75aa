"""Plan a catalogue of parts (`vpdrake batch`): one program folder per part and a summary.json beside them.

A catalogue is a YAML list of `{workpiece: NAME|FILE, units: m|mm, pose: [x, y, z, r, p, y],
options: {views: K | coverage: C, planner, candidates, time_limit}}`, all but `workpiece` optional;
a relative mesh path is read relative to the catalogue's folder. Each part's folder is named after
its mesh (made safe, unique ignoring case, never outside the batch folder: `part_folder_name`),
checked before any work (`check_part_folders`) and replaced as a whole when the part is planned.
A part that fails is one line in the summary and the others go on. Each finished part's folder holds `batch.json` (its summary entry
and a hash of its inputs: the entry, the mesh's bytes and vpdrake's version), so a re-run, also after
an interrupt, skips the parts already done with the same inputs.

On Ray (`backend="ray"`) each part is one task of one CPU (its visibility built in that process); the
driver loads the meshes and writes every file, so the workers need no shared file system.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from vpdrake import __version__
from vpdrake.util.atomic import replace_folder, write_json_atomic
from vpdrake.util.errors import VpdrakeError

log = logging.getLogger(__name__)

SUMMARY = "summary.json"
RECORD = "batch.json"
UNITS = ("m", "mm")
PLANNERS = ("greedy", "ilp")
# Option -> (type, default), as `vpdrake plan` takes them.
OPTIONS: dict[str, tuple[type, Any]] = {"views": (int, None), "coverage": (float, None), "planner": (str, "ilp"),
                                        "candidates": (str, "surface"), "time_limit": (float, 10.0)}
PartDone = Callable[[dict], None]


@dataclass(frozen=True)
class CatalogueEntry:
    """One part of a catalogue, validated; `folder` is its program folder's name (unique in the catalogue)."""

    workpiece: str
    folder: str
    units: str = "m"
    pose: tuple[float, ...] | None = None
    options: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"workpiece": self.workpiece, "units": self.units,
                "pose": list(self.pose) if self.pose is not None else None, "options": dict(sorted(self.options.items()))}


def _entry(raw: Any, i: int, base: Path) -> CatalogueEntry:
    """Entry i (1-based, for messages) of the catalogue, checked; mesh paths made absolute."""
    from vpdrake.planning.pipeline import CANDIDATE_SETS

    where = f"catalogue entry {i}"
    if isinstance(raw, str):
        raw = {"workpiece": raw}
    if not isinstance(raw, dict) or not isinstance(raw.get("workpiece"), str) or not raw["workpiece"].strip():
        raise VpdrakeError(f"{where}: give a mapping with `workpiece: NAME|FILE` (and optional units, pose, options)")
    unknown = set(raw) - {"workpiece", "units", "pose", "options"}
    if unknown:
        raise VpdrakeError(f"{where}: unknown keys {sorted(unknown)}; use workpiece, units, pose, options")
    units = raw.get("units", "m")
    if units not in UNITS:
        raise VpdrakeError(f"{where}: units {units!r}; use m or mm")
    pose = raw.get("pose")
    if pose is not None:
        if not (isinstance(pose, list) and len(pose) == 6
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in pose)):
            raise VpdrakeError(f"{where}: pose must be six numbers [x, y, z, roll, pitch, yaw] (m, rad)")
        if not all(math.isfinite(v) for v in pose):
            raise VpdrakeError(f"{where}: pose {[float(v) for v in pose]} holds NaN or infinity; give six finite "
                               "numbers [x, y, z, roll, pitch, yaw] (m, rad)")
        pose = tuple(float(v) for v in pose)
    options = raw.get("options") or {}
    if not isinstance(options, dict) or set(options) - set(OPTIONS):
        raise VpdrakeError(f"{where}: options must be a mapping of {', '.join(OPTIONS)}")
    if "views" in options and "coverage" in options:
        raise VpdrakeError(f"{where}: give options.views or options.coverage, not both")
    for key, value in options.items():
        kind = OPTIONS[key][0]
        if isinstance(value, bool) or not isinstance(value, (int, float) if kind is float else kind):
            raise VpdrakeError(f"{where}: options.{key} {value!r} must be a{'n' if kind is int else ''} {kind.__name__}")
        if kind is float and not math.isfinite(value):
            raise VpdrakeError(f"{where}: options.{key} is {value!r}; give a finite number")
    if options.get("views", 1) < 1 or not 0 < options.get("coverage", 0.5) <= 1 or options.get("time_limit", 1) <= 0:
        raise VpdrakeError(f"{where}: views must be at least 1, coverage in (0, 1], time_limit positive")
    if options.get("planner", "ilp") not in PLANNERS or options.get("candidates", "surface") not in CANDIDATE_SETS:
        raise VpdrakeError(f"{where}: planner is one of {', '.join(PLANNERS)} and candidates one of "
                           f"{', '.join(CANDIDATE_SETS)}")
    name = raw["workpiece"].strip()
    path = Path(name).expanduser()
    if not path.is_absolute() and (base / path).exists():
        name = str((base / path).resolve())
    return CatalogueEntry(name, "", units, pose, dict(options))


# Names a part's folder may not take: the batch's own files beside the part folders.
RESERVED = (SUMMARY, RECORD)


def part_folder_name(workpiece: str, taken: set[str]) -> str:
    """A folder name for a part, inside the batch folder and unlike every name in `taken` (compared ignoring case,
    as a case-insensitive file system would), which it joins: the mesh's stem (or the bundled name) made safe
    ([A-Za-z0-9_.-], no leading dot: never `..`, never hidden), then -2, -3, ... where taken."""
    from vpdrake.util.names import sanitize_name

    name = Path(workpiece).name
    stem = Path(name).stem if Path(name).suffix else name
    base = sanitize_name(stem).lstrip(".").rstrip(".") or "part"
    folder, k = base, 1
    while folder.lower() in taken or folder.lower() in {r.lower() for r in RESERVED}:
        k += 1
        folder = f"{base}-{k}"
    taken.add(folder.lower())
    return folder


def _yaml_problem(e: yaml.YAMLError) -> str:
    """A YAML error on one line: what is wrong and where (line, column)."""
    problem = getattr(e, "problem", None) or (str(e).splitlines() or [type(e).__name__])[0]
    mark = getattr(e, "problem_mark", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    return " ".join(f"{where}{problem}".split())


def load_catalogue(path: str | Path) -> list[CatalogueEntry]:
    """The parts of a catalogue file, each with a unique folder name (a part listed twice gets -2, -3, ...)."""
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as e:
        raise VpdrakeError(f"catalogue {path}: {e.strerror or e}; give a readable YAML file") from None
    except UnicodeDecodeError:
        raise VpdrakeError(f"catalogue {path} is not UTF-8 text; give a YAML file") from None
    except yaml.YAMLError as e:
        raise VpdrakeError(f"catalogue {path} is not valid YAML ({_yaml_problem(e)}); fix it") from None
    if not isinstance(raw, list) or not raw:
        raise VpdrakeError(f"catalogue {path}: expected a non-empty YAML list of parts (- workpiece: NAME|FILE)")
    entries, taken = [], set()
    for i, item in enumerate(raw, start=1):
        e = _entry(item, i, path.resolve().parent)
        entries.append(replace(e, folder=part_folder_name(e.workpiece, taken)))
    return entries


def check_part_folders(entries: list[CatalogueEntry], out: str | Path) -> None:
    """Before any work: each part's folder in out is new, empty or a part folder a batch wrote (it is replaced
    as a whole), inside out, not a link; raises VpdrakeError naming the first that is not."""
    from vpdrake.util.folders import is_vpdrake_output

    out = Path(out)
    for e in entries:
        folder = out / e.folder
        if Path(e.folder).name != e.folder or e.folder in ("", ".", ".."):
            raise VpdrakeError(f"part folder {e.folder!r} would not be inside {out}; rename the part")
        if folder.is_symlink():
            raise VpdrakeError(f"{folder}: is a symbolic link; a part's folder is replaced as a whole, so remove "
                               "the link or choose another --out")
        if folder.exists() and not folder.is_dir():
            raise VpdrakeError(f"{folder}: exists and is not a folder; remove it or choose another --out")
        if folder.is_dir() and not is_vpdrake_output(folder, "part"):
            raise VpdrakeError(f"{folder}: is a folder a batch did not write (no batch.json or plan.json of "
                               "vpdrake's); it would be replaced, so move its files away or choose another --out")


def inputs_digest(entry: CatalogueEntry) -> str:
    """Hash of a part's inputs: its entry, its mesh's bytes and vpdrake's version."""
    h = hashlib.sha256(json.dumps({**entry.as_dict(), "version": __version__}, sort_keys=True).encode())
    mesh = Path(entry.workpiece)
    if mesh.is_file():
        h.update(mesh.read_bytes())
    return h.hexdigest()


def _one_line(e: BaseException) -> str:
    """An error as one line: a VpdrakeError's message, else the exception's type and first line."""
    lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
    text = " ".join(" ".join(lines).split()) if isinstance(e, VpdrakeError) else (lines[0] if lines else "")
    return text if isinstance(e, VpdrakeError) else f"{type(e).__name__}: {text}" if text else type(e).__name__


def _load(entry: CatalogueEntry):
    """The cell, workpiece and sensor of an entry, as `vpdrake plan` loads them."""
    from vpdrake.cell.config import CellConfig
    from vpdrake.cell.sensor import load_sensor_spec
    from vpdrake.mesh.workpieces import load_workpiece

    config = CellConfig()
    wp = load_workpiece(entry.workpiece, units=entry.units, pose=entry.pose, table_z=config.table.top_z)
    config = replace(config, workpiece=str(wp.source), workpiece_units=entry.units,
                     workpiece_pose=tuple(wp.pose_xyzrpy))
    return config, wp, load_sensor_spec(config.sensor_file)


def plan_loaded(config, workpiece, spec, options: dict, workers: int | None = None) -> tuple[dict, dict[str, bytes]]:
    """Plan, verify and export one loaded part; (its figures, its program files' bytes). Raises on failure."""
    import numpy as np

    from vpdrake.coverage.scoring import seed_voxel_coverage
    from vpdrake.exports.plan_files import write_plan_outputs
    from vpdrake.exports.view_clouds import simulated_view_clouds
    from vpdrake.planning.pipeline import plan_inspection
    from vpdrake.planning.time_budget import TimeBudget

    o = {k: options.get(k, default) for k, (_, default) in OPTIONS.items()}
    coverage = o["coverage"] if o["coverage"] is not None else (None if o["views"] else 0.95)
    plan = plan_inspection(config, workpiece, spec, views=o["views"], coverage=coverage, planner=o["planner"],
                           candidates=o["candidates"], budget=TimeBudget(o["time_limit"]),
                           visibility_workers=workers)
    if not all(plan.verified.values()):
        failed = [k for k, v in plan.verified.items() if not v]
        raise VpdrakeError(f"the plan failed verification ({', '.join(failed)}); try another pose or candidates")
    poses, joints = np.array([v.X_WS for v in plan.views]), np.array([v.joints for v in plan.views])
    seed_voxel = seed_voxel_coverage(plan.prepared.engine, poses)
    points = simulated_view_clouds(config, workpiece, spec, joints)
    tmp = Path(tempfile.mkdtemp(prefix="vpdrake-batch-"))
    try:
        files = write_plan_outputs(tmp / "program", plan, workpiece, spec, config, candidates=o["candidates"],
                                   planner=o["planner"], seed_voxel=seed_voxel, view_points=points)
        contents = {f.name: f.read_bytes() for f in files}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    figures = {"views": len(plan.views), "coverage": {**{k: float(v) for k, v in plan.coverage.items()},
                                                       "seed_voxel": float(seed_voxel)},
               "cycle_time_s": float(plan.path.timeline.cycle["total_s"])}
    return figures, contents


def _plan_task(config, workpiece, spec, options: dict,
               workers: int | None) -> tuple[dict | None, dict, str | None, float]:
    """plan_loaded, its error caught and its time taken: (figures, files, None, s) or (None, {}, error line, s)."""
    t0 = time.perf_counter()
    try:
        figures, files = plan_loaded(config, workpiece, spec, options, workers)
        return figures, files, None, time.perf_counter() - t0
    except Exception as e:  # a part's failure of any kind is that part's line, not the batch's end
        log.debug("part failed", exc_info=True)
        return None, {}, _one_line(e), time.perf_counter() - t0


def _write_part(folder: Path, files: dict[str, bytes], record: dict) -> None:
    """The part's folder replaced as a whole (no file of an earlier run left in it): the plan files and batch.json."""
    with replace_folder(folder) as tmp:
        for name, data in files.items():
            (tmp / name).write_bytes(data)
        (tmp / RECORD).write_text(json.dumps(record, indent=2, allow_nan=False) + "\n")


def _done(folder: Path, digest: str) -> dict | None:
    """The stored record of a part already planned with these inputs, or None."""
    try:
        record = json.loads((folder / RECORD).read_text())
    except (OSError, ValueError):
        return None
    if isinstance(record, dict) and record.get("ok") and record.get("inputs_sha256") == digest \
            and (folder / "plan.json").is_file():
        return record
    return None


def _record(entry: CatalogueEntry, digest: str, seconds: float, figures: dict | None, error: str | None) -> dict:
    base = {"workpiece": entry.workpiece, "folder": entry.folder, "ok": error is None, "error": error,
            "views": None, "coverage": None, "cycle_time_s": None}
    return {**base, **(figures or {}), "seconds": round(seconds, 3), "inputs_sha256": digest,
            "inputs": entry.as_dict()}


def run_batch(entries: list[CatalogueEntry], out: str | Path, *, backend: str = "local",
              part_done: PartDone | None = None) -> list[dict]:
    """Plan every entry into out/<folder>/ and write out/summary.json (rewritten as each part ends); the records.

    `backend`: "local" (one part after another, each visibility build over all cores) or "ray" (one Ray
    task per part; needs a connected driver, vpdrake.util.cluster.ray_cluster).
    """
    out = Path(out)
    check_part_folders(entries, out)
    out.mkdir(parents=True, exist_ok=True)
    records: dict[int, dict] = {}

    def finish(i: int, record: dict) -> None:
        records[i] = record
        write_json_atomic(out / SUMMARY, [records[k] for k in sorted(records)])
        if part_done:
            part_done(record)

    pending = []
    for i, entry in enumerate(entries):
        digest = inputs_digest(entry)
        folder = out / entry.folder
        previous = _done(folder, digest)
        if previous is not None:
            finish(i, {**previous, "reused": True})
        else:
            (folder / RECORD).unlink(missing_ok=True)  # an older result, for other inputs, is no longer valid
            pending.append((i, entry, digest))
    submit = _ray_parts if backend == "ray" else _local_parts
    for i, entry, digest, seconds, figures, files, error in submit(pending):
        record = {**_record(entries[i], digest, seconds, figures, error), "reused": False}
        if error is None:
            _write_part(out / entry.folder, files, record)
        finish(i, record)
    return [records[k] for k in sorted(records)]


def _local_parts(pending: list):
    """(index, entry, digest, seconds, figures, files, error) of each part, planned here, one after another."""
    for i, entry, digest in pending:
        t0 = time.perf_counter()
        try:
            loaded = _load(entry)
        except Exception as e:
            yield i, entry, digest, time.perf_counter() - t0, None, {}, _one_line(e)
            continue
        figures, files, error, _ = _plan_task(*loaded, entry.options, None)
        yield i, entry, digest, time.perf_counter() - t0, figures, files, error


def _ray_parts(pending: list):
    """The same as _local_parts, each part a Ray task of one CPU; results as they finish."""
    import ray

    # One CPU per part: its visibility build stays in the task's process (no pool inside a worker).
    task = ray.remote(num_cpus=1, max_retries=2)(_plan_task)
    running: dict = {}
    for i, entry, digest in pending:
        t0 = time.perf_counter()
        try:
            loaded = _load(entry)  # here, so a worker needs neither the mesh file nor the catalogue
        except Exception as e:
            yield i, entry, digest, time.perf_counter() - t0, None, {}, _one_line(e)
            continue
        running[task.remote(*loaded, entry.options, 1)] = (i, entry, digest, time.perf_counter() - t0)
    while running:
        ready, _ = ray.wait(list(running), num_returns=1)
        i, entry, digest, load_s = running.pop(ready[0])
        try:
            figures, files, error, seconds = ray.get(ready[0])
        except ray.exceptions.RayError as e:  # the worker died more often than Ray retries
            figures, files, error, seconds = None, {}, f"the Ray worker planning it failed: {_one_line(e)}", 0.0
        # The part's own time (loading here, planning there), not its wait in the queue.
        yield i, entry, digest, load_s + seconds, figures, files, error
