"""What `vpdrake verify` reads: the program files' bytes beside plan.json, plan.json's exact text and document,
the cell in it and its controller; a missing, unreadable or incomplete input is exit 2, one line."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vpdrake.cell.config import CellConfig, cell_config_from_dict
from vpdrake.controllers import Controller, controller_of
from vpdrake.controllers.urscript.writer import program_steps
from vpdrake.schemas import check_plan_version
from vpdrake.util.errors import VpdrakeError


@dataclass(frozen=True)
class VerifyInputs:
    """The program files' bytes, plan.json's exact text and document, the cell described in it, its controller and
    their folder."""

    program_files: dict[str, bytes]
    plan_text: str
    doc: dict[str, Any]
    config: CellConfig
    controller: Controller
    folder: Path = Path(".")  # plan.json's paths (the part's mesh, the sensor file) are relative to it


def _read_text(path: Path, what: str, hint: str) -> str:
    """A text file's contents; missing, unreadable or binary files are the user's error."""
    if not path.is_file():
        raise VpdrakeError(f"{what} {path} not found; {hint}")
    try:
        data = path.read_bytes()
        if b"\x00" in data:
            raise UnicodeDecodeError("utf-8", data, data.index(b"\x00"), data.index(b"\x00") + 1, "NUL byte")
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise VpdrakeError(f"{what} {path} is not a text file; {hint}") from None
    except OSError as e:
        raise VpdrakeError(f"{what} {path} cannot be read ({e.strerror}); {hint}") from None


def _read_bytes(path: Path, what: str, hint: str) -> bytes:
    """A file's bytes; a missing or unreadable file is the user's error."""
    if not path.is_file():
        raise VpdrakeError(f"{what} {path} not found; {hint}")
    try:
        return path.read_bytes()
    except OSError as e:
        raise VpdrakeError(f"{what} {path} cannot be read ({e.strerror}); {hint}") from None


def load_inputs(program: str | Path) -> VerifyInputs:
    """The program, its sibling program files and the plan.json beside it, parsed; VpdrakeError (exit 2) for bad input."""
    program = Path(program)
    plan_path = program.with_name("plan.json")
    plan_text = _read_text(plan_path, "plan", "verify needs the plan.json written beside the program")
    try:
        doc = json.loads(plan_text)
    except ValueError as e:
        raise VpdrakeError(f"{plan_path} is not a vpdrake plan ({type(e).__name__}); re-run `vpdrake plan`") from None
    check_plan_version(doc, plan_path)  # a format this vpdrake does not know, said before any key is read
    try:
        try:
            config = cell_config_from_dict(doc["cell"])
        except VpdrakeError as e:
            # A value the cell file's schema refuses (a negative collision_margin_m, ...) is no plan vpdrake
            # writes: bad input (exit 2), one line naming the key and its range.
            why = str(e).removesuffix("; fix the cell file")
            raise VpdrakeError(f"{why}; `vpdrake plan` never writes this, so plan.json was edited: "
                               "re-plan it") from None
        missing = [k for k in ("workpiece", "sensor", "views", "coverage", "cycle", "program", "candidates")
                   if k not in doc]
        if missing:
            raise KeyError(missing[0])
        program_steps(doc)
    except (KeyError, ValueError, TypeError) as e:
        detail = f"missing key {e}" if isinstance(e, KeyError) else type(e).__name__
        raise VpdrakeError(f"{plan_path} is not a vpdrake plan ({detail}); re-run `vpdrake plan`") from None
    except VpdrakeError as e:
        raise VpdrakeError(f"{plan_path}: {e}") from None
    controller = controller_of(config)
    if program.name not in controller.program_files:
        raise VpdrakeError(f"{program.name} is not a program of this plan: its {controller.language} program is "
                           f"{' + '.join(controller.program_files)}; pass {program.with_name(controller.program_files[0])}")
    files = {name: _read_bytes(program.with_name(name), "program file",
                               "verify needs every program file `vpdrake plan` wrote beside plan.json")
             for name in controller.program_files}
    return VerifyInputs(files, plan_text, doc, config, controller, program.parent)
