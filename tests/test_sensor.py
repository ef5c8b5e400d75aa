"""The sensor description file: intrinsics from the data sheet, range, noise law, mount frame."""

from __future__ import annotations

import numpy as np
import pytest

from vpdrake.util.errors import VpdrakeError
from vpdrake.cell.sensor import load_sensor_spec


def test_n35_intrinsics_follow_the_data_sheet():
    s = load_sensor_spec()
    assert (s.width, s.height) == (1280, 1024)
    # 0.383 mm per pixel at 400 mm working distance.
    assert s.fx == pytest.approx(0.400 / 0.000383, abs=0.01)
    assert s.fy == pytest.approx(s.fx)
    assert (s.cx, s.cy) == (639.5, 511.5)
    assert (s.depth_min, s.depth_max) == (0.312, 0.464)
    fov_x = np.degrees(2 * np.arctan(s.width / 2 / s.fx))
    assert fov_x == pytest.approx(62.68, abs=0.5)  # the seed's simulated field of view


def test_noise_grows_with_distance_squared():
    s = load_sensor_spec()
    assert s.depth_sigma(0.4) == pytest.approx(0.000192)
    assert s.depth_sigma(0.8) == pytest.approx(4 * 0.000192)


def test_mount_puts_the_optical_axis_where_the_seed_says():
    s = load_sensor_spec()
    R_FS = s.X_FS[:3, :3]
    assert np.allclose(R_FS.T @ R_FS, np.eye(3), atol=1e-12)
    assert np.linalg.det(R_FS) == pytest.approx(1.0)
    # Seed: axis (0.5, -0.866, 0) in ee_link, whose x is tool0's z and whose y is -tool0's x.
    axis_in_tool0 = 0.5 * np.array([0, 0, 1.0]) - 0.866 * np.array([-1.0, 0, 0])
    assert np.allclose(R_FS[:, 2], axis_in_tool0 / np.linalg.norm(axis_in_tool0), atol=1e-9)
    # Origin (0.329, -0.094, -0.019) in ee_link: ee z is -tool0 y.
    assert np.allclose(s.X_FS[:3, 3], [0.094, 0.019, 0.329], atol=1e-12)


def test_scaled_sensor_keeps_the_field_of_view():
    s = load_sensor_spec()
    small = s.scaled(320)
    assert (small.width, small.height) == (320, 256)
    assert small.width / small.fx == pytest.approx(s.width / s.fx)


def test_another_sensor_file_is_read(tmp_path):
    text = (load_sensor_spec().source and open(load_sensor_spec().source).read()).replace(
        "baseline_m: 0.100", "baseline_m: 0.150")
    f = tmp_path / "other.yaml"
    f.write_text(text)
    assert load_sensor_spec(f).baseline == pytest.approx(0.150)


@pytest.mark.parametrize("content", ["camera: [1, 2", "name: x\n", "- a\n- b\n"])
def test_malformed_sensor_file_is_one_line_error(tmp_path, content):
    f = tmp_path / "bad.yaml"
    f.write_text(content)
    with pytest.raises(VpdrakeError) as e:
        load_sensor_spec(f)
    assert "\n" not in str(e.value)


def test_missing_sensor_file(tmp_path):
    with pytest.raises(VpdrakeError, match="not found"):
        load_sensor_spec(tmp_path / "nope.yaml")
