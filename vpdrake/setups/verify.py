"""`vpdrake verify FOLDER` for a multi-setup plan: every setup's program verified as its own folder, then the
union of what their replays measured against the whole-surface coverage the top plan.json claims."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from vpdrake.controllers import Check
from vpdrake.util.errors import VpdrakeError

COVERAGE_TOLERANCE = 0.005  # of the whole area, absolute (as a setup's own coverage check)
CYCLE_TOLERANCE_S = 0.01    # the header prints milliseconds; the groups' cycles are their replays'


def multi_plan_of(path: Path) -> tuple[Path, dict] | None:
    """(folder, top plan.json) where `path` is a multi-setup folder or its plan.json; None otherwise."""
    folder = path if path.is_dir() else path.parent if path.name == "plan.json" else None
    if folder is None or not (folder / "plan.json").is_file():
        return None
    try:
        doc = json.loads((folder / "plan.json").read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        raise VpdrakeError(f"{folder / 'plan.json'} is not JSON; re-run `vpdrake plan`") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("setups"), list) or not doc["setups"]:
        return None
    return folder, doc


def verify_setups(folder: Path, doc: dict, progress=None, *, coverage_target: float | None = None,
                  cell=None) -> tuple[list[tuple[int, object]], Check]:
    """Each setup's Verification (by its own program folder) and the union coverage check; `coverage_target`
    (of what plan.json's planner.target_of names) binds the union, not a setup."""
    from vpdrake.mesh.workpieces import load_workpiece
    from vpdrake.planning.verification import verify_program
    from vpdrake.setups.multi import part_samples

    results = []
    for s in doc["setups"]:
        program = folder / str(s.get("program", ""))
        if not program.is_file() or folder.resolve() not in program.resolve().parents:
            raise VpdrakeError(f"setup {s.get('index')}: its program {program} is missing; copy the whole folder")
        if isinstance(s.get("turntable"), dict):
            results += _turntable_setup(folder, s, progress, cell)
            continue
        # A setup has no target of its own (the union has): a given target is not applied to each.
        result, _ = verify_program(program, progress, cell=cell)
        results.append((int(s["index"]), result))
    if not all(r.replayed and r.covered is not None for _, r in results):
        return results, Check("whole surface", False, "not every setup replayed: no union to measure")
    wp = doc["workpiece"]
    part = load_workpiece(folder / wp["source"], units=wp.get("units", "m"))
    areas = part_samples(part).areas
    covered = np.zeros(len(areas), dtype=bool)
    for _, r in results:
        if len(r.covered) != len(areas):
            return results, Check("whole surface", False, "a setup measured another sample set than the part's")
        covered |= r.covered
    got = float(areas[covered].sum() / areas.sum())
    claimed = float(doc["coverage"]["whole_surface"])
    ok = abs(got - claimed) <= COVERAGE_TOLERANCE
    # The target is of what the plan aimed at: the geometric limit (--setups auto) or what the setups reach; a plan
    # whose setups cannot reach it (planner.target_reachable false) is held to what they reach.
    planner = doc.get("planner", {})
    of = planner.get("target_of", "reachable_union")
    base = float(doc["coverage"].get(of, 0.0))
    if planner.get("target_reachable", True) is False:
        of, base = "reachable_union", float(doc["coverage"].get("reachable_union", 0.0))
    said = "the geometric limit" if of == "geometric_limit" else "what all setups reach"
    if coverage_target is not None and base > 0 and got < coverage_target * base - COVERAGE_TOLERANCE:
        return results, Check("whole surface", False, f"{got:.4f} of the part's whole area over {len(results)} "
                                                      f"setups, below the target {coverage_target:g} of "
                                                      f"{said} ({base:.4f})")
    over = len({k for k, _ in results})
    groups = f" ({len(results)} turntable angle groups)" if len(results) != over else ""
    return results, Check("whole surface", ok, f"{got:.4f} of the part's whole area over {over} setups{groups} "
                                               f"(a sample measured in several counts once), plan.json {claimed:.4f}")


def _turntable_setup(folder: Path, entry: dict, progress, cell) -> list[tuple[int, object]]:
    """A fixture on the turntable: each angle group's program folder verified (replayed in its cell), then the
    fixture's program against what vpdrake writes for its groups, its turns re-timed, and its cycle: the groups'
    replayed cycles plus the turns, against turntable.json and the program's header."""
    import json
    from dataclasses import replace

    from vpdrake.controllers import load_controller
    from vpdrake.controllers.base import header_claims
    from vpdrake.planning.verification import verify_program
    from vpdrake.setups.turntable_program import DOC, check_program

    k = int(entry["index"])
    setup_dir = folder / str(entry["folder"])
    text = (setup_dir / DOC).read_text(encoding="utf-8")
    tdoc = json.loads(text)
    out = []
    main_file = load_controller(str(tdoc["controller"])).program_files[0]
    for g in tdoc["groups"]:
        program = setup_dir / str(g["folder"]) / main_file
        if not program.is_file() or folder.resolve() not in program.resolve().parents:
            raise VpdrakeError(f"setup {k}: its group's program {program} is missing; copy the whole folder")
        result, _ = verify_program(program, progress, cell=cell)
        out.append((k, result))
    checks, turn_s = check_program(setup_dir, tdoc, text, cell)
    checks.append(_angles_check(setup_dir, entry, tdoc))
    replayed = [r.cycle_s for _, r in out]
    if turn_s is None or any(c is None for c in replayed):
        checks.append(Check("turntable cycle", False, "a group did not replay or the turns are unreadable"))
    else:
        got = float(sum(replayed)) + turn_s
        header = header_claims((setup_dir / main_file).read_bytes()).get("cycle")
        stated = [float(tdoc["cycle"]["total_s"])] + ([header["total_s"]] if isinstance(header, dict) else [])
        ok = isinstance(header, dict) and all(abs(got - v) <= CYCLE_TOLERANCE_S for v in stated)
        checks.append(Check("turntable cycle", ok, f"{got:.3f} s: the groups' replayed cycles {sum(replayed):.3f} s "
                                                   f"plus {turn_s:.3f} s of turns; turntable.json and the program's "
                                                   f"header state {', '.join(f'{v:.3f}' for v in stated)} s"))
    last = out[-1][1]
    out[-1] = (k, replace(last, checks=[*last.checks, *checks]))
    return out


def _angles_check(setup_dir: Path, entry: dict, tdoc: dict) -> Check:
    """Each group's part pose (its plan.json, replayed) is the fixture's pose at the table's home angle turned by
    the group's angle about the axis, and turntable.json's table is the groups' cell's."""
    import json

    from vpdrake.cell.config import cell_config_from_dict
    from vpdrake.cell.turntable import TurntableConfig, X_WP_at
    from vpdrake.util.typed_yaml import from_data

    X_home = np.asarray(entry["X_WP"], dtype=float)
    for g in tdoc["groups"]:
        doc = json.loads((setup_dir / str(g["folder"]) / "plan.json").read_text(encoding="utf-8"))
        tt = cell_config_from_dict(doc["cell"]).turntable
        if tt is None or tt != from_data(tdoc["turntable"], TurntableConfig, "turntable.json turntable"):
            return Check("turntable angles", False, f"{g['folder']}: its cell's turntable is not turntable.json's")
        want = X_WP_at(tt, X_home, float(g["angle_deg"]))
        err = float(np.abs(np.asarray(doc["setup"]["X_WP"], dtype=float) - want).max())
        if err > 1e-9:
            return Check("turntable angles", False, f"{g['folder']}: its part pose is {err:.3g} off the fixture's "
                                                    f"turned by {g['angle_deg']:g} deg (plan.json X_WP)")
    return Check("turntable angles", True, f"{len(tdoc['groups'])} groups: each part pose is the fixture's turned by "
                                           "its angle about the table's axis")
