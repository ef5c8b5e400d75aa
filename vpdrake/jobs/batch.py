"""Plan a catalogue of parts (`vpdrake batch`): one program folder per part and a summary.json beside them.

A catalogue is a YAML list of `{workpiece: NAME|FILE, units: m|mm, pose: [x, y, z, r, p, y],
options: {views: K | coverage: C, planner, candidates, time_limit}}`, all but `workpiece` optional
(a bare string is a workpiece); a relative mesh path is read relative to the catalogue's folder. Each
entry is read into its schema (`_EntryFile`, `PartOptions`) by vpdrake.util.typed_yaml before any
work: an unknown key, a wrong type, a value out of range or a key given twice is one line naming the
entry, the key and what it must be. Each part's folder is named after its mesh (made safe, unique
ignoring case, never outside the batch folder: `part_folder_name`), checked before any work
(`check_part_folders`) and replaced as a whole when the part is planned. A part is planned and written
by the workflow `vpdrake plan` runs (vpdrake.jobs.plan_job), so its folder holds the same files. A part
that fails is one line in the summary and the others go on. Each finished part's folder holds
`batch.json` (its summary entry and a hash of its inputs: the entry, the mesh's bytes and vpdrake's
version), so a re-run, also after an interrupt, skips the parts already done with the same inputs.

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
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Annotated, Any, Literal, get_args

from vpdrake import __version__
from vpdrake.jobs.plan_job import PlanRequest, coverage_target, load_part, plan_part, write_part
from vpdrake.planning.pipeline import CANDIDATE_SETS
from vpdrake.planning.time_budget import DEFAULT_TIME_LIMIT_S
from vpdrake.util.atomic import replace_folder, write_json_atomic
from vpdrake.util.errors import VpdrakeError
from vpdrake.util.typed_yaml import Must, Range, from_data, one_line, read_yaml, show

log = logging.getLogger(__name__)

SUMMARY = "summary.json"
RECORD = "batch.json"
PartDone = Callable[[dict], None]

# --- the catalogue's schema (vpdrake.util.typed_yaml reads an entry into it: one line per refusal)

Planner = Literal["greedy", "ilp"]
PLANNERS: tuple[str, ...] = get_args(Planner)
Units = Literal["m", "mm"]
UNITS: tuple[str, ...] = get_args(Units)
# The cell file's bound on a pose; the Must only words it (type and Range check it) as users know it: "six numbers".
_SIX = "six numbers [x, y, z, roll, pitch, yaw] (m, rad), each in [-100, 100]"
_Pose = Annotated[tuple[float, float, float, float, float, float], Range(-100.0, 100.0), Must(lambda _: True, _SIX)]
_Candidates = Annotated[str, Must(lambda v: v in CANDIDATE_SETS, "one of " + ", ".join(map(repr, CANDIDATE_SETS)))]


@dataclass(frozen=True)
class PartOptions:
    """An entry's `options:`, as `vpdrake plan` takes them (--views K | --coverage C, --planner, ...)."""

    views: Annotated[int, Range(1, None)] | None = None
    coverage: Annotated[float, Range(0.0, 1.0, lo_open=True)] | None = None
    planner: Planner = "ilp"
    candidates: _Candidates = "surface"
    time_limit: Annotated[float, Range(0.0, None, lo_open=True, unit="s")] = DEFAULT_TIME_LIMIT_S


@dataclass(frozen=True)
class _EntryFile:
    """An entry as the catalogue writes it (a bare string is its `workpiece`)."""

    workpiece: Annotated[str, one_line(4096)]
    units: Units = "m"
    pose: _Pose | None = None
    options: PartOptions = field(default_factory=PartOptions)


@dataclass(frozen=True)
class CatalogueEntry:
    """One part of a catalogue, validated; `folder` is its program folder's name (unique in the catalogue).

    `options` holds only the keys the entry gives (so its hash, `inputs_digest`, stays that of what was written)."""

    workpiece: str
    folder: str
    units: str = "m"
    pose: tuple[float, ...] | None = None
    options: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict:
        """The entry as summary.json's `inputs` and the inputs' hash hold it."""
        return {"workpiece": self.workpiece, "units": self.units, "pose": list(self.pose) if self.pose is not None
                else None, "options": dict(sorted(self.options.items()))}


def _refuse_non_finite(raw: Any, where: str, key: str = "") -> None:
    """VpdrakeError for the first NaN or infinity in an entry: said as such, where the schema would only say
    "must be a number" (YAML's .nan and .inf read as numbers)."""
    if isinstance(raw, dict):
        for k, v in raw.items():
            _refuse_non_finite(v, where, f"{key}{k}.")
    elif isinstance(raw, list):
        if any(isinstance(v, float) and not math.isfinite(v) for v in raw):
            raise VpdrakeError(f"{where}: {key[:-1]} {show(raw)} holds NaN or infinity; give finite numbers")
    elif isinstance(raw, float) and not math.isfinite(raw):
        raise VpdrakeError(f"{where}: {key[:-1]} is {raw!r}; give a finite number")


def _entry(raw: Any, where: str, base: Path) -> CatalogueEntry:
    """One catalogue entry, every key checked (`where` names it in messages); a mesh path made absolute."""
    if isinstance(raw, str):
        raw = {"workpiece": raw}
    _refuse_non_finite(raw, where)
    e = from_data(raw, _EntryFile, where)
    if e.options.views is not None and e.options.coverage is not None:
        raise VpdrakeError(f"{where}: give options.views or options.coverage, not both")
    given = raw.get("options") or {}
    name = e.workpiece.strip()
    path = Path(name).expanduser()
    if not path.is_absolute() and (base / path).exists():
        name = str((base / path).resolve())
    pose = tuple(float(v) for v in e.pose) if e.pose is not None else None  # floats: the hash as ever
    return CatalogueEntry(name, "", e.units, pose, {f.name: getattr(e.options, f.name)
                                                       for f in fields(PartOptions) if f.name in given})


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


def _label(item: Any) -> str:
    """An entry's workpiece as its messages name it after its number, where it gives one."""
    name = item if isinstance(item, str) else item.get("workpiece") if isinstance(item, dict) else None
    return f" ({show(name)})" if isinstance(name, str) else ""


def load_catalogue(path: str | Path) -> list[CatalogueEntry]:
    """The parts of a catalogue file, each with a unique folder name (a part listed twice gets -2, -3, ...);
    VpdrakeError in one line naming the entry, the key and the fix for the first thing wrong."""
    path = Path(path)
    where = f"catalogue {path}"
    raw = read_yaml(path, where)  # also refuses a key given twice in one entry
    if not isinstance(raw, list) or not raw:
        raise VpdrakeError(f"{where}: expected a non-empty YAML list of parts (- workpiece: NAME|FILE)")
    entries, taken = [], set()
    for i, item in enumerate(raw, start=1):
        e = _entry(item, f"{where}: entry {i}{_label(item)}", path.resolve().parent)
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
    """The cell, workpiece and sensor of an entry, as `vpdrake plan` loads them (the seed's cell)."""
    return load_part(entry.workpiece, units=entry.units, pose=entry.pose)


def plan_loaded(config, workpiece, spec, options: dict, workers: int | None = None) -> tuple[dict, dict[str, bytes]]:
    """Plan, verify and export one loaded part as `vpdrake plan` does (vpdrake.jobs.plan_job); (its figures, its
    program files' bytes). Raises on failure."""
    o = PartOptions(**options)
    request = PlanRequest(views=o.views, coverage=coverage_target(o.views, o.coverage), planner=o.planner,
                          candidates=o.candidates, time_limit=o.time_limit, workers=workers)
    plan = plan_part(config, workpiece, spec, request)
    # Written here and sent back as bytes: on Ray the driver writes the part's folder, not the worker.
    tmp = Path(tempfile.mkdtemp(prefix="vpdrake-batch-"))
    try:
        written = write_part(tmp / "program", plan, config, workpiece, spec, request,
                             retry="pose or options.candidates")
        contents = {f.name: f.read_bytes() for f in written.files}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    figures = {"views": len(plan.views), "coverage": {**{k: float(v) for k, v in plan.coverage.items()},
                                                       "seed_voxel": float(written.seed_voxel)},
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
