"""Issue 34: one plan workflow (vpdrake.jobs.plan_job) for `vpdrake plan` and `vpdrake batch`, one typed catalogue.

A catalogue is read through vpdrake.util.typed_yaml before any work: an unknown key, a wrong type, a
value out of range or a key given twice is one line naming the entry (or its line), the key and the
fix, exit 2, and nothing is written. Plan and batch run the same functions, so the same part planned
by both gives the same plan.json and program, up to the time they were made (a consistency check of
the two paths against each other, not a check of the plan itself: test_plan does that).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from vpdrake.cli.main import main

BAD = {
    # name: (catalogue text, fragments the one error line holds)
    "unknown key": ("- flange\n- {workpiece: bracket, option: {views: 3}}\n",
                    ["entry 2 ('bracket')", "unknown key option", "did you mean options?"]),
    "unknown option": ("- {workpiece: flange, options: {view: 3}}\n",
                       ["entry 1 ('flange')", "unknown key options.view", "did you mean options.views?"]),
    "wrong type": ("- {workpiece: flange, options: {views: three}}\n",
                   ["entry 1 ('flange')", "options.views must be a whole number at least 1", "got 'three'"]),
    "number as text": ("- {workpiece: flange, options: {coverage: '0.9'}}\n",
                       ["options.coverage must be a number in (0, 1]", "write it as 0.9"]),
    "out of range": ("- {workpiece: flange, options: {time_limit: 0}}\n",
                     ["options.time_limit must be a number above 0"]),
    "not a choice": ("- {workpiece: flange, options: {planner: generalist}}\n",
                     ["options.planner must be one of 'greedy', 'ilp'"]),
    "duplicate key": ("- workpiece: flange\n  options: {views: 3, views: 4}\n",
                      ["entry 1: key options.views appears twice (line 2)", "give each key once"]),
    "duplicate key, second entry": ("- flange\n- workpiece: bracket\n  units: mm\n  units: m\n",
                                    ["entry 2: key units appears twice (line 4)"]),
    "pose of three": ("- {workpiece: flange, pose: [1, 2, 3]}\n", ["pose must be six numbers"]),
    "views and coverage": ("- {workpiece: flange, options: {views: 3, coverage: 0.9}}\n", ["not both"]),
    "no workpiece": ("- {units: mm}\n", ["entry 1: workpiece is missing"]),
}


@pytest.mark.parametrize("name", BAD)
def test_a_bad_catalogue_is_one_line_exit_2_and_writes_nothing(name, tmp_path, capfd):
    text, says = BAD[name]
    (tmp_path / "parts.yaml").write_text(text)
    rc = main(["batch", str(tmp_path / "parts.yaml"), "--out", str(tmp_path / "out")])
    out, err = capfd.readouterr()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert all(s in lines[0] for s in says), lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["parts.yaml"]  # no --out folder made


def test_a_good_catalogue_keeps_what_it_gives_and_its_types(tmp_path):
    from vpdrake.jobs.batch import load_catalogue

    (tmp_path / "parts.yaml").write_text(yaml.safe_dump([
        "flange", {"workpiece": "bracket", "pose": [1.2, -0.55, 1, 0, 0, 0.3], "options": None},
        {"workpiece": "flange", "units": "m", "options": {"views": 3.0, "time_limit": 20}}]))
    a, b, c = load_catalogue(tmp_path / "parts.yaml")
    assert (a.folder, a.options, a.pose) == ("flange", {}, None)
    assert b.pose == (1.2, -0.55, 1.0, 0.0, 0.0, 0.3) and all(type(v) is float for v in b.pose)
    # Only the options given (the inputs' hash is of what the entry says); a whole 3.0 reads as the count 3.
    assert c.folder == "flange-2" and c.options == {"views": 3, "time_limit": 20} and type(c.options["views"]) is int


def _same_up_to_time(doc: dict) -> dict:
    """plan.json without what differs between two runs of one plan: when it was made and how long it took."""
    doc = json.loads(json.dumps(doc))
    doc.pop("created")
    doc.pop("timings_s")
    doc["planner"].pop("seconds")
    return doc


def test_plan_and_batch_agree_with_each_other_on_one_part(tmp_path, capfd):
    """Consistency of the two paths only: the same part, options and cell give the same files. (A target the
    greedy cover reaches with a proven-optimal count: no refinement rounds, whose number a slow machine bounds.)"""
    assert main(["plan", "flange", "--coverage", "0.6", "--planner", "greedy", "--out", str(tmp_path / "plan")]) == 0
    (tmp_path / "parts.yaml").write_text("- {workpiece: flange, options: {coverage: 0.6, planner: greedy}}\n")
    assert main(["batch", str(tmp_path / "parts.yaml"), "--out", str(tmp_path / "batch")]) == 0
    capfd.readouterr()
    one, part = tmp_path / "plan", tmp_path / "batch" / "flange"
    assert sorted(p.name for p in part.iterdir()) == sorted([p.name for p in one.iterdir()] + ["batch.json"])
    docs = [json.loads((d / "plan.json").read_text()) for d in (one, part)]
    assert _same_up_to_time(docs[0]) == _same_up_to_time(docs[1])
    assert docs[1]["coverage"]["target"] == 0.6  # the target verify checks, a batch part's too

    def program(d: Path) -> list[str]:  # its header names the time and plan.json's hash
        return [ln for ln in (d / "program.script").read_text().splitlines()
                if not ln.startswith(("# created:", "# plan.json sha256:"))]

    assert program(one) == program(part)
