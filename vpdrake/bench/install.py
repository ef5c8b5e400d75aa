"""The base install on each interpreter: the wheel in a fresh venv without extras, its size, a plan and a refusal.

`python -m vpdrake.bench.install [--python PY ...]` builds the wheel of this checkout once, then per
interpreter (default: every `python3.11`, `python3.12`, `python3.13` found on PATH or under ~/.pyenv)
makes a fresh venv, `pip install`s the wheel (the base dependencies only), and from an empty folder runs
`vpdrake plan` (the default part, cold cache) and `vpdrake train rl_discrete` (which must refuse in one
line: the `rl` extra is not installed). It prints the docs/packaging.md table. Not part of CI: it downloads
and installs about 1.5 GB per interpreter and takes minutes each.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from vpdrake.util.markdown import markdown_table

REPO = Path(__file__).resolve().parents[2]
COLUMNS = ("python", "install s", "venv MB", "plan", "plan s", "train without the rl extra")
VERSIONS = ("3.11", "3.12", "3.13")


def _runs(exe: str) -> bool:
    """Whether `exe` starts (a pyenv shim of a version not selected exits 127)."""
    return subprocess.run([exe, "-c", ""], capture_output=True).returncode == 0


def find_interpreters() -> list[str]:
    """One executable per version in VERSIONS that starts: the newest under ~/.pyenv/versions, else on PATH."""
    found = []
    for v in VERSIONS:
        pyenv = sorted(glob.glob(os.path.expanduser(f"~/.pyenv/versions/{v}.*/bin/python{v}")), reverse=True)
        exe = next((e for e in [*pyenv, shutil.which(f"python{v}")] if e and _runs(e)), None)
        if exe:
            found.append(exe)
    return found


def build_wheel(out: Path) -> Path:
    """The checkout's wheel, built without its dependencies into `out`."""
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(out), str(REPO)],
                   check=True, capture_output=True)
    return next(out.glob("vpdrake-*.whl"))


def _size_mb(folder: Path) -> float:
    return sum(f.stat().st_size for f in folder.rglob("*") if f.is_file() and not f.is_symlink()) / 1e6


def _last_line(r: subprocess.CompletedProcess) -> str:
    return ((r.stderr or "").strip().splitlines() or (r.stdout or "").strip().splitlines() or ["?"])[-1]


def interpreter_row(python: str, wheel: Path, work: Path, timeout: float = 1800.0) -> dict:
    """The wheel's base install with `python`: install time, venv size, the default plan and the refusal."""
    version = subprocess.run([python, "-c", "import platform; print(platform.python_version())"],
                             capture_output=True, text=True, check=True).stdout.strip()
    venv = work / f"venv-{version}"
    subprocess.run([python, "-m", "venv", str(venv)], check=True)
    row = {"python": version}
    t0 = time.perf_counter()
    r = subprocess.run([str(venv / "bin" / "pip"), "install", "-q", str(wheel)], capture_output=True, text=True,
                       timeout=timeout)
    row["install_s"] = time.perf_counter() - t0
    row["venv_mb"] = _size_mb(venv)
    if r.returncode != 0:
        row["install_error"] = _last_line(r)
        return row
    run_in = work / f"run-{version}"
    run_in.mkdir()
    env = {**os.environ, "VPDRAKE_CACHE": str(work / f"cache-{version}")}
    t0 = time.perf_counter()
    r = subprocess.run([str(venv / "bin" / "vpdrake"), "plan"], cwd=run_in, env=env, capture_output=True,
                       text=True, timeout=timeout)
    row["plan_s"] = time.perf_counter() - t0
    row["plan_ok"] = r.returncode == 0
    plan_json = next(run_in.glob("programs/*/plan.json"), None)
    if r.returncode == 0 and plan_json is not None:
        doc = json.loads(plan_json.read_text())
        row["plan"] = f"{len(doc['views'])} views, {doc['coverage']['reachable']:.3f} of reachable"
    else:
        row["plan"] = _last_line(r)
    r = subprocess.run([str(venv / "bin" / "vpdrake"), "train", "rl_discrete"], cwd=run_in, env=env,
                       capture_output=True, text=True, timeout=300)
    row["train_rc"], row["train_line"] = r.returncode, _last_line(r)
    row["train_lines"] = len((r.stderr + r.stdout).strip().splitlines())
    return row


def table(rows: list[dict]) -> str:
    """The docs/packaging.md table of `interpreter_row` results."""
    body = []
    for r in rows:
        if "install_error" in r:
            body.append([r["python"], f"{r['install_s']:.0f}", f"{r['venv_mb']:.0f}", f"install failed: "
                         f"{r['install_error']}", "", ""])
            continue
        refusal = f"exit {r['train_rc']}, {r['train_lines']} line(s): {r['train_line']}"
        body.append([r["python"], f"{r['install_s']:.0f}", f"{r['venv_mb']:.0f}", r["plan"], f"{r['plan_s']:.0f}",
                     refusal])
    return markdown_table(COLUMNS, body)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m vpdrake.bench.install", description=__doc__.splitlines()[0])
    parser.add_argument("--python", action="append", help="an interpreter to try (repeatable; default: 3.11-3.13)")
    parser.add_argument("--json", type=Path, help="also write the rows as JSON here")
    args = parser.parse_args(argv)
    pythons = args.python or find_interpreters()
    with tempfile.TemporaryDirectory(prefix="vpdrake-install-") as tmp:
        work = Path(tmp)
        wheel = build_wheel(work / "dist")
        print(f"wheel {wheel.name}: {wheel.stat().st_size / 1e6:.1f} MB", file=sys.stderr)
        rows = []
        for py in pythons:
            print(f"... {py}", file=sys.stderr, flush=True)
            rows.append(interpreter_row(py, wheel, work))
    print(table(rows))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))
    return 0 if all(r.get("plan_ok") and r.get("train_rc") == 2 for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
