"""The README's Drake example runs as written (its SB3 examples run in tests/test_gym_make.py)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_drake_example_poses_the_robot_and_renders(tmp_path):
    (block,) = [b for b in re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S) if "Cell(" in b]
    r = subprocess.run([sys.executable, "-c", block], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    found = re.search(r"^ok: joints \[(.*)\], (\d+)% of camera 0's pixels see the cell$", r.stdout, flags=re.M)
    assert found, r.stdout
    assert len(found.group(1).split()) == 6 and 0 < int(found.group(2)) <= 100
