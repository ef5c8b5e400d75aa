"""Every key of a cell file is checked against its type and physical range before any work: one line, exit 2."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest
import yaml

from vpdrake.cell.config import CellConfig, cell_config_from_dict
from vpdrake.util.errors import VpdrakeError

NAN = math.nan
# (the cell file's content, a word the one-line error must contain): one row per key at least.
BAD = [
    ({"robot": 3}, "robot"), ({"robot": "ur5"}, "did you mean 'ur5e'"), ({"controller": "fanuc"}, "controller"),
    ({"robot_base_xyzrpy": [0.5, -0.6]}, "robot_base_xyzrpy"), ({"robot_base_xyzrpy": [NAN, 0, 1, 0, 0, 0]}, "nan"),
    ({"robot_base_xyzrpy": [9, 9, 1.02, 0, 0, 0]}, "off the table"),
    ({"table": {"center_xy": [1.0]}}, "table.center_xy"), ({"table": {"size_xy": [0, 0]}}, "table.size_xy"),
    ({"table": {"top_z": NAN}}, "table.top_z"), ({"table": {"thickness": -0.05}}, "table.thickness"),
    ({"table": {"height": 1}}, "unknown key table.height"), ({"table": [1, 2]}, "table"),
    ({"workpiece_units": "inch"}, "workpiece_units"), ({"workpiece_pose": [0, 0, 1]}, "workpiece_pose"),
    ({"camera_model": "triple"}, "camera_model"), ({"noise": "yes"}, "noise"), ({"noise_seed": -1}, "noise_seed"),
    ({"noise_seed": 1.5}, "noise_seed"), ({"collision_margin_m": "0.01"}, "collision_margin_m"),
    ({"collision_margin_m": -0.01}, "collision_margin_m"), ({"setup_change_s": -1}, "setup_change_s"), ({"collision_margin_m": NAN}, "collision_margin_m"),
    ({"motion": {"speed": -1.0}}, "motion.speed"), ({"motion": {"speed": NAN}}, "motion.speed"),
    ({"motion": {"speed": "fast"}}, "motion.speed"), ({"motion": {"accel": 0.0}}, "motion.accel"),
    ({"motion": {"settle_s": -0.1}}, "motion.settle_s"), ({"motion": {"capture_s": NAN}}, "motion.capture_s"),
    ({"motion": {"blend_m": -0.01}}, "motion.blend_m"), ({"motion": {"jerk": 1}}, "unknown key motion.jerk"),
    ({"capture": {"handshake": "serial"}}, "handshake"), ({"capture": {"trigger_output": 9}}, "trigger_output"),
    ({"capture": {"ack_input": -1}}, "ack_input"), ({"capture": {"pulse_s": 0}}, "pulse_s"),
    ({"capture": {"timeout_s": NAN}}, "timeout_s"), ({"colour": "red"}, "unknown key colour"), ([1, 2], "mapping"),
    ({"sensor_mount": {"position_m": [0, 0, 0.1], "z_axis": [0, 0, 0], "x_axis": [1, 0, 0]}}, "sensor_mount.z_axis"),
    ({"sensor_mount": {"position_m": [0, 0, 0.1], "z_axis": [0, 0, 1], "x_axis": [0, 0, 2]}}, "sensor_mount.x_axis"),
    ({"sensor_mount": {"position_m": [0, 0, 0.1], "z_axis": [0, 0, 1]}}, "sensor_mount.x_axis"),
    ({"sensor_mount": {"position_m": [0, 0, 3], "z_axis": [0, 0, 1], "x_axis": [1, 0, 0]}}, "sensor_mount.position_m"),
    ({"sensor_mount": {"position_m": [0, 0, 0.1], "z_axis": [0, 0, 1], "x_axis": [1, 0, 0], "parent": "flange"}},
     "sensor_mount.parent"),
    ({"turntable": {"speed_deg_s": -1}}, "turntable.speed_deg_s"), ({"turntable": {"limits_deg": [90, 0]}}, "reversed"),
    ({"turntable": {"axis_xy": [9, 9]}}, "overhangs the table"),
]


def test_the_default_cell_passes_and_every_row_names_its_key():
    CellConfig()
    keys = {k for raw, _ in BAD if isinstance(raw, dict) for k in raw}
    assert keys >= {f for f in CellConfig.__dataclass_fields__ if f not in ("workpiece", "sensor_file")}


@pytest.mark.parametrize("raw,word", BAD, ids=[str(r)[:40] for r, _ in BAD])
def test_a_bad_value_is_one_line_naming_it(raw, word):
    with pytest.raises(VpdrakeError) as e:
        cell_config_from_dict(raw)
    assert word in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("raw,word", [BAD[4], BAD[7], BAD[14], BAD[20]], ids=["nan base", "zero table", "camera",
                                                                              "negative margin"])
def test_plan_refuses_a_bad_cell_file_before_any_work(raw, word, tmp_path):
    cell = tmp_path / "cell.yaml"
    cell.write_text(yaml.safe_dump(raw))
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-c", "import sys; from vpdrake.cli.main import main; sys.exit(main())",
                        "plan", "flange", "--cell", str(cell), "--out", str(out)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and word in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "Traceback" not in r.stderr and not out.exists()


def test_a_negative_seed_is_one_line_before_any_work(tmp_path):
    r = subprocess.run([sys.executable, "-c", "import sys; from vpdrake.cli.main import main; sys.exit(main())",
                        "plan", "flange", "--seed", "-1", "--out", str(tmp_path / "o")], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and "--seed" in r.stderr and "-1 must be at least 0" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "o").exists()
