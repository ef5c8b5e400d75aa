"""report.png: the views render what a closed form says they show, and the page is drawn by pixels."""

from __future__ import annotations

import io
from types import SimpleNamespace
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from vpdrake.cell.config import CellConfig
from vpdrake.exports.report_png import CATEGORIES, MISSED, ReportJob, report_data, sample_categories, write_report_png
from vpdrake.exports.report_views import render_view
from vpdrake.util.errors import VpdrakeError


def _grid(side: float, spacing: float, z: float) -> np.ndarray:
    """Points `spacing` apart on a side x side square at height z, centred on the z axis."""
    t = np.arange(-side / 2 + spacing / 2, side / 2, spacing)
    x, y = np.meshgrid(t, t)
    return np.c_[x.ravel(), y.ravel(), np.full(x.size, z)]


def _opaque_area(img) -> float:
    left, right, bottom, top = img.extent
    h, w = img.rgba.shape[:2]
    return float(np.count_nonzero(img.rgba[..., 3] > 0)) * (right - left) / w * (top - bottom) / h


def test_a_square_seen_from_above_covers_its_area_and_is_not_seen_edge_on():
    s = 0.005
    p = _grid(0.2, s, 0.0)
    n = np.tile([0.0, 0.0, 1.0], (len(p), 1))
    img = render_view(p, n, np.ones((len(p), 3)), s, (0, 0, 1))
    # the discs reach past the edge by at most their radius: between the square and its grown outline
    assert 0.2**2 <= _opaque_area(img) <= (0.2 + 2 * 1.4 * s) ** 2
    assert _opaque_area(render_view(p, n, np.ones((len(p), 3)), s, (0, -1, 0))) == 0.0  # edge-on: no sample faces it


def test_the_nearer_surface_hides_the_farther_one():
    """A small red square 1 cm above a large blue one: from above, red shows its own area; from below (both
    facing up, so neither faces the viewer) nothing shows."""
    s = 0.004
    top, bottom = _grid(0.1, s, 0.01), _grid(0.3, s, 0.0)
    p = np.r_[top, bottom]
    rgb = np.r_[np.tile([1.0, 0, 0], (len(top), 1)), np.tile([0, 0, 1.0], (len(bottom), 1))]
    n = np.tile([0.0, 0.0, 1.0], (len(p), 1))
    img = render_view(p, n, rgb, s, (0, 0, 1))
    left, right, bottom_, top_ = img.extent
    pix = (right - left) / img.rgba.shape[1] * (top_ - bottom_) / img.rgba.shape[0]
    opaque = img.rgba[..., 3] > 0
    red = opaque & (img.rgba[..., 0] > img.rgba[..., 2])
    assert 0.1**2 <= np.count_nonzero(red) * pix <= (0.1 + 2 * 1.4 * s) ** 2
    assert np.count_nonzero(opaque & ~red) * pix == pytest.approx(0.3**2 - 0.1**2, rel=0.08)
    assert not np.any(render_view(p, n, rgb, s, (0, 0, -1)).rgba[..., 3] > 0)


def test_sample_categories_follow_the_masks_precedence():
    cov = np.array([1, 0, 0, 0, 1], bool)
    insp = np.array([1, 1, 1, 1, 0], bool)
    reach = np.array([1, 1, 0, 0, 1], bool)
    meas = np.array([1, 1, 1, 0, 1], bool)
    names = [CATEGORIES[k][0] for k in sample_categories(cov, insp, reach, meas)]
    assert names == ["covered", "missed (reachable)", "unreachable (measurable)", "unmeasurable",
                     "on the table (not inspectable)"]


def _plate_plan(missed_share: float):
    """A plan of a 0.2 m square plate seen from above as report_data reads it; the plan misses the
    plate's -x `missed_share` of it (all reachable)."""
    s = 0.004
    p = _grid(0.2, s, 1.0) + [1.2, -0.6, 0.0]
    n = np.tile([0.0, 0.0, 1.0], (len(p), 1))
    covered = p[:, 0] - 1.1 >= 0.2 * missed_share
    ones = np.ones(len(p), bool)
    areas = np.full(len(p), s * s)
    m2 = {k: float(areas.sum()) for k in ("total_area", "inspectable", "measurable", "reachable")}
    share = float(covered.mean())
    curve = [{"reachable": share * f, "inspectable": share * f, "total_area": share * f} for f in (0.5, 1.0)]
    samples = SimpleNamespace(points=p, normals=n, areas=areas, spacing=s, inspectable=ones)
    basis = SimpleNamespace(reachable=ones, measurable=ones, areas_m2=lambda: m2)
    cover = SimpleNamespace(objective="set_cover", bound_method="lagrangian", views=[0, 1], bound=2.0,
                            solver="highs", optimal=True, gap=0.0)
    cycle = {"total_s": 9.0, "motion_s": 7.0, "settle_s": 1.5, "capture_s": 0.5}
    plan = SimpleNamespace(
        prepared=SimpleNamespace(engine=SimpleNamespace(samples=samples, config=CellConfig()), basis=basis),
        covered=covered, curve=curve, views=[0, 1], cover=cover,
        coverage={k: share for k in ("reachable", "measurable", "inspectable", "total_area")},
        path=SimpleNamespace(timeline=SimpleNamespace(cycle=cycle)))
    return plan, SimpleNamespace(name="plate")


def _red_pixels(png: bytes) -> int:
    """Pixels of the missed category's hue (red over green and blue, whatever the shading)."""
    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=float) / 255
    r, g, b = a[..., 0], a[..., 1], a[..., 2]
    return int(np.count_nonzero((r > 0.45) & (g < 0.45 * r) & (b < 0.45 * r)))


def test_report_shows_the_missed_patch_and_says_its_share(tmp_path: Path):
    """The legend's share is the missed area over the plate's (brute force over the grid); the page's red
    pixels grow with the missed patch (the legend's swatch is red too, the same in both)."""
    plan, part = _plate_plan(0.25)
    data = report_data(plan, part)
    expected = np.count_nonzero(~plan.covered) / len(plan.covered)
    assert data["shares"][MISSED] == pytest.approx(expected)
    assert data["counts"][MISSED] == np.count_nonzero(~plan.covered)
    write_report_png(tmp_path / "quarter.png", plan, part)
    write_report_png(tmp_path / "none.png", *_plate_plan(0.0))
    png = (tmp_path / "quarter.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert Image.open(io.BytesIO(png)).size == (1400, 960)
    # Three of the four views see the plate from above or obliquely: each shows the quarter in red.
    assert _red_pixels(png) - _red_pixels((tmp_path / "none.png").read_bytes()) > 2000


def test_report_drawn_beside_the_plan_is_the_one_drawn_here(tmp_path: Path) -> None:
    """ReportJob's process draws report.png byte for byte as this process does from the same data; a
    drawing process that dies is a one-line VpdrakeError and writes nothing."""
    from vpdrake.exports.report_png import draw_report

    plan, part = _plate_plan(0.25)
    data = report_data(plan, part)
    draw_report(tmp_path / "here.png", data)
    job = ReportJob()
    job._send(data)
    job.write(tmp_path / "beside.png")
    job.close()
    assert (tmp_path / "beside.png").read_bytes() == (tmp_path / "here.png").read_bytes()
    job = ReportJob()
    job._proc.kill()
    job.draw(plan, part)
    with pytest.raises(VpdrakeError, match="drawing report.png failed"):
        job.write(tmp_path / "never.png")
    job.close()
    assert not (tmp_path / "never.png").exists()
