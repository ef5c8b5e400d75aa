"""The sensor file (`--sensor FILE`) is checked whole before any work: every key's type and physical range.

One bad row (at least) per key of the sensor file, plus unknown, missing and repeated keys: each is
refused by load_sensor_spec with one line naming the key, and by `vpdrake plan --sensor` with exit 2,
one line on stderr, no traceback and no output folder.
"""

from __future__ import annotations

import copy
import math
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml

from vpdrake.cell.sensor import DEFAULT_SENSOR_FILE, SENSOR_KEYS, check_sensor_file, load_sensor_spec
from vpdrake.util.errors import VpdrakeError

SHIPPED = DEFAULT_SENSOR_FILE.read_text()


def _set(key: str, value: Any) -> Callable[[dict], None]:
    def edit(raw: dict) -> None:
        *sections, last = key.split(".")
        node = raw
        for s in sections:
            node = node[s]
        node[last] = value
    return edit


def _delete(key: str) -> Callable[[dict], None]:
    def edit(raw: dict) -> None:
        section, _, sub = key.partition(".")
        del (raw[section] if sub else raw)[sub or section]
    return edit


def _text(old: str, new: str) -> Callable[[str], str]:
    """An edit of the file's text (what a parsed-and-dumped copy cannot show: YAML's own spellings)."""
    def edit(text: str) -> str:
        assert old in text, old
        return text.replace(old, new, 1)
    edit.on_text = True  # type: ignore[attr-defined]
    return edit


NAN, INF = float("nan"), float("inf")

# (row id, the key the message must name, an edit of the parsed file or of its text)
ROWS: list[tuple[str, str, Callable]] = [
    ("name a number", "name", _set("name", 35)),
    ("name empty", "name", _set("name", "  ")),
    ("name with a newline", "name", _set("name", "N35\nsecond line")),
    ("width negative", "camera.width", _set("camera.width", -1280)),
    ("width fractional", "camera.width", _set("camera.width", 1280.5)),
    ("width text", "camera.width", _set("camera.width", "wide")),
    ("width true", "camera.width", _set("camera.width", True)),
    ("height zero", "camera.height", _set("camera.height", 0)),
    ("fx negative", "camera.fx", _set("camera.fx", -1044.386)),
    ("fx nan", "camera.fx", _set("camera.fx", NAN)),
    ("fx as text 1e3", "camera.fx", _text("fx: 1044.386", "fx: 1e3")),
    ("fy zero", "camera.fy", _set("camera.fy", 0)),
    ("fy infinite", "camera.fy", _set("camera.fy", INF)),
    ("cx outside the image", "camera.cx", _set("camera.cx", 1500.0)),
    ("cx negative", "camera.cx", _set("camera.cx", -3.0)),
    ("cy nan", "camera.cy", _set("camera.cy", NAN)),
    ("cy outside the image", "camera.cy", _set("camera.cy", 1024.0)),
    ("clipping near negative", "camera.clipping_near_m", _set("camera.clipping_near_m", -0.05)),
    ("clipping far below near", "camera.clipping_far_m", _set("camera.clipping_far_m", 0.01)),
    ("clipping far nan", "camera.clipping_far_m", _set("camera.clipping_far_m", NAN)),
    ("depth range reversed", "depth_range_m", _set("depth_range_m", [0.464, 0.312])),
    ("depth range one number", "depth_range_m", _set("depth_range_m", [0.312])),
    ("depth range negative", "depth_range_m", _set("depth_range_m", [-0.1, 0.464])),
    ("depth range beyond clipping", "depth_range_m", _set("depth_range_m", [0.312, 3.0])),
    ("depth range nan", "depth_range_m", _set("depth_range_m", [0.312, NAN])),
    ("baseline negative", "stereo.baseline_m", _set("stereo.baseline_m", -0.1)),
    ("baseline 100 m", "stereo.baseline_m", _set("stereo.baseline_m", 100.0)),
    ("sigma negative", "noise.sigma_ref_m", _set("noise.sigma_ref_m", -0.000192)),
    ("sigma nan", "noise.sigma_ref_m", _text("sigma_ref_m: 0.000192", "sigma_ref_m: .nan")),
    ("z_ref zero", "noise.z_ref_m", _set("noise.z_ref_m", 0.0)),
    ("incidence 200 deg", "max_incidence_deg", _set("max_incidence_deg", 200.0)),
    ("incidence zero", "max_incidence_deg", _set("max_incidence_deg", 0)),
    ("incidence nan", "max_incidence_deg", _set("max_incidence_deg", NAN)),
    ("housing size zero", "housing.size_m", _set("housing.size_m", [0.175, 0.0, 0.052])),
    ("housing size two numbers", "housing.size_m", _set("housing.size_m", [0.175, 0.05])),
    ("housing centre nan", "housing.center_m", _set("housing.center_m", [0.0, 0.0, NAN])),
    ("housing centre 5 m off", "housing.center_m", _set("housing.center_m", [5.0, 0.0, 0.0])),
    ("bracket width negative", "housing.bracket_width_m", _set("housing.bracket_width_m", -0.04)),
    ("mount parent unknown", "mount.parent", _set("mount.parent", "flange")),
    ("mount position text", "mount.position_m", _set("mount.position_m", "0.3 0 0")),
    ("mount position 3 m out", "mount.position_m", _set("mount.position_m", [3.0, 0.0, 0.0])),
    ("z axis zero", "mount.z_axis", _set("mount.z_axis", [0.0, 0.0, 0.0])),
    ("z axis nan", "mount.z_axis", _set("mount.z_axis", [NAN, 0.0, 1.0])),
    ("x axis zero", "mount.x_axis", _set("mount.x_axis", [0, 0, 0])),
    ("x axis along z", "mount.x_axis", _set("mount.x_axis", [-1.0, 1.732, 0.0])),
    ("sensor mass negative", "payload.sensor_mass_kg", _set("payload.sensor_mass_kg", -0.5)),
    ("sensor mass nan", "payload.sensor_mass_kg", _set("payload.sensor_mass_kg", NAN)),
    ("bracket wall wider than half the bracket", "payload.bracket_wall_m", _set("payload.bracket_wall_m", 0.03)),
    ("bracket wall zero", "payload.bracket_wall_m", _set("payload.bracket_wall_m", 0.0)),
    ("density zero", "payload.bracket_density_kg_m3", _set("payload.bracket_density_kg_m3", 0)),
    ("density of a neutron star", "payload.bracket_density_kg_m3",
     _set("payload.bracket_density_kg_m3", 1e17)),
    # Keys that are not the file's, missing, repeated, or sections that are not mappings.
    ("unknown top-level key", "lens", _set("lens", "12 mm")),
    ("unknown camera key", "camera.focal_mm", _set("camera.focal_mm", 6.0)),
    ("misspelt payload key", "payload.sensor_mass", _set("payload.sensor_mass", 0.5)),
    ("camera model in the sensor file", "camera.model", _set("camera.model", "triple")),
    ("fx missing", "camera.fx", _delete("camera.fx")),
    ("payload missing", "payload", _delete("payload")),
    ("density missing", "payload.bracket_density_kg_m3", _delete("payload.bracket_density_kg_m3")),
    ("stereo a number", "stereo", _set("stereo", 0.1)),
    ("fx twice", "camera.fx", _text("  fy: 1044.386", "  fy: 1044.386\n  fx: -5.0")),
]


def _bad_file(tmp_path: Path, edit: Callable) -> Path:
    if getattr(edit, "on_text", False):
        text = edit(SHIPPED)
    else:
        raw = copy.deepcopy(yaml.safe_load(SHIPPED))
        edit(raw)
        text = yaml.safe_dump(raw, sort_keys=False, allow_unicode=False)
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    return path


def test_every_key_has_a_bad_row() -> None:
    assert set(SENSOR_KEYS) <= {key for _, key, _ in ROWS}


@pytest.mark.parametrize("key, edit", [(key, edit) for _, key, edit in ROWS], ids=[r[0] for r in ROWS])
def test_a_bad_value_is_one_line_naming_the_key(tmp_path: Path, key: str, edit: Callable) -> None:
    path = _bad_file(tmp_path, edit)
    with pytest.raises(VpdrakeError) as e:
        load_sensor_spec(path)
    message = str(e.value)
    assert "\n" not in message and "\r" not in message
    assert f" {key} " in message or f" {key};" in message, message
    assert str(path) in message


def _vpdrake(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "vpdrake.cli.main", *args], capture_output=True, text=True,
                          timeout=300)


@pytest.mark.parametrize("key, edit", [(key, edit) for _, key, edit in ROWS], ids=[r[0] for r in ROWS])
def test_plan_refuses_a_bad_sensor_file_before_any_work(tmp_path: Path, key: str, edit: Callable) -> None:
    path = _bad_file(tmp_path, edit)
    out = tmp_path / "D"
    r = _vpdrake("plan", "flange", "--sensor", str(path), "--out", str(out))
    assert r.returncode == 2, r.stdout + r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr, r.stderr
    assert key in r.stderr and "sensor file" in r.stderr
    assert "visibility" not in r.stderr and r.stdout == ""   # no stage ran
    assert not out.exists()


def test_the_shipped_sensor_file_passes() -> None:
    raw = yaml.safe_load(SHIPPED)
    values = check_sensor_file(raw, DEFAULT_SENSOR_FILE)
    # The shipped file states every key (none left to a default) and nothing else.
    stated = {f"{s}.{k}" if isinstance(v, dict) else s for s, v in raw.items() for k in (v if isinstance(v, dict)
                                                                                            else [None])}
    assert stated == set(SENSOR_KEYS)
    # Each value as the file writes it (lists as tuples).
    for key in stated:
        section, _, sub = key.partition(".")
        written = raw[section][sub] if sub else raw[section]
        held = getattr(getattr(values, section), sub) if sub else getattr(values, section)
        assert held == (tuple(written) if isinstance(written, list) else written), key
    spec = load_sensor_spec(DEFAULT_SENSOR_FILE)
    assert spec.name == "Ensenso N35-606-16-BL" and spec.source == str(DEFAULT_SENSOR_FILE)
    assert spec.baseline == 0.1 and spec.max_incidence_deg == 70.0
    assert all(math.isfinite(float(x)) for x in spec.X_FS.ravel())


def test_a_copy_with_defaults_left_out_passes(tmp_path: Path) -> None:
    raw = yaml.safe_load(SHIPPED)
    for key in ("clipping_near_m", "clipping_far_m"):
        del raw["camera"][key]
    del raw["housing"]["bracket_width_m"], raw["mount"]["parent"], raw["stereo"]
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(raw))
    spec = load_sensor_spec(path)
    assert (spec.clipping_near, spec.clipping_far, spec.bracket_width, spec.baseline) == (0.05, 2.0, 0.04, 0.0)
