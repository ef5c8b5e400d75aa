"""SIGINT and SIGTERM at several stages: the run stops within about a second, prints one line, leaves no
temporary folder and no process. Output folders are replaced as a whole.

The stages: a real `vpdrake plan` during its visibility build (worker processes running); the HiGHS
worker process of the ILP; a write in progress while the main thread is stuck in a long C call (the
watchdog's case). Times are generous beside the ~1 s goal because the test machine is shared.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import psutil
import pytest
import trimesh

from vpdrake.cli.interrupts import interrupted_line
from vpdrake.util.atomic import replace_folder

SIGNALS = [signal.SIGINT, signal.SIGTERM]
STOP_WITHIN_S = 3.0


class Watched:
    """A subprocess whose stderr is collected by a thread (progress bars write without newlines)."""

    def __init__(self, argv: list[str], cwd: Path, env: dict[str, str]) -> None:
        self.proc = subprocess.Popen(argv, cwd=cwd, env={**os.environ, **env}, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE)
        self.err = b""
        self.out = b""
        self._threads = [threading.Thread(target=self._pump, args=(s, n), daemon=True)
                         for s, n in ((self.proc.stderr, "err"), (self.proc.stdout, "out"))]
        for t in self._threads:
            t.start()

    def _pump(self, stream, name: str) -> None:
        for chunk in iter(lambda: stream.read1(4096), b""):
            setattr(self, name, getattr(self, name) + chunk)

    def wait_for(self, what: str, timeout: float = 240.0) -> None:
        t0 = time.time()
        while what.encode() not in self.err + self.out:
            assert self.proc.poll() is None, (self.err + self.out).decode(errors="replace")[-2000:]
            assert time.time() - t0 < timeout, f"no {what!r} within {timeout} s"
            time.sleep(0.05)

    def descendants(self) -> list[psutil.Process]:
        try:
            return psutil.Process(self.proc.pid).children(recursive=True)
        except psutil.Error:
            return []

    def stop(self, signum: int) -> tuple[float, str]:
        """Send signum; seconds until the process ended, and its stderr."""
        t0 = time.time()
        self.proc.send_signal(signum)
        self.proc.wait(timeout=30)
        elapsed = time.time() - t0
        for t in self._threads:
            t.join(timeout=5)
        return elapsed, self.err.decode(errors="replace")


def _all_gone(procs: list[psutil.Process]) -> bool:
    def gone(p: psutil.Process) -> bool:
        try:
            return p.status() == psutil.STATUS_ZOMBIE
        except psutil.NoSuchProcess:
            return True
    deadline = time.time() + 2.0
    while time.time() < deadline and not all(gone(p) for p in procs):
        time.sleep(0.05)
    return all(gone(p) for p in procs)


def _check_stopped(w: Watched, signum: int, elapsed: float, err: str) -> None:
    assert w.proc.returncode == 128 + signum, err[-2000:]
    assert elapsed < STOP_WITHIN_S, elapsed
    assert "Traceback" not in err, err[-2000:]
    assert err.count("interrupted by") == 1 and interrupted_line(signum) in err, err[-2000:]


def _leftovers(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*")
                  if p.name.startswith(".") or p.suffix in (".tmp", ".old"))


@pytest.fixture(scope="module")
def block(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("part") / "blk.stl"
    trimesh.creation.box((0.12, 0.08, 0.05)).export(path)  # 418 views: the build runs in 2 worker processes
    return path


@pytest.mark.parametrize("signum", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_plan_stops_during_the_rendered_visibility_build(block, tmp_path, signum):
    cache = tmp_path / "cache"  # cold: the build must run
    w = Watched([sys.executable, "-m", "vpdrake.cli.main", "plan", str(block), "--out", str(tmp_path / "out"),
                 "--occlusion", "render"], tmp_path, {"VPDRAKE_CACHE": str(cache)})
    w.wait_for("visibility")
    deadline = time.time() + 60
    while len(w.descendants()) < 2 and time.time() < deadline:  # the workers are up
        time.sleep(0.05)
    workers = w.descendants()
    assert len(workers) >= 2
    elapsed, err = w.stop(signum)
    _check_stopped(w, signum, elapsed, err)
    assert _all_gone(workers)
    assert not (tmp_path / "out").exists() and _leftovers(tmp_path) == []


@pytest.mark.parametrize("signum", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_plan_stops_during_the_ray_visibility_build(tmp_path, signum):
    """The default build runs in the process itself (Embree's threads): the signal stops it there."""
    w = Watched([sys.executable, "-m", "vpdrake.cli.main", "plan", "bracket", "--out", str(tmp_path / "out")],
                tmp_path, {"VPDRAKE_CACHE": str(tmp_path / "cache")})
    w.wait_for("visibility")  # the estimate line: the build (5,523 views, seconds) has begun
    time.sleep(0.5)
    elapsed, err = w.stop(signum)
    _check_stopped(w, signum, elapsed, err)
    assert "visibility: 5,523 views in" not in err  # stopped before the build ended
    assert not (tmp_path / "out").exists() and _leftovers(tmp_path) == []


# A max-coverage instance HiGHS cannot close in a minute (random sets: a wide gap), in its worker process.
HIGHS_SCRIPT = textwrap.dedent("""
    import sys
    import numpy as np
    import scipy.sparse as sp
    from vpdrake.cli.interrupts import Interrupted, stop_on_signals
    from vpdrake.planning.selection import plan_views

    rng = np.random.default_rng(0)
    A = sp.csc_matrix(rng.random((4000, 600)) < 0.03)
    with stop_on_signals() as say:
        try:
            plan_views(A, np.ones(4000), k=12, planner="ilp", time_limit=120.0)
        except Interrupted as e:
            say(e.signum)
            sys.exit(128 + e.signum)
    sys.exit(0)
""")


@pytest.mark.parametrize("signum", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_the_highs_worker_process_is_ended(tmp_path, signum):
    w = Watched([sys.executable, "-c", HIGHS_SCRIPT], tmp_path, {})
    deadline = time.time() + 120
    highs = []
    while not highs:
        assert w.proc.poll() is None and time.time() < deadline, w.err.decode(errors="replace")
        highs = [p for p in w.descendants() if "-c" in p.cmdline()]
        time.sleep(0.05)
    time.sleep(0.5)  # solving
    elapsed, err = w.stop(signum)
    _check_stopped(w, signum, elapsed, err)
    assert _all_gone(highs)


# A write in progress while the main thread is inside a long C call (no bytecode runs, so Python's own
# handler cannot): the watchdog must end the process, remove the half-written folder, keep the old one.
STUCK_SCRIPT = textwrap.dedent("""
    import sys
    import numpy as np
    from vpdrake.cli.interrupts import stop_on_signals
    from vpdrake.util.atomic import replace_folder

    a = np.random.default_rng(0).random((4000, 4000))
    with stop_on_signals():
        with replace_folder(sys.argv[1]) as tmp:
            (tmp / "plan.json").write_text("new")
            print("writing", flush=True)
            np.linalg.svd(a)  # tens of seconds in one LAPACK call on one thread
""")


@pytest.mark.parametrize("signum", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_the_watchdog_stops_a_run_stuck_in_c_and_cleans_up(tmp_path, signum):
    out = tmp_path / "out"
    out.mkdir()
    (out / "plan.json").write_text("old")
    one_thread = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    w = Watched([sys.executable, "-c", STUCK_SCRIPT, str(out)], tmp_path, one_thread)
    w.wait_for("writing")
    time.sleep(0.3)  # inside the first SVD
    elapsed, err = w.stop(signum)
    assert w.proc.returncode == 128 + signum and elapsed < STOP_WITHIN_S, (w.proc.returncode, elapsed, err)
    assert err.count("interrupted by") == 1
    assert (out / "plan.json").read_text() == "old" and _leftovers(tmp_path) == []


def test_replace_folder_replaces_the_whole_folder_or_nothing(tmp_path):
    out = tmp_path / "out"
    with replace_folder(out) as tmp:
        (tmp / "a").write_text("1")
        (tmp / "stale").write_text("1")
    assert sorted(p.name for p in out.iterdir()) == ["a", "stale"]
    with replace_folder(out) as tmp:
        (tmp / "a").write_text("2")
    assert sorted(p.name for p in out.iterdir()) == ["a"] and (out / "a").read_text() == "2"
    with pytest.raises(RuntimeError):
        with replace_folder(out) as tmp:
            (tmp / "a").write_text("3")
            raise RuntimeError("a failed export")
    assert (out / "a").read_text() == "2" and _leftovers(tmp_path) == []
    assert oct(out.stat().st_mode & 0o777) != oct(0o700)  # an ordinary folder, not mkdtemp's private one


def test_a_reader_never_sees_two_runs_mixed(tmp_path):
    """A reader holding the folder open reads files of one version only while it is replaced again and again."""
    out = tmp_path / "out"
    names = [f"f{i}" for i in range(5)]

    def write(version: int) -> None:
        with replace_folder(out) as tmp:
            for n in names:
                (tmp / n).write_text(str(version))

    write(0)
    stop = threading.Event()
    mixed, reads = [], [0]

    def reader() -> None:
        while not stop.is_set():
            fd = os.open(out, os.O_RDONLY | os.O_DIRECTORY)
            try:
                seen = set()
                for n in names:
                    with os.fdopen(os.open(n, os.O_RDONLY, dir_fd=fd)) as fh:
                        seen.add(fh.read())
            except FileNotFoundError:
                continue  # the folder held was an old one, being removed: read the current one again
            finally:
                os.close(fd)
            if len(seen) > 1:
                mixed.append(seen)
            reads[0] += 1

    t = threading.Thread(target=reader)
    t.start()
    for v in range(1, 200):
        write(v)
    stop.set()
    t.join()
    assert reads[0] > 10 and mixed == []
    assert (out / "f0").read_text() == "199" and _leftovers(tmp_path) == []


@pytest.mark.parametrize("signum", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_an_interrupt_inside_an_extensions_start_up_is_still_the_interrupt(monkeypatch, capsys, signum):
    """A signal during `import open3d` surfaces as pybind11's ImportError raised from it: one line, 128 + signal."""
    from vpdrake.cli import main as cli
    from vpdrake.cli import workpieces_cmd
    from vpdrake.cli.interrupts import Interrupted

    def interrupted_import(args):
        try:
            raise Interrupted(signum)
        except KeyboardInterrupt as e:
            raise ImportError("initialization failed") from e

    monkeypatch.setattr(workpieces_cmd, "run", interrupted_import)
    assert cli.main(["workpieces"]) == 128 + signum
    err = capsys.readouterr().err
    assert err.strip() == interrupted_line(signum) and "Traceback" not in err
    # Any other failure still propagates.
    monkeypatch.setattr(workpieces_cmd, "run", lambda args: (_ for _ in ()).throw(ImportError("no such module")))
    with pytest.raises(ImportError):
        cli.main(["workpieces"])


# The main thread still printing its line as the grace period runs out (its stderr slowed down): the watchdog,
# ending the process, must not print the line a second time.
SLOW_LINE_SCRIPT = textwrap.dedent("""
    import os, signal, sys, time
    from vpdrake.cli.interrupts import Interrupted, stop_on_signals

    class Slow:
        def __init__(self, f):
            self.f = f
        def write(self, s):
            time.sleep(0.4)
            return self.f.write(s)
        def flush(self):
            self.f.flush()

    with stop_on_signals(grace_s=0.3) as say:
        try:
            os.kill(os.getpid(), int(sys.argv[1]))
            time.sleep(10)
        except Interrupted as e:
            sys.stderr = Slow(sys.stderr)
            say(e.signum)  # 0.8 s to print: the watchdog fires halfway
            time.sleep(10)  # never reached the end: the watchdog ends the process
""")


@pytest.mark.parametrize("signum", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_the_line_is_said_once_when_the_grace_runs_out_while_it_is_printed(tmp_path, signum):
    from vpdrake.cli.interrupts import interrupted_line

    res = subprocess.run([sys.executable, "-c", SLOW_LINE_SCRIPT, str(int(signum))], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 128 + signum, res.stderr
    assert res.stderr == interrupted_line(signum) + "\n"


def test_the_emergency_exit_kills_a_child_started_during_its_first_pass(monkeypatch):
    """The main thread runs on while the watchdog kills its children, and may start another (a pool worker,
    spawned once the one it waited on is killed): the next pass kills it too. Here the second child is hidden
    from the first pass's snapshot, as one started just after it would be."""
    import vpdrake.cli.interrupts as interrupts

    popens = [subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"]) for _ in range(2)]
    procs = [psutil.Process(p.pid) for p in popens]
    snapshots = [[procs[0]], [procs[1]], []]
    taken: list[bool] = []

    def children() -> list[psutil.Process]:
        taken.append(True)
        return snapshots[min(len(taken), len(snapshots)) - 1]

    monkeypatch.setattr(interrupts, "_children", children)
    try:
        interrupts.kill_children()
    finally:
        monkeypatch.undo()
        alive = [p.is_running() and p.status() != psutil.STATUS_ZOMBIE for p in procs]
        for p in popens:
            if p.poll() is None:
                p.kill()
                p.wait()
    assert alive == [False, False]
    assert taken == [True, True, True]  # a pass per snapshot, until one finds no child
