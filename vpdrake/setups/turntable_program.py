"""One fixture's program on a turntable: its angle groups' programs in order, the table turned between them.

Each angle group is a complete program folder (setup_k/table_AAA/: plan.json, program, poses, log), planned and
verified in the cell at that angle. The fixture's program (setup_k/program.*) runs them one after the other:
the arm goes home after each group, the table turns (the cell's turntable command), the next group starts at
home; at the end the table turns back to its home angle, where the operator takes the part off. It is a pure
function of setup_k/turntable.json and the groups' plan.json files, as a plan's program is of its plan.json:
`vpdrake verify` regenerates it and compares it line by line, and times the turns it commands.
"""

from __future__ import annotations

import hashlib
import importlib
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from vpdrake.controllers import Check, load_controller
from vpdrake.controllers.base import speed_fraction, text_check
from vpdrake.util.errors import VpdrakeError

DOC = "turntable.json"       # in setup_k/: the fixture's groups, turns and cycle
TURN_TOLERANCE_S = 1e-6      # the turn times are recomputed from the same figures


def group_docs(folder: Path, doc: Mapping[str, Any]) -> list[tuple[dict, str]]:
    """Each group's (plan.json, its text), checked against the sha256 turntable.json records for it."""
    out = []
    for g in doc["groups"]:
        path = folder / str(g["folder"]) / "plan.json"
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            raise VpdrakeError(f"{path} is missing or unreadable; copy the whole plan folder") from None
        if hashlib.sha256(text.encode()).hexdigest() != g["plan_sha256"]:
            raise VpdrakeError(f"{path} is not the plan.json {folder / DOC} was written with (sha256 differs); "
                               "re-run `vpdrake plan`")
        out.append((json.loads(text), text))
    return out


def _turns(doc: Mapping[str, Any], counts: list[int]) -> list[tuple[int, float]]:
    """(move index, angle) after which the program turns the table: at each group's first home, and at the end."""
    home = float(doc["turntable"]["limits_deg"][0])
    out, at, start = [], home, 0
    for g, n in zip(doc["groups"], counts):
        if abs(float(g["angle_deg"]) - at) > 1e-9:
            out.append((start, float(g["angle_deg"])))
            at = float(g["angle_deg"])
        start += n
    if abs(at - home) > 1e-9:
        out.append((start - 1, home))
    return out


def program_texts(folder: Path, doc: Mapping[str, Any], text: str, fraction: float = 1.0) -> dict[str, str]:
    """The fixture's program files for setup_k/turntable.json (`doc` parsed from `text`, its exact text)."""
    from vpdrake.cell.turntable import TurntableConfig
    from vpdrake.util.typed_yaml import from_data

    try:
        groups = group_docs(folder, doc)
        controller = load_controller(str(doc["controller"]))
        waypoints, counts, offset = [], [], 0
        for (g, _), entry in zip(groups, doc["groups"]):
            views = g["program"]["waypoints"]
            # Capture indices run on over the groups, so every view of the fixture's program has its own.
            waypoints += [{**w, "view": w["view"] + offset} if w["kind"] == "view" else w for w in views]
            counts.append(len(views))
            offset += sum(w["kind"] == "view" for w in views)
        first = groups[0][0]
        synth = {**first, "program": {**first["program"], "waypoints": waypoints}, "coverage": doc["coverage"],
                 "cycle": doc["cycle"], "created": doc["created"]}
        texts = controller.program_texts(synth, text, fraction)
        turntable = from_data(doc["turntable"], TurntableConfig, f"{folder / DOC} turntable")
        writer = importlib.import_module(f"vpdrake.controllers.{controller.name}.writer")
        return writer.with_turntable(texts, _turns(doc, counts), turntable.command)
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise VpdrakeError(f"{folder / DOC} cannot make a program ({type(e).__name__}: "
                           f"{' '.join(str(e).split())[:120]}); re-run `vpdrake plan`") from None


def write_program(folder: Path, doc: Mapping[str, Any], text: str) -> list[Path]:
    """Write the fixture's program files into `folder` (its groups' folders already there); their paths."""
    from vpdrake.util.atomic import write_text_atomic

    out = []
    for name, body in program_texts(folder, doc, text).items():
        write_text_atomic(folder / name, body)
        out.append(folder / name)
    return out


def check_program(folder: Path, doc: Mapping[str, Any], text: str, cell=None) -> tuple[list[Check], float | None]:
    """The fixture's program against what vpdrake writes for turntable.json, and the turns it commands re-timed
    from the cell's turntable (speed, acceleration): (checks, the turns' seconds or None where unreadable)."""
    from vpdrake.cell.config import cell_config_from_dict
    from vpdrake.cell.turntable import rotation_time, turn_sequence
    from vpdrake.controllers.urscript.reader import program_lines, program_text_error

    controller = load_controller(str(doc["controller"]))
    checks_mod = importlib.import_module(f"vpdrake.controllers.{controller.name}.checks")
    files = {}
    for name in controller.program_files:
        try:
            files[name] = (folder / name).read_bytes()
        except OSError:
            return [Check("turntable program", False, f"{folder / name} is missing; copy the whole plan folder")], None
    for name, data in files.items():
        error = program_text_error(data)
        if error is not None:
            return [Check("turntable program", False, f"{name} line {error.line}: {error.reason}")], None
    main = controller.program_files[0]
    fraction = speed_fraction(program_lines(files[main]), checks_mod.SPEED_FRACTION_LINE)
    expected = program_texts(folder, doc, text, fraction)
    checks = []
    for name, data in files.items():
        c = text_check(program_lines(data), expected[name].split("\n")[:-1], fraction)
        checks.append(Check(f"turntable program ({folder.name}/{name})", c.ok,
                            c.detail.replace("for this plan.json", f"for this {DOC} and its groups' plan.json")
                            .replace("for plan.json", f"for {DOC} and its groups' plan.json")))
    # The turns as the controller runs them: the angles the program commands, the cell's speed and acceleration.
    config = cell if cell is not None else cell_config_from_dict(group_docs(folder, doc)[0][0]["cell"])
    tt = config.turntable
    if tt is None:
        return checks + [Check("turntable turns", False, "the cell has no turntable")], None
    stops = [tt.home_deg] + [a for _, a in checks_mod.read_turns(files)]
    seconds = sum(rotation_time(b - a, tt.speed_deg_s, tt.accel_deg_s2) for a, b in zip(stops[:-1], stops[1:]))
    planned = [tt.home_deg] + [b for _, b, _ in turn_sequence(tt, [float(g["angle_deg"]) for g in doc["groups"]])]
    ok = len(stops) == len(planned) and all(abs(a - b) <= 1e-6 for a, b in zip(stops, planned)) and \
        abs(seconds - float(doc["turntable_s"])) <= TURN_TOLERANCE_S
    checks.append(Check("turntable turns", ok, f"{len(stops) - 1} turns through {[round(a, 6) for a in stops]} deg "
                                               f"(planned {[round(a, 6) for a in planned]}): {seconds:.3f} s at "
                                               f"{tt.speed_deg_s:g} deg/s, {tt.accel_deg_s2:g} deg/s^2; "
                                               f"turntable.json {float(doc['turntable_s']):.3f} s"))
    return checks, seconds
