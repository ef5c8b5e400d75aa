"""Issue 32: every output folder checked before any work, and no file of the user's lost.

An output folder is replaced as a whole, so only a new, empty or vpdrake-written one may be: a folder
of the user's files, the current folder (or one holding it), /, a mount point, the home folder and a
symbolic link are refused in one line (exit 2) and left as they were. A batch's part folders stay inside
its --out and never share a name; what a killed run leaves is removed by the next run writing there;
the cache folder is made only when an entry is written; --workers is capped at the cores.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import yaml

from vpdrake.cli.checks import check_cache_folder, check_output_folder
from vpdrake.cli.main import main
from vpdrake.util.atomic import STALE_S, remove_stale_temporaries, replace_folder, write_json_atomic
from vpdrake.util.errors import VpdrakeError

MOUNT = next((p for p in ("/proc", "/sys", "/dev") if os.path.ismount(p)), None)
PROGRAM = {"vpdrake_version": "0.0", "views": []}


# --- set-ups: the user's files, and folders vpdrake wrote

def _write(tmp: Path, rel: str, content: str | bytes) -> None:
    path = tmp / rel
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(content.encode() if isinstance(content, str) else content)


def _user(tmp: Path) -> None:
    """tmp/user: a folder of the user's files (a plan.json among them that vpdrake did not write)."""
    _write(tmp, "user/notes.txt", "mine\n")
    _write(tmp, "user/data/scan.ply", b"ply\x00\x01")
    _write(tmp, "catalogue/parts.yaml", "- flange\n")


def _with(*steps: Callable[[Path], None]) -> Callable[[Path], None]:
    def make(tmp: Path) -> None:
        for step in steps:
            step(tmp)
    return make


def _file(rel: str, content: str | bytes) -> Callable[[Path], None]:
    return lambda tmp: _write(tmp, rel, content)


def _link(rel: str, to: str) -> Callable[[Path], None]:
    return lambda tmp: os.symlink(to, tmp / rel)


def _batch_out(tmp: Path) -> None:
    """tmp/b: a batch folder (its summary.json)."""
    _write(tmp, "b/summary.json", json.dumps([{"folder": "flange", "ok": True}]))


def _snapshot(tmp: Path) -> dict[str, str | bytes]:
    """Every entry under tmp (links not followed): a file's bytes, a link's target, "dir"."""
    seen: dict[str, str | bytes] = {}
    for root, dirs, files in os.walk(tmp):
        for name in dirs + files:
            p = Path(root) / name
            rel = str(p.relative_to(tmp))
            seen[rel] = (f"-> {os.readlink(p)}" if p.is_symlink() else "dir" if p.is_dir() else p.read_bytes())
    return seen


@dataclass(frozen=True)
class Row:
    argv: Callable[[Path], list[str]]
    says: str
    setup: Callable[[Path], None] = _user
    env: dict[str, str] = field(default_factory=dict)  # {tmp} is the case's folder
    cwd: str = "."                                     # relative to it
    subprocess: bool = False


def _batch(out: str, catalogue: str = "catalogue/parts.yaml") -> Callable[[Path], list[str]]:
    return lambda t: ["batch", str(t / catalogue), "--out", str(t / out)]


ROWS: dict[str, Row] = {
    # --out that names a folder no run may replace
    "plan into a folder of the user's files": Row(lambda t: ["plan", "--out", str(t / "user")],
                                                  "is a folder vpdrake did not write", subprocess=True),
    "plan into a folder whose plan.json is not vpdrake's": Row(
        lambda t: ["plan", "--out", str(t / "user")], "no plan.json of a vpdrake program",
        _with(_user, _file("user/plan.json", '{"mine": true}'))),
    "plan into a subfolder of the user's (not empty)": Row(lambda t: ["plan", "--out", str(t / "user" / "data")],
                                                            "vpdrake did not write"),
    "plan --out .": Row(lambda t: ["plan", "--out", "."], "is the current folder", cwd="user", subprocess=True),
    "plan --out a folder holding the current one": Row(lambda t: ["plan", "--out", str(t / "user")],
                                                       "a folder holding the current folder", cwd="user/data"),
    "plan --out ..": Row(lambda t: ["plan", "--out", ".."], "a folder holding the current folder", cwd="user/data"),
    "plan --out /": Row(lambda t: ["plan", "--out", "/"], "is the root folder"),
    "plan --out the home folder": Row(lambda t: ["plan", "--out", str(t / "user")], "is your home folder",
                                      env={"HOME": "{tmp}/user"}, subprocess=True),
    "plan --out a folder holding the home folder": Row(lambda t: ["plan", "--out", str(t / "user")],
                                                       "a folder holding your home folder",
                                                       env={"HOME": "{tmp}/user/data"}),
    "plan --out a link to the user's folder": Row(lambda t: ["plan", "--out", str(t / "ln")], "is a symbolic link",
                                                  _with(_user, _link("ln", "user")), subprocess=True),
    "plan --out a link to an empty folder": Row(lambda t: ["plan", "--out", str(t / "ln")], "is a symbolic link",
                                                _with(_user, lambda t: (t / "empty").mkdir(), _link("ln", "empty"))),
    "plan --out a dangling link": Row(lambda t: ["plan", "--out", str(t / "ln")], "is a symbolic link",
                                      _with(_user, _link("ln", "nowhere"))),
    "cell into a folder of the user's files": Row(lambda t: ["cell", "--out", str(t / "user")],
                                                  "vpdrake did not write"),
    # batch: its --out and each part's folder
    "batch into a folder of the user's files": Row(_batch("user"), "no summary.json of a vpdrake batch",
                                                   subprocess=True),
    "batch into a program folder": Row(_batch("p"), "no summary.json of a vpdrake batch",
                                       _with(_user, _file("p/plan.json", json.dumps(PROGRAM)))),
    "batch --out .": Row(lambda t: ["batch", "parts.yaml", "--out", "."], "is the current folder", cwd="catalogue"),
    "batch: a part's folder holds the user's files": Row(_batch("b"), "is a folder a batch did not write",
                                                         _with(_user, _batch_out, _file("b/flange/mine.txt", "x"))),
    "batch: a part's folder is a link": Row(_batch("b"), "is a symbolic link",
                                            _with(_user, _batch_out, _link("b/flange", "../user"))),
    "batch: a part's folder is a file": Row(_batch("b"), "exists and is not a folder",
                                            _with(_user, _batch_out, _file("b/flange", "x"))),
    # batch files
    "batch: not YAML": Row(_batch("o"), "is not valid YAML (line 2, column 15: mapping values are not allowed",
                           _with(_user, _file("catalogue/parts.yaml", "- flange\n- workpiece: a: b\n")), subprocess=True),
    "batch: not UTF-8": Row(_batch("o"), "is not UTF-8 text", _with(_user, _file("catalogue/parts.yaml", b"- \xff\xfe\n"))),
    "batch: options.time_limit .nan": Row(_batch("o"), "options.time_limit is nan",
                                          _with(_user, _file("catalogue/parts.yaml",
                                                             "- {workpiece: flange, options: {time_limit: .nan}}\n"))),
    "batch: options.time_limit .inf": Row(_batch("o"), "options.time_limit is inf",
                                          _with(_user, _file("catalogue/parts.yaml",
                                                             "- {workpiece: flange, options: {time_limit: .inf}}\n"))),
    "batch: options.coverage -.inf": Row(_batch("o"), "options.coverage is -inf",
                                         _with(_user, _file("catalogue/parts.yaml",
                                                            "- {workpiece: flange, options: {coverage: -.inf}}\n"))),
    "batch: pose with .nan": Row(_batch("o"), "holds NaN or infinity",
                                 _with(_user, _file("catalogue/parts.yaml",
                                                    "- {workpiece: flange, pose: [1, 2, .nan, 0, 0, 0]}\n"))),
    # the cache: VPDRAKE_CACHE="" is the default (under HOME), and a refused run makes no cache folder
    "VPDRAKE_CACHE empty, plan refused": Row(lambda t: ["plan", "--out", str(t / "user")], "vpdrake did not write",
                                             env={"VPDRAKE_CACHE": "", "HOME": "{tmp}/home"}, cwd="catalogue"),
}
if MOUNT:
    ROWS["plan --out a mount point"] = Row(lambda t: ["plan", "--out", MOUNT], "is a mount point")


def _run(row: Row, tmp: Path, capfd, monkeypatch) -> tuple[int, str, str]:
    env = {"VPDRAKE_CACHE": str(tmp / "cache"), **{k: v.replace("{tmp}", str(tmp)) for k, v in row.env.items()}}
    cwd = tmp / row.cwd
    argv = row.argv(tmp)
    if row.subprocess:
        r = subprocess.run([sys.executable, "-m", "vpdrake.cli.main", *argv], capture_output=True, text=True,
                           cwd=cwd, env={**os.environ, **env}, timeout=120)
        return r.returncode, r.stdout, r.stderr
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    monkeypatch.chdir(cwd)
    try:
        rc = main(argv)
    except SystemExit as e:
        rc = e.code
    out, err = capfd.readouterr()
    return rc, out, err


@pytest.mark.parametrize("name", ROWS)
def test_refused_in_one_line_and_every_file_left_as_it_was(name, tmp_path, capfd, monkeypatch):
    row = ROWS[name]
    row.setup(tmp_path)
    before = _snapshot(tmp_path)
    rc, out, err = _run(row, tmp_path, capfd, monkeypatch)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2, (rc, err)
    assert len(lines) == 1 and lines[0].startswith("vpdrake: error:") and "Traceback" not in err, err
    assert row.says in lines[0], lines[0]
    assert _snapshot(tmp_path) == before  # the user's files, links and folders as they were; no cache folder made


# --- what may be replaced

ACCEPTED: dict[str, tuple[str, Callable[[Path], None]]] = {
    "a new folder": ("program", lambda t: None),
    "a new folder under new folders": ("program", lambda t: None),
    "an empty folder": ("program", lambda t: (t / "o").mkdir()),
    "a program vpdrake wrote": ("program", _file("o/plan.json", json.dumps(PROGRAM))),
    "a folder of vpdrake cell": ("program", _file("o/view.json", json.dumps({"camera_model": "stereo", "X_WS": [],
                                                                             "X_WC": []}))),
    "a batch with its summary": ("batch", _file("o/summary.json", json.dumps([{"folder": "a", "ok": False}]))),
    "a batch interrupted before its summary": ("batch", _file("o/a/batch.json", json.dumps({"inputs_sha256": "0"}))),
    "a batch's part": ("part", _file("o/batch.json", json.dumps({"inputs_sha256": "0"}))),
}


@pytest.mark.parametrize("name", ACCEPTED)
def test_new_empty_and_vpdrake_folders_are_accepted_unchanged(name, tmp_path):
    kind, setup = ACCEPTED[name]
    setup(tmp_path)
    before = _snapshot(tmp_path)
    target = tmp_path / ("n1/n2/o" if "under new" in name else "o")
    assert check_output_folder(target, kind=kind) == target
    assert _snapshot(tmp_path) == before


REFUSED_KIND = {
    "a program is not a batch": ("batch", _file("o/plan.json", json.dumps(PROGRAM))),
    "a batch is not a program": ("program", _file("o/summary.json", json.dumps([{"folder": "a"}]))),
    "a summary.json that is not a batch's": ("batch", _file("o/summary.json", '{"total": 3}')),
    "a plan.json that is not JSON": ("program", _file("o/plan.json", "{not json")),
    "a hidden file only": ("program", _file("o/.DS_Store", "x")),
}


@pytest.mark.parametrize("name", REFUSED_KIND)
def test_a_folder_of_another_kind_is_refused(name, tmp_path):
    kind, setup = REFUSED_KIND[name]
    setup(tmp_path)
    with pytest.raises(VpdrakeError, match="vpdrake did not write"):
        check_output_folder(tmp_path / "o", kind=kind)


def test_a_full_disk_is_refused_naming_the_path(tmp_path, monkeypatch):
    import shutil

    from vpdrake.cli import checks

    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(checks.shutil, "disk_usage", lambda p: usage._replace(free=512 * 1024))
    for target in (tmp_path / "new", tmp_path):
        with pytest.raises(VpdrakeError, match=r"only 0\.5 MB free on the file system of ") as e:
            check_output_folder(target / "o" if target == tmp_path else target)
        assert str(tmp_path) in str(e.value) and "\n" not in str(e.value)


def test_a_write_failing_on_a_full_disk_names_the_output_not_its_temporary(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(OSError) as e:
        with replace_folder(out) as tmp:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(tmp / "log.mcap"))
    assert e.value.errno == errno.ENOSPC and e.value.filename == str(out / "log.mcap")
    assert os.listdir(tmp_path) == []


def test_replace_folder_refuses_a_link_and_leaves_no_tmp_link(tmp_path):
    (tmp_path / "real").mkdir()
    (tmp_path / "real" / "keep").write_text("x")
    os.symlink("real", tmp_path / "ln")
    with pytest.raises(VpdrakeError, match="symbolic link"):
        with replace_folder(tmp_path / "ln") as tmp:
            (tmp / "plan.json").write_text("{}")
    assert sorted(os.listdir(tmp_path)) == ["ln", "real"] and (tmp_path / "real" / "keep").read_text() == "x"


# --- a batch's part folders

NAMES = {
    "a part listed twice, and a file named as the second": (["flange", "flange", "flange-2.obj"],
                                                             ["flange", "flange-2", "flange-2-2"]),
    "names of dots only": (["...obj", "sub/...obj", "..stl"], ["part", "part-2", "part-3"]),
    "a hidden name": ([".hidden.stl"], ["hidden"]),
    "names differing in case only": (["Flange.obj", "flange"], ["Flange", "flange-2"]),
    "the batch's own file names": (["summary.json.obj", "batch.json.stl"], ["summary.json-2", "batch.json-2"]),
    "spaces and slashes": (["a b.stl", "a_b.stl"], ["a_b", "a_b-2"]),
}


@pytest.mark.parametrize("name", NAMES)
def test_part_folders_are_unique_and_inside_the_batch(name, tmp_path):
    from vpdrake.jobs.batch import load_catalogue

    parts, folders = NAMES[name]
    for p in parts:
        if Path(p).suffix:
            _write(tmp_path, p, "v 0 0 0\n")
    (tmp_path / "parts.yaml").write_text(yaml.safe_dump(parts))
    got = [e.folder for e in load_catalogue(tmp_path / "parts.yaml")]
    assert got == folders
    out = (tmp_path / "out").resolve()
    assert all((out / f).resolve().parent == out and not f.startswith(".") for f in got)
    assert len({f.lower() for f in got}) == len(got)


def _fake_parts(pending):
    """batch._local_parts without Drake: each part's files name its entry."""
    for i, entry, digest in pending:
        files = {"plan.json": json.dumps({**PROGRAM, "part": entry.workpiece}).encode(), "program.script": b"end\n"}
        figures = {"views": 1, "coverage": {"reachable": 1.0}, "cycle_time_s": 1.0}
        yield i, entry, digest, 0.01, figures, files, None


def _dead_pid() -> int:
    p = subprocess.Popen(["true"])
    p.wait()
    return p.pid


def test_a_batch_writes_each_part_into_its_own_folder_whole(tmp_path, monkeypatch):
    from vpdrake.jobs import batch

    monkeypatch.setattr(batch, "_local_parts", _fake_parts)
    cat = tmp_path / "cat"
    for p in ("flange-2.obj", "...obj", "sub/...obj"):
        _write(cat, p, "v 0 0 0\n")
    (cat / "parts.yaml").write_text(yaml.safe_dump(["flange", "flange", "flange-2.obj", "...obj", "sub/...obj"]))
    out = cat / "out"
    # An earlier run for other inputs, with a file the new run does not write, and a killed run's temporary.
    _write(out, "flange/batch.json", json.dumps({"ok": True, "inputs_sha256": "old"}))
    _write(out, "flange/stale.txt", "old")
    _write(out, f".flange.{_dead_pid()}.abcd1234.tmp/plan.json", "half")
    before = _snapshot(tmp_path)
    entries = batch.load_catalogue(cat / "parts.yaml")
    records = batch.run_batch(entries, out)
    folders = ["flange", "flange-2", "flange-2-2", "part", "part-2"]
    assert [r["folder"] for r in records] == folders and all(r["ok"] for r in records)
    assert sorted(os.listdir(out)) == sorted(folders + ["summary.json"])
    for e in entries:
        assert json.loads((out / e.folder / "plan.json").read_text())["part"] == e.workpiece
        assert sorted(os.listdir(out / e.folder)) == ["batch.json", "plan.json", "program.script"]
    summary = json.loads((out / "summary.json").read_text(),
                         parse_constant=lambda c: pytest.fail(f"summary.json holds {c}"))
    assert [s["folder"] for s in summary] == folders
    after = _snapshot(tmp_path)
    assert {k: v for k, v in after.items() if not k.startswith("cat/out")} == \
           {k: v for k, v in before.items() if not k.startswith("cat/out")}  # nothing written outside --out
    # Run again: every part is done with the same inputs and reused.
    assert all(r["reused"] for r in batch.run_batch(batch.load_catalogue(cat / "parts.yaml"), out))


def test_run_batch_checks_every_part_folder_before_any_work(tmp_path, monkeypatch):
    from vpdrake.jobs import batch

    planned = []
    monkeypatch.setattr(batch, "_local_parts", lambda pending: planned.extend(pending) or iter(()))
    (tmp_path / "parts.yaml").write_text(yaml.safe_dump(["bracket", "flange"]))
    _write(tmp_path, "out/flange/mine.txt", "x")
    with pytest.raises(VpdrakeError, match="a batch did not write"):
        batch.run_batch(batch.load_catalogue(tmp_path / "parts.yaml"), tmp_path / "out")
    assert planned == [] and sorted(os.listdir(tmp_path / "out")) == ["flange"]


# --- what a killed run leaves

KILLED = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from vpdrake.util.atomic import atomic_path, replace_folder

    out = Path(sys.argv[1])
    with replace_folder(out) as tmp:
        (tmp / "plan.json").write_text("half")
        with atomic_path(out.parent / "summary.json") as t:
            t.write_text("half")
            print("writing", flush=True)
            time.sleep(120)
""")


def _writer(out: Path) -> subprocess.Popen:
    p = subprocess.Popen([sys.executable, "-c", KILLED, str(out)], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "writing"
    return p


def _hidden(folder: Path) -> list[str]:
    return sorted(n for n in os.listdir(folder) if n.startswith("."))


def test_the_next_run_removes_what_a_sigkill_left(tmp_path):
    out = tmp_path / "out"
    with replace_folder(out) as tmp:
        (tmp / "plan.json").write_text("old")
    p = _writer(out)
    p.kill()
    p.wait()
    left = _hidden(tmp_path)
    assert len(left) == 2 and all(f".{p.pid}." in n for n in left), left  # the folder's and the summary's
    with replace_folder(out) as tmp:
        (tmp / "plan.json").write_text("new")
    write_json_atomic(tmp_path / "summary.json", [])
    assert _hidden(tmp_path) == [] and (out / "plan.json").read_text() == "new"


def test_a_running_writers_temporaries_are_kept(tmp_path):
    out = tmp_path / "out"
    p = _writer(out)
    try:
        theirs = _hidden(tmp_path)
        with replace_folder(out) as tmp:
            (tmp / "plan.json").write_text("mine")
        write_json_atomic(tmp_path / "summary.json", [])
        assert _hidden(tmp_path) == theirs and (out / "plan.json").read_text() == "mine"
    finally:
        p.kill()
        p.wait()


STALE = {  # name -> (age in s, removed?); "{dead}" a process that ended, "{live}" one started after the entry
    ".out.{dead}.abcd1234.tmp": (0, True),
    ".out.{dead}.abcd1234.old": (0, True),
    ".out.{live}.abcd1234.tmp": (3600, True),   # its id now names a later process: reused
    ".out.{me}.abcd1234.tmp": (3600, False),    # this process's own, in progress
    ".out.abcd1234.tmp": (STALE_S + 60, True),  # no process id (an older vpdrake): by age
    ".out.abcd1234.old": (60, False),
    ".out.notes.tmp": (STALE_S + 60, False),    # not a temporary's name
    ".out-2.{dead}.abcd1234.tmp": (0, False),   # another target's
    ".outer.{dead}.abcd1234.tmp": (0, False),
    "out.{dead}.abcd1234.tmp": (0, False),
}


def test_stale_temporaries_by_owner_and_age(tmp_path):
    live = subprocess.Popen(["sleep", "60"])
    try:
        ids = {"dead": _dead_pid(), "live": live.pid, "me": os.getpid()}
        now = time.time()
        for name, (age, _) in STALE.items():
            path = tmp_path / name.format(**ids)
            path.mkdir()
            os.utime(path, (now - age, now - age))
        removed = {p.name for p in remove_stale_temporaries(tmp_path, "out")}
        assert removed == {n.format(**ids) for n, (_, gone) in STALE.items() if gone}
        assert set(os.listdir(tmp_path)) == {n.format(**ids) for n, (_, gone) in STALE.items() if not gone}
    finally:
        live.kill()
        live.wait()


# --- the cache folder

def test_an_empty_vpdrake_cache_is_the_default_and_nothing_is_made_before_a_write(tmp_path, monkeypatch):
    from vpdrake.util.folders import cache_dir

    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.setenv("VPDRAKE_CACHE", "")
    monkeypatch.chdir(tmp_path)
    assert cache_dir() == tmp_path / "home" / ".cache" / "vpdrake"
    assert check_cache_folder() == cache_dir() and os.listdir(tmp_path) == []
    monkeypatch.setenv("VPDRAKE_CACHE", str(tmp_path / "c"))
    assert check_cache_folder() == tmp_path / "c" and os.listdir(tmp_path) == []


def test_a_cache_entry_that_is_a_folder_is_discarded_before_the_build(tmp_path, caplog):
    import numpy as np
    import scipy.sparse as sp

    from vpdrake.coverage.matrix import read_cached_matrix, write_cached_matrix

    m = sp.csc_matrix(np.eye(3, dtype=bool))
    entry = tmp_path / "visibility" / "k.npz"
    _write(tmp_path, "visibility/k.npz/inside", "x")
    with caplog.at_level(logging.WARNING):
        assert read_cached_matrix(entry, "k", (3, 3)) is None
    assert not entry.exists() and "not a file" in caplog.text
    write_cached_matrix(entry, "k", m)
    assert (read_cached_matrix(entry, "k", (3, 3)) != m).nnz == 0
    # The entries' folder a file: discarded too, so the entry can be written after the build.
    other = tmp_path / "c2" / "visibility" / "k.npz"
    _write(tmp_path, "c2/visibility", "x")
    assert read_cached_matrix(other, "k", (3, 3)) is None
    write_cached_matrix(other, "k", m)
    assert other.is_file()


# --- --workers

def test_workers_above_the_cores_are_capped_with_one_warning(caplog):
    from vpdrake.util.machine import available_cores, cap_workers

    cores = available_cores()
    rows = [(None, False, None), (1, False, 1), (cores, False, cores), (cores + 1, False, cores),
            (1000, False, cores), (1000, True, 1000)]
    for workers, remote, expected in rows:
        caplog.clear()
        with caplog.at_level(logging.WARNING):
            assert cap_workers(workers, remote=remote) == expected
        warned = [r.getMessage() for r in caplog.records]
        assert len(warned) == (expected != workers), warned
        if warned:
            assert f"--workers {workers} is more than the {cores} core" in warned[0] and "\n" not in warned[0]
