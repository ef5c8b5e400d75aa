"""The catalogue of bad input: one row per case, each refused in one line, exit status 2, nothing left behind.

Refusals happen before any work, so each case is cheap. Most rows call the CLI's `main` in this
process (the same code the console script runs); rows marked `subprocess` run `python -m
vpdrake.cli.main` for real, where the process boundary matters (exit status, what reaches the terminal).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import trimesh

from vpdrake.cli.main import main

# Folders nobody may create files in, root included (the tests may run as root, where chmod 555 does not bind).
UNWRITABLE = Path("/sys")


@dataclass(frozen=True)
class Case:
    argv: Callable[[Path], list[str]]          # the command line, given the case's folder
    says: str                                  # a fragment the one error line must hold
    setup: Callable[[Path], None] = lambda tmp: None
    env: dict[str, str] = field(default_factory=dict)  # {name: value with {tmp} in it}
    subprocess: bool = False


def _cube(tmp: Path, name: str = "cube.stl", size: float = 0.1) -> None:
    trimesh.creation.box((size, size, size)).export(tmp / name)  # centred on its origin


def _file(name: str, content: bytes | str) -> Callable[[Path], None]:
    def make(tmp: Path) -> None:
        path = tmp / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(content.encode() if isinstance(content, str) else content)
    return make


def _plan_folder(program: bytes, plan: dict | str) -> Callable[[Path], None]:
    def make(tmp: Path) -> None:
        (tmp / "prog").mkdir()
        (tmp / "prog" / "program.script").write_bytes(program)
        (tmp / "prog" / "plan.json").write_text(plan if isinstance(plan, str) else json.dumps(plan))
    return make


GOOD_PLAN = {"cell": {}, "workpiece": {"source": "bracket", "sha256": "0" * 64, "pose_xyzrpy": [0] * 6},
             "candidates": {"set": "surface"}, "coverage": {"reachable": 0.9}}
SCRIPT = b"def vpdrake_program():\n  movej([0, -1.57, 1.57, -1.57, -1.57, 0]) # home\nend\n"
POSES = "x,y,z,qx,qy,qz,qw\n1.25,-0.6,1.5,1,0,0,0\n"


def _without(doc: dict, *keys: str) -> dict:
    doc = json.loads(json.dumps(doc))
    inner = doc
    for k in keys[:-1]:
        inner = inner[k]
    del inner[keys[-1]]
    return doc


CASES: dict[str, Case] = {
    # --- mesh files (these passed before issue 17; kept here so a regression names its input)
    "mesh missing": Case(lambda t: ["cell", "--workpiece", str(t / "missing.stl")], "no such file"),
    "mesh not a mesh": Case(lambda t: ["cell", "--workpiece", str(t / "x.stl")], "not a valid STL",
                            _file("x.stl", "hello, this is not a mesh\n")),
    "mesh empty": Case(lambda t: ["cell", "--workpiece", str(t / "e.obj")], "not a valid OBJ", _file("e.obj", "# nothing\n")),
    "mesh nan": Case(lambda t: ["cell", "--workpiece", str(t / "n.obj")], "NaN or infinite",
                     _file("n.obj", "v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")),
    "mesh degenerate": Case(lambda t: ["cell", "--workpiece", str(t / "d.obj")], "degenerate",
                            _file("d.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\nf 1 1 2\n")),
    "mesh too large": Case(lambda t: ["cell", "--workpiece", str(t / "cube.stl")], "--units mm",
                           lambda t: _cube(t, size=5.0)),
    "mesh tiny (--units mm on metres)": Case(lambda t: ["plan", str(t / "cube.stl"), "--units", "mm"],
                                             "do not pass --units mm", _cube),
    "unknown workpiece": Case(lambda t: ["plan", "no_such_part"], "unknown workpiece"),
    "bundled part with --units mm": Case(lambda t: ["plan", "bracket", "--units", "mm"], "already in metres"),
    # --- numbers on the command line
    "--view nan": Case(lambda t: ["cell", "--view", "1", "2", "nan", "0", "0", "0"], "finite"),
    "--pose inf": Case(lambda t: ["plan", "--pose", "1", "2", "inf", "0", "0", "0"], "finite"),
    "--joints beyond limits": Case(lambda t: ["cell", "--joints", "0", "0", "4", "0", "0", "0"], "joint limits"),
    "--time-limit 0": Case(lambda t: ["plan", "--time-limit", "0"], "--time-limit"),
    "--time-limit -5": Case(lambda t: ["plan", "--time-limit", "-5"], "--time-limit"),
    "--time-limit nan": Case(lambda t: ["plan", "--time-limit", "nan"], "--time-limit", subprocess=True),
    "--time-limit inf": Case(lambda t: ["plan", "--time-limit", "inf"], "--time-limit"),
    "--views 0": Case(lambda t: ["plan", "--views", "0"], "--views: 0 must be at least 1"),
    "--refine-views -1": Case(lambda t: ["plan", "--refine-views", "-1"], "--refine-views: -1 must be at least 0"),
    "--refine-views 1.5": Case(lambda t: ["plan", "--refine-views", "1.5"], "'1.5' is not a whole number"),
    "--views -3": Case(lambda t: ["plan", "--views", "-3"], "--views"),
    "--views 2.5": Case(lambda t: ["plan", "--views", "2.5"], "not a whole number"),
    "--coverage 0": Case(lambda t: ["plan", "--coverage", "0"], "(0, 1]"),
    "--coverage 1.5": Case(lambda t: ["plan", "--coverage", "1.5"], "(0, 1]"),
    "--coverage nan": Case(lambda t: ["plan", "--coverage", "nan"], "(0, 1]"),
    "--planner unknown": Case(lambda t: ["plan", "--planner", "best"], "use greedy, ilp, generalist or a trained"),
    "--planner typo": Case(lambda t: ["plan", "--planner", "gredy"], "did you mean 'greedy'?"),
    # --- pose files
    "poses: quaternion (2,0,0,0)": Case(lambda t: ["score", "--poses", str(t / "p.csv")], "has norm 2, not 1",
                                        _file("p.csv", "x,y,z,qx,qy,qz,qw\n1.25,-0.6,1.5,2,0,0,0\n")),
    "poses: quaternion norm 1.01": Case(lambda t: ["score", "--poses", str(t / "p.csv")], "not 1 (within 0.001)",
                                        _file("p.csv", "x,y,z,qx,qy,qz,qw\n1.25,-0.6,1.5,1.01,0,0,0\n")),
    "poses: zero quaternion": Case(lambda t: ["score", "--poses", str(t / "p.csv")], "zero norm",
                                   _file("p.csv", "x,y,z,qx,qy,qz,qw\n1.25,-0.6,1.5,0,0,0,0\n")),
    "poses: missing file": Case(lambda t: ["score", "--poses", str(t / "none.csv")], "not found"),
    # --- impossible cells (a 0.1 m cube centred on its origin, at the poses)
    "part half in the table": Case(lambda t: ["plan", str(t / "cube.stl"), "--pose", "1.25", "-0.6", "1.02", "0", "0", "0"],
                                   "50.0 mm below the table top", _cube, subprocess=True),
    "part under the table": Case(lambda t: ["plan", str(t / "cube.stl"), "--pose", "1.25", "-0.6", "0.97", "0", "0", "0"],
                                 "raise its Z to 1.0700 or pass --on-table", _cube),
    "part in the robot base": Case(lambda t: ["plan", str(t / "cube.stl"), "--pose", "0.56", "-0.6", "1.07", "0", "0",
                                              "0"], "intersects the robot's base_link", _cube),
    "part in the base, dropped on the table": Case(
        lambda t: ["plan", str(t / "cube.stl"), "--pose", "0.56", "-0.6", "1.02", "0", "0", "0", "--on-table"],
        "base_link", _cube),
    "part in the arm at home": Case(lambda t: ["cell", "--workpiece", str(t / "cube.stl"), "--pose", "0.5", "-0.6",
                                               "1.8", "0", "0", "0"], "forearm_link", _cube),
    # Out of reach on a longer table: test_cell_sanity; on the seed's table such a part is over its edge.
    "part off the table": Case(lambda t: ["plan", str(t / "cube.stl"), "--pose", "5", "-0.6", "1.07", "0", "0", "0"],
                               "overhangs the table's edge", _cube),
    "score: part in the table": Case(lambda t: ["score", "--workpiece", str(t / "cube.stl"), "--pose", "1.25", "-0.6",
                                                "1.02", "0", "0", "0", "--poses", str(t / "p.csv")],
                                     "below the table top", lambda t: (_cube(t), _file("p.csv", POSES)(t))),
    # --- output folders and files
    "--out is a file": Case(lambda t: ["plan", "--out", str(t / "f")], "exists and is not a folder", _file("f", "x")),
    "--out under a file": Case(lambda t: ["plan", "--out", str(t / "f" / "sub")], "is a file, so no folder",
                               _file("f", "x")),
    "--out read-only": Case(lambda t: ["plan", "--out", str(UNWRITABLE / "vpdrake-out")], "cannot write in"),
    "cell --out is a file": Case(lambda t: ["cell", "--out", str(t / "f")], "exists and is not a folder", _file("f", "x")),
    "score --json is a folder": Case(lambda t: ["score", "--poses", str(t / "p.csv"), "--json", str(t)], "is a folder",
                                     _file("p.csv", POSES)),
    "--out a folder of the user's files (#32)": Case(lambda t: ["plan", "--out", str(t / "mine")],
                                                     "is a folder vpdrake did not write", _file("mine/notes.txt", "x")),
    "--out . (#32)": Case(lambda t: ["plan", "--out", "."], "is the current folder", _file("notes.txt", "x")),
    "--out / (#32)": Case(lambda t: ["plan", "--out", "/"], "is the root folder"),
    "batch --out a folder of the user's files (#32)": Case(
        lambda t: ["batch", str(t / "parts.yaml"), "--out", str(t / "mine")], "no summary.json of a vpdrake batch",
        lambda t: (_file("parts.yaml", "- flange\n")(t), _file("mine/notes.txt", "x")(t)), subprocess=True),
    "batch: catalogue not YAML (#32)": Case(lambda t: ["batch", str(t / "parts.yaml"), "--out", str(t / "o")],
                                            "is not valid YAML (line 2, column 1", _file("parts.yaml", "- [flange\n")),
    "batch: options.time_limit .nan (#32)": Case(
        lambda t: ["batch", str(t / "parts.yaml"), "--out", str(t / "o")], "options.time_limit is nan",
        _file("parts.yaml", "- {workpiece: flange, options: {time_limit: .nan}}\n")),
    "batch: pose with .inf (#32)": Case(lambda t: ["batch", str(t / "parts.yaml"), "--out", str(t / "o")],
                                        "holds NaN or infinity",
                                        _file("parts.yaml", "- {workpiece: flange, pose: [1, 2, .inf, 0, 0, 0]}\n")),
    "score --json under a file": Case(lambda t: ["score", "--poses", str(t / "p.csv"), "--json", str(t / "f" / "o.json")],
                                      "is a file, so no folder", lambda t: (_file("p.csv", POSES)(t), _file("f", "x")(t))),
    # --- the cache folder
    "VPDRAKE_CACHE is a file": Case(lambda t: ["plan"], "is a file, not a folder", _file("c", "x"),
                                    env={"VPDRAKE_CACHE": "{tmp}/c"}, subprocess=True),
    "VPDRAKE_CACHE under a file": Case(lambda t: ["score", "--poses", "p.csv"], "cache folder", _file("c", "x"),
                                       env={"VPDRAKE_CACHE": "{tmp}/c/sub"}),
    "VPDRAKE_CACHE read-only": Case(lambda t: ["plan"], "set VPDRAKE_CACHE to a folder you can write to",
                                    env={"VPDRAKE_CACHE": str(UNWRITABLE / "vpdrake-cache")}),
    # --- verify's inputs (exit 2, not 1: 1 means the program was read and failed a check)
    "verify: no program": Case(lambda t: ["verify", str(t / "program.script")], "not found"),
    "verify: binary program.script": Case(lambda t: ["verify", str(t / "prog" / "program.script")],
                                          "not a program text file", _plan_folder(bytes(range(256)) * 8, GOOD_PLAN),
                                          subprocess=True),
    # A NUL in the program's text is an edit, not bad input: test_program_bytes fails it as a check (exit 1).
    "verify: no plan.json": Case(lambda t: ["verify", str(t / "program.script")], "plan.json not found",
                                 _file("program.script", SCRIPT)),
    "verify: plan.json not JSON": Case(lambda t: ["verify", str(t / "prog" / "program.script")], "is not JSON",
                                       _plan_folder(SCRIPT, "{not json")),
    "verify: plan.json without coverage.reachable": Case(
        lambda t: ["verify", str(t / "prog" / "program.script")], "coverage.reachable is missing",
        _plan_folder(SCRIPT, _without(GOOD_PLAN, "coverage", "reachable"))),
    "verify: plan.json without workpiece.sha256": Case(
        lambda t: ["verify", str(t / "prog" / "program.script")], "workpiece.sha256 is missing",
        _plan_folder(SCRIPT, _without(GOOD_PLAN, "workpiece", "sha256"))),
    "verify: plan.json with a list for cell": Case(
        lambda t: ["verify", str(t / "prog" / "program.script")], "cell is a list",
        _plan_folder(SCRIPT, {**GOOD_PLAN, "cell": []})),
    "verify: --json is a folder": Case(lambda t: ["verify", str(t / "prog" / "program.script"), "--json", str(t)],
                                       "is a folder", _plan_folder(SCRIPT, GOOD_PLAN)),
    # --- names that would forge terminal output
    "file name with a newline and ANSI escapes": Case(
        lambda t: ["plan", str(t / "cube\nok\x1b[32m.stl"), "--units", "mm"], "cube\\nok\\x1b[32m.stl",
        lambda t: _cube(t, "cube\nok\x1b[32m.stl"), subprocess=True),
}


def _listing(tmp: Path) -> set[str]:
    return {str(p.relative_to(tmp)) for p in tmp.rglob("*") if "cache" not in p.relative_to(tmp).parts}


def _run(case: Case, tmp: Path, capfd, monkeypatch) -> tuple[int, str, str]:
    env = {k: v.replace("{tmp}", str(tmp)) for k, v in case.env.items()}
    env.setdefault("VPDRAKE_CACHE", str(tmp / "cache"))
    argv = case.argv(tmp)
    if case.subprocess:
        r = subprocess.run([sys.executable, "-m", "vpdrake.cli.main", *argv], capture_output=True, text=True,
                           cwd=tmp, env={**os.environ, **env}, timeout=120)
        return r.returncode, r.stdout, r.stderr
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    monkeypatch.chdir(tmp)  # default outputs (programs/, out/) would land here
    try:
        rc = main(argv)
    except SystemExit as e:  # argparse's refusals
        rc = e.code
    out, err = capfd.readouterr()
    return rc, out, err


@pytest.mark.parametrize("name", CASES)
def test_bad_input_is_one_line_exit_2_and_leaves_nothing(name, tmp_path, capfd, monkeypatch):
    case = CASES[name]
    case.setup(tmp_path)
    before = _listing(tmp_path)
    rc, out, err = _run(case, tmp_path, capfd, monkeypatch)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ln.startswith("vpdrake") and "error:" in ln]
    assert rc == 2, (rc, err)
    assert len(errors) == 1 and "Traceback" not in err, err
    assert case.says in errors[0], errors[0]
    assert not any(0 <= ord(ch) < 32 and ch != "\n" or ch == "\x7f" for ch in out + err), repr(err)
    assert _listing(tmp_path) == before  # no output folder, no temporary file

