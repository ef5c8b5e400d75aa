"""Quiet, informative logs (#18): one line per stage with its time off a terminal (no carriage returns),
bars only on a terminal, no rate for a stage too short to have one, Drake's info messages only with -v,
`vpdrake workpieces --json` and `vpdrake -V`.
"""

from __future__ import annotations

import io
import json
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import yaml

from vpdrake.cli.progress import MIN_RATE_SECONDS, stage_progress
from vpdrake.util.folders import WORKPIECES_DIR

REPO = Path(__file__).resolve().parents[1]
# "vpdrake: visibility: 3,392 views in 85.3 s (39.8 views/s)" or "vpdrake: planner: 3.2 s"
STAGE = re.compile(r"vpdrake: (?P<stage>[a-z ]+): (?:(?P<done>[\d,]+) (?P<unit>[a-z]+?)s? in )?(?P<s>[\d.]+) s"
                   r"(?: \((?P<rate>[\d,.]+) [a-z]+/s\))?")
# The visibility build's estimate, printed when it starts (cli.common.with_build_estimate).
ESTIMATE = re.compile(r"vpdrake: visibility: [\d,]+ views x [\d,]+ triangles: about .*")
# What `plan` runs, in order; ordering and verification run again only when a view must keep its branch.
PLAN_STAGES = ["roll search", "reachability", "visibility", "area basis", "planner", "ordering", "verification", "seed voxel",
               "view clouds", "exports"]


def vpdrake(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """The CLI in a fresh process; stdout and stderr are pipes, not terminals."""
    return subprocess.run([sys.executable, "-m", "vpdrake.cli.main", *args], capture_output=True, text=True,
                          timeout=900, cwd=cwd)


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _stage_lines(text: str) -> list[re.Match]:
    """Every line of a log as a stage line; fails on any other line (the estimate line aside)."""
    out = []
    for line in text.splitlines():
        if ESTIMATE.fullmatch(line):
            continue
        m = STAGE.fullmatch(line)
        assert m, f"not a stage line: {line!r}"
        out.append(m)
    return out


def _check_rates(lines: list[re.Match]) -> None:
    """A rate only where the stage took at least MIN_RATE_SECONDS, and then it is done / seconds."""
    for m in lines:
        if m["rate"] is None:
            continue
        seconds, done = float(m["s"]), int(m["done"].replace(",", ""))
        assert seconds >= MIN_RATE_SECONDS - 0.05, m.group(0)
        assert float(m["rate"].replace(",", "")) == pytest.approx(done / seconds, rel=0.06, abs=0.1), m.group(0)


def test_one_line_per_stage_with_its_time_and_a_rate_only_when_meaningful() -> None:
    out, clock = io.StringIO(), FakeClock()
    progress, close = stage_progress(out, terminal=False, clock=clock)
    progress("visibility", 0, 100)
    for done in range(10, 101, 10):
        clock.t += 0.4
        progress("visibility", done, 100)
    progress("visibility", 0, 3392)  # a second build of the stage, read from the cache at once
    clock.t += 1e-4
    progress("visibility", 3392, 3392)
    progress("planner", 0, 1)
    clock.t += 3.2
    progress("planner", 1, 1)
    progress("replay", 0, 500)  # cut short: no line (the error says what happened)
    progress("replay", 200, 500)
    close()
    text = out.getvalue()
    assert "\r" not in text
    assert text.splitlines() == ["vpdrake: visibility: 100 views in 4.0 s (25.0 views/s)",
                                 "vpdrake: visibility: 3,392 views in 0.0 s",
                                 "vpdrake: planner: 3.2 s"]
    _check_rates(_stage_lines(text))


def test_a_terminal_gets_a_bar_then_the_same_line() -> None:
    out, clock = io.StringIO(), FakeClock()
    progress, close = stage_progress(out, terminal=True, clock=clock)
    progress("roll search", 0, 50)
    clock.t += 2.0
    progress("roll search", 25, 50)
    clock.t += 2.0
    progress("roll search", 50, 50)
    close()
    text = out.getvalue()
    assert "\r" in text and "25/50" in text  # the bar, redrawn in place
    assert "vpdrake: roll search: 50 views in 4.0 s (12.5 views/s)\n" in text


@pytest.fixture(scope="module")
def planned(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    tmp = tmp_path_factory.mktemp("logs")
    r = vpdrake("plan", "flange", "--views", "2", "--time-limit", "5", "--out", "prog", cwd=tmp)
    assert r.returncode == 0, r.stderr
    return tmp / "prog", r


def test_a_plan_log_off_a_terminal_is_one_line_per_stage(planned) -> None:
    _, r = planned
    assert "\r" not in r.stderr and "\x1b" not in r.stderr  # no bar, no cursor movement
    assert "Allocating contexts" not in r.stderr and "info:" not in r.stderr
    lines = _stage_lines(r.stderr)
    stages = [m["stage"] for m in lines]
    # Each stage once and in the pipeline's order (a redone ordering would repeat two of them).
    assert stages == PLAN_STAGES, stages
    _check_rates(lines)
    assert sum(float(m["s"]) for m in lines) > 1.0
    exports = next(m for m in lines if m["stage"] == "exports")
    assert int(exports["done"]) == len([ln for ln in r.stdout.splitlines() if ln.startswith("wrote ")]) == 8


def test_verify_on_a_warm_cache_shows_no_absurd_rate(planned) -> None:
    folder, _ = planned
    r = vpdrake("verify", str(folder / "program.script"))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "\r" not in r.stderr
    lines = _stage_lines(r.stderr)
    stages = [m["stage"] for m in lines]
    assert stages == ["roll search", "reachability", "visibility", "area basis", "replay", "coverage"], stages
    _check_rates(lines)
    for stage in ("visibility", "area basis"):  # both read from the plan's cache
        m = next(m for m in lines if m["stage"] == stage)
        assert float(m["s"]) < MIN_RATE_SECONDS and m["rate"] is None, stage


def test_drakes_info_messages_only_with_verbose(planned, tmp_path: Path) -> None:
    """The plan above built the collision checker quietly; with -v its "Allocating contexts" line shows."""
    assert "Allocating contexts" not in planned[1].stderr
    loud = vpdrake("-v", "cell", "--workpiece", "flange", "--out", str(tmp_path / "cell"))
    assert loud.returncode == 0, loud.stderr
    assert "Allocating contexts" in loud.stderr


def _run(argv: list[str]) -> int:
    """A command in this process, parsed as the CLI parses it (without main's logging set-up)."""
    from vpdrake.cli.main import build_parser

    args = build_parser().parse_args(argv)
    return args.func(args)


def test_workpieces_json_lists_the_catalogue(capsys) -> None:
    assert _run(["workpieces", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    catalogue = yaml.safe_load((WORKPIECES_DIR / "catalog.yaml").read_text())["workpieces"]
    assert [row["name"] for row in rows] == [e["name"] for e in catalogue]
    assert [row["file"] for row in rows] == [e["file"] for e in catalogue]
    assert [row["name"] for row in rows if row["default"]] == [e["name"] for e in catalogue if e.get("default")]
    import trimesh

    for row in rows:
        mesh = trimesh.load(WORKPIECES_DIR / row["file"], force="mesh", process=False)
        assert row["triangles"] == len(mesh.faces)
        assert row["area_m2"] == pytest.approx(mesh.area, rel=1e-9)
        assert row["extents"] == pytest.approx(list(mesh.extents), abs=1e-9)
    assert _run(["workpieces"]) == 0
    table = capsys.readouterr().out
    assert all(row["name"] in table for row in rows)


@pytest.mark.parametrize("flag", ["-V", "--version"])
def test_version_flag_prints_the_package_version(flag: str, capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        _run([flag])
    version = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"]
    assert stop.value.code == 0 and capsys.readouterr().out.strip() == f"vpdrake {version}"
