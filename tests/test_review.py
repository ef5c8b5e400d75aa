"""review.html in a real headless Chromium (Debian's `chromium`): loads offline without console errors, is
titled with the part, its heads-up line says which view, what time and what coverage is shown, and the
screenshot shows the robot and the coverage-coloured part framed in the middle; the capture times; the
heads-up phases; `--meshcat` never blocks.

Run as a script it screenshots a page for the docs:
`.venv/bin/python tests/test_review.py REVIEW.html OUT.png [VIEW]` (during VIEW's capture, 1-based; default the last).
"""

from __future__ import annotations

import base64
import colorsys
import fcntl
import io
import json
import os
import select
import shutil
import subprocess
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from vpdrake.exports import review_html, review_hud

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
UR_BLUE = (0.35, 0.55, 0.78)  # the robot's blue material in models/ur10e/ur10e.urdf
SIZE = (960, 600)             # screenshot px: software WebGL on 2 cores renders this in about a second


class Chromium:
    """A headless Chromium driven over the DevTools protocol on a pipe (--remote-debugging-pipe, fds 3/4)."""

    def __init__(self, profile: Path, size: tuple[int, int]) -> None:
        if CHROMIUM is None:
            raise RuntimeError("chromium is not installed: the Makefile's SYSTEM_PACKAGES has it (apt-get install chromium)")
        cmd_r, self._cmd_w = os.pipe()
        self._resp_r, resp_w = os.pipe()

        def wire() -> None:  # in the child: Chromium reads commands on fd 3 and answers on fd 4
            # Copies above 10 first, so neither dup2 can overwrite the other pipe's end.
            high = [fcntl.fcntl(fd, fcntl.F_DUPFD, 10) for fd in (cmd_r, resp_w)]
            os.dup2(high[0], 3)
            os.dup2(high[1], 4)

        # Every host name fails to resolve: a page that fetches anything from the network errors out.
        self.proc = subprocess.Popen(
            [CHROMIUM, "--headless", "--no-sandbox", "--remote-debugging-pipe", f"--user-data-dir={profile}",
             "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--host-resolver-rules=MAP * ~NOTFOUND",
             f"--window-size={size[0]},{size[1]}", "--no-first-run", "about:blank"],
            # close_fds=False: subprocess would otherwise close fds 3 and 4 after wire() made them.
            close_fds=False, preexec_fn=wire, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(cmd_r)
        os.close(resp_w)
        self._buf = b""
        self._id = 0
        self.events: list[dict] = []
        page = next(t for t in self.call("Target.getTargets")["targetInfos"] if t["type"] == "page")
        self.session = self.call("Target.attachToTarget", targetId=page["targetId"], flatten=True)["sessionId"]
        for domain in ("Runtime", "Log", "Network", "Page"):
            self.call(f"{domain}.enable", session=True)
        self.call("Emulation.setDeviceMetricsOverride", session=True, width=size[0], height=size[1],
                  deviceScaleFactor=1, mobile=False)

    def _read(self, timeout: float) -> dict | None:
        """The next message, or None after `timeout` s."""
        end = time.monotonic() + timeout
        while b"\0" not in self._buf:
            left = end - time.monotonic()
            if left <= 0 or not select.select([self._resp_r], [], [], left)[0]:
                return None
            chunk = os.read(self._resp_r, 1 << 20)
            if not chunk:
                raise RuntimeError("chromium closed its DevTools pipe")
            self._buf += chunk
        msg, self._buf = self._buf.split(b"\0", 1)
        return json.loads(msg)

    def call(self, method: str, session: bool = False, timeout: float = 60.0, **params) -> dict:
        """Send one command and return its result (events that arrive meanwhile are kept)."""
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params}
        if session:
            msg["sessionId"] = self.session
        os.write(self._cmd_w, json.dumps(msg).encode() + b"\0")
        end = time.monotonic() + timeout
        while (reply := self._read(end - time.monotonic())) is not None:
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply["result"]
            self.events.append(reply)
        raise TimeoutError(method)

    def wait_for(self, event: str, timeout: float) -> None:
        """Collect events until `event` arrives."""
        end = time.monotonic() + timeout
        while not any(e.get("method") == event for e in self.events):
            msg = self._read(end - time.monotonic())
            if msg is None:
                raise TimeoutError(event)
            self.events.append(msg)

    def idle(self, seconds: float) -> None:
        """Let the page run for `seconds`, collecting its events."""
        end = time.monotonic() + seconds
        while (msg := self._read(end - time.monotonic())) is not None:
            self.events.append(msg)

    def screenshot(self) -> np.ndarray:
        """(h, w, 3) uint8 RGB of the page."""
        from PIL import Image

        data = base64.b64decode(self.call("Page.captureScreenshot", session=True, format="png")["data"])
        return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))

    def close(self) -> None:
        try:
            self.call("Browser.close", timeout=10)
        except (RuntimeError, TimeoutError, OSError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        os.close(self._cmd_w)
        os.close(self._resp_r)


def problems(events: list[dict]) -> list[str]:
    """Console errors, uncaught exceptions, failed loads and any request leaving the machine."""
    out = []
    for e in events:
        m, p = e.get("method"), e.get("params", {})
        if m == "Runtime.exceptionThrown":
            out.append(f"exception: {p['exceptionDetails'].get('exception', {}).get('description') or p['exceptionDetails']['text']}")
        elif m == "Runtime.consoleAPICalled" and p["type"] in ("error", "assert"):
            out.append(f"console.{p['type']}: {[a.get('value', a.get('description')) for a in p['args']]}")
        elif m == "Log.entryAdded" and p["entry"]["level"] == "error":
            out.append(f"log error: {p['entry']['text']} {p['entry'].get('url', '')}")
        elif m == "Network.requestWillBeSent" and not p["request"]["url"].startswith(("file:", "data:", "blob:", "about:")):
            out.append(f"network request: {p['request']['url']}")
        elif m == "Network.loadingFailed":
            out.append(f"load failed: {p.get('errorText')}")
    return out


def _hue_mask(img: np.ndarray, rgb: tuple[float, float, float], tol: float = 0.035) -> np.ndarray:
    """Pixels of the hue of `rgb` (any shading), clearly coloured (not the grey background)."""
    x = img.astype(float) / 255.0
    mx, mn = x.max(axis=2), x.min(axis=2)
    chroma = mx - mn
    r, g, b = x[..., 0], x[..., 1], x[..., 2]
    safe = np.where(chroma > 0, chroma, 1.0)
    h = np.where(mx == r, ((g - b) / safe) % 6, np.where(mx == g, (b - r) / safe + 2, (r - g) / safe + 4)) / 6.0
    h0 = colorsys.rgb_to_hsv(*rgb)[0]
    dh = np.abs((h - h0 + 0.5) % 1.0 - 0.5)
    return (dh < tol) & (chroma > 0.12) & (mx > 0.15)


# --- a small plan on the default part: 3 views, the movej timeline, samples coloured by view --------

def _fake_plan():
    """Just what review_html reads from an InspectionPlan, built from the real cell, part and motion model."""
    from vpdrake.cell.config import CellConfig
    from vpdrake.cell.sensor import load_sensor_spec
    from vpdrake.mesh.workpieces import load_workpiece, pose_to_matrix
    from vpdrake.planning.movej import MotionParams, program_timeline
    from vpdrake.robot.ur_kinematics import Q_HOME, fk

    config = CellConfig()
    spec = load_sensor_spec()
    workpiece = load_workpiece(config.workpiece, table_z=config.table.top_z)
    rng = np.random.default_rng(0)
    view_q = Q_HOME + rng.uniform(-0.5, 0.5, (3, 6))
    waypoints = ([SimpleNamespace(kind="home", q=Q_HOME, view_index=None)]
                 + [SimpleNamespace(kind="view", q=q, view_index=i) for i, q in enumerate(view_q)]
                 + [SimpleNamespace(kind="home", q=Q_HOME, view_index=None)])
    params = MotionParams(speed=1.05, accel=1.4, settle_s=0.3, capture_s=0.2)
    timeline = program_timeline(waypoints, params)
    X_WB = pose_to_matrix(config.robot_base_xyzrpy)
    mesh = workpiece.mesh_in_world()
    points, faces = trimesh.sample.sample_surface_even(mesh, 20000, seed=1)
    # Coverage by bands along x: a quarter uncovered, the rest split between the three views.
    first = np.digitize(points[:, 0], np.quantile(points[:, 0], [0.25, 0.5, 0.75])) - 1
    samples = SimpleNamespace(points=points, normals=mesh.face_normals[faces], spacing=0.004)
    # Each view's cumulative coverage: the share of samples measured by it and the views before it (the even
    # sampling makes shares of samples shares of area; every sample counts as reachable here).
    coverage = [{"reachable": float(np.mean((first >= 0) & (first <= i)))} for i in range(3)]
    plan = SimpleNamespace(path=SimpleNamespace(waypoints=waypoints, timeline=timeline),
                           views=[SimpleNamespace(X_WS=X_WB @ fk(q) @ spec.X_FS, coverage=c)
                                  for q, c in zip(view_q, coverage)],
                           prepared=SimpleNamespace(engine=SimpleNamespace(samples=samples)), first_view=first,
                           coverage=coverage[-1])
    return plan, workpiece, spec, config


@pytest.fixture(scope="module")
def review(tmp_path_factory):
    plan, workpiece, spec, config = _fake_plan()
    out = tmp_path_factory.mktemp("review")
    review_html.write_review_html(out / "review.html", plan, workpiece, spec, config)
    # The same page without the robot and the part: what the background alone looks like.
    from pydrake.geometry import Meshcat, MeshcatParams

    meshcat = Meshcat(MeshcatParams(port=0))
    review_html.review_plan(meshcat, plan, workpiece, spec, config)
    for path in ("/drake/visualizer/ur10e", "/drake/visualizer/n35", "/review/part",
                 "/drake/visualizer/workpiece_visual"):
        meshcat.Delete(path)
    (out / "background.html").write_text(meshcat.StaticHtml())
    del meshcat
    return out, plan, workpiece


def test_review_page_is_one_offline_file(review):
    out, *_ = review
    html = (out / "review.html").read_text()
    assert sorted(p.name for p in out.iterdir()) == ["background.html", "review.html"]  # no temp file left
    # No <script src>, <link href> or <img src> pointing anywhere: three.js and the scene are inline.
    import re

    assert not re.findall(r"<(?:script|link|img)\b[^>]*\b(?:src|href)\s*=", html, flags=re.I)


def _seek(browser: Chromium, t: float) -> None:
    """Stop the playback and go to time t (s) of the recording (Meshcat's own animator), then let it draw."""
    browser.call("Runtime.evaluate", session=True, expression=f"viewer.animator.pause(); viewer.animator.seek({t});")
    browser.idle(1.0)


def _page_value(browser: Chromium, expression: str):
    """The value of a JavaScript expression in the page."""
    return browser.call("Runtime.evaluate", session=True, expression=expression, returnByValue=True)["result"]["value"]


def test_review_page_in_headless_chromium(review, tmp_path):
    """The page loads with no console error nor network request, is titled with the part, says view, time and
    coverage, and shows the robot and the coloured part, framed in the middle of the picture."""
    out, plan, workpiece = review
    timeline = plan.path.timeline
    end = timeline.total_s
    c1 = review_html.plan_captures(timeline, np.array([v.X_WS for v in plan.views]))[1]
    # During view 1's capture segment: views 0 and 1 measured, 2 not yet.
    mid = round(0.5 * (c1.t_capture + c1.t_end), 2)
    shots, hud = {}, {}
    browser = Chromium(tmp_path / "profile", size=SIZE)
    try:
        for name, times in (("review", (0.0, mid, end)), ("background", (end,))):
            browser.events.clear()
            browser.call("Page.navigate", session=True, url=(out / f"{name}.html").as_uri())
            browser.wait_for("Page.loadEventFired", timeout=120)
            browser.idle(1.0)
            if name == "review":
                assert problems(browser.events) == []
                title = _page_value(browser, "document.title")
            for t in times:
                _seek(browser, t)
                shots[name, t] = browser.screenshot()
                if name == "review":
                    hud[t] = _page_value(browser, f"document.getElementById('{review_hud.HUD_ID}').textContent")
    finally:
        browser.close()
    from PIL import Image

    for (name, t), img in shots.items():  # kept by pytest for a human look
        Image.fromarray(img).save(tmp_path / f"{name}_{t:.1f}.png")
    assert {img.shape for img in shots.values()} == {(SIZE[1], SIZE[0], 3)}
    # The title names the part and the plan; the heads-up line says which view, when, and the coverage so far.
    assert workpiece.name in title and f"{len(plan.views)} views" in title and "Drake MeshCat" not in title, title
    n = len(plan.views)
    assert f"moving to view 1 of {n}" in hud[0.0] and "coverage 0.0 %" in hud[0.0], hud[0.0]
    assert f"capturing view 2 of {n}" in hud[mid], hud[mid]
    assert f"coverage {100 * plan.views[1].coverage['reachable']:.1f} %" in hud[mid], hud[mid]
    assert f"t {mid:.2f} / {end:.2f} s" in hud[mid], hud[mid]
    assert f"coverage {100 * plan.views[-1].coverage['reachable']:.1f} %" in hud[end], hud[end]
    # The page's script builds the line as review_hud.hud_text does (the unit test below checks that one).
    phases = review_hud.hud_phases(timeline, [v.coverage["reachable"] for v in plan.views])
    assert [hud[t] for t in (0.0, mid)] == [review_hud.hud_text(phases, n, end, t) for t in (0.0, mid)]
    colors = [tuple(c) for c in review_html.view_colors(3)]

    def masks(img: np.ndarray) -> dict[str, np.ndarray]:
        found = {"robot": _hue_mask(img, UR_BLUE), "uncovered": _hue_mask(img, review_html.UNCOVERED_RGB, tol=0.02)}
        return found | {f"view {i}": _hue_mask(img, c) for i, c in enumerate(colors)}

    def count(img: np.ndarray) -> dict[str, int]:
        return {k: int(m.sum()) for k, m in masks(img).items()}

    start, now, done = (count(shots["review", t]) for t in (0.0, mid, end))
    bg = count(shots["background", end])
    # The background alone has none of these colours: the masks do not fire on the grey gradient or the table.
    assert max(bg.values()) < 30, bg
    # At the start the robot and the uncovered part only; coverage then appears capture by capture.
    assert start["robot"] > 800 and start["uncovered"] > 100 and max(start[f"view {i}"] for i in range(3)) < 30, start
    assert now["view 0"] > 100 and now["view 1"] > 100 and now["view 2"] < 30, now
    assert done["robot"] > 800 and min(done.values()) > 100, done
    # The robot stands elsewhere at view 1 than at home.
    moved = _hue_mask(shots["review", 0.0], UR_BLUE) ^ _hue_mask(shots["review", mid], UR_BLUE)
    assert moved.sum() > 200, moved.sum()
    img = shots["review", end]
    bg_img = shots["background", end]
    # And the page is not one flat canvas: the pictures differ where the robot and the part stand.
    assert (np.abs(img.astype(int) - bg_img.astype(int)).max(axis=2) > 30).mean() > 0.01
    # Framed: at the end every sample is coloured, so the part is the union of the samples' colours; it lies
    # around the picture's centre and spans a fair share of its width and height.
    part = np.logical_or.reduce([m for k, m in masks(img).items() if k != "robot"])
    ys, xs = np.nonzero(part)
    h, w = part.shape
    (x0, x1), (y0, y1) = np.percentile(xs, [1, 99]), np.percentile(ys, [1, 99])
    assert abs(0.5 * (x0 + x1) - w / 2) < 0.15 * w and abs(0.5 * (y0 + y1) - h / 2) < 0.15 * h, (x0, x1, y0, y1)
    assert x1 - x0 > 0.15 * w and y1 - y0 > 0.15 * h, (x0, x1, y0, y1)


def test_captures_follow_the_movej_timeline():
    """Each capture's still time starts at arrival (closed-form trapezoid sums) and lasts settle + capture."""
    plan, *_ = _fake_plan()
    timeline = plan.path.timeline
    v, a, settle, cap = 1.05, 1.4, 0.3, 0.2
    q = [w.q for w in plan.path.waypoints]
    t, expected = 0.0, []
    for i in range(1, len(q) - 1):
        d = np.max(np.abs(q[i] - q[i - 1]))
        t += d / v + v / a if d >= v * v / a else 2 * np.sqrt(d / a)
        expected.append((t, t + settle + cap))
        t += settle + cap
    got = review_html.plan_captures(timeline, np.array([x.X_WS for x in plan.views]))
    assert [c.view for c in got] == [0, 1, 2]
    np.testing.assert_allclose([(c.t_start, c.t_end) for c in got], expected, atol=1e-12)
    # The capture segment starts once the sensor has settled.
    np.testing.assert_allclose([c.t_capture for c in got], [a + settle for a, _ in expected], atol=1e-12)


def test_heads_up_phases_follow_the_timeline():
    """Moving to, settling at and capturing each view in turn, then home; the coverage steps up as each
    capture segment starts (when that view's samples take its colour)."""
    plan, *_ = _fake_plan()
    timeline = plan.path.timeline
    cov = [v.coverage["reachable"] for v in plan.views]
    caps = review_html.plan_captures(timeline, np.array([x.X_WS for x in plan.views]))
    expected, before, was = [], 0.0, 0.0
    for c in caps:
        expected += [(before, c.view, "moving to", was), (c.t_start, c.view, "settling at", was),
                     (c.t_capture, c.view, "capturing", cov[c.view])]
        before, was = c.t_end, cov[c.view]
    expected.append((before, caps[-1].view, "returning home after", was))
    phases = review_hud.hud_phases(timeline, cov)
    assert [(p.view, p.doing) for p in phases] == [e[1:3] for e in expected]
    np.testing.assert_allclose([(p.t0, p.coverage) for p in phases], [(e[0], e[3]) for e in expected], atol=1e-12)
    n, total = len(plan.views), timeline.total_s
    text = review_hud.hud_text(phases, n, total, caps[1].t_capture - 1e-6)
    assert text.startswith(f"settling at view 2 of {n} ") and f"coverage {100 * cov[0]:.1f} %" in text, text
    text = review_hud.hud_text(phases, n, total, caps[1].t_capture + 1e-6)
    assert text.startswith(f"capturing view 2 of {n} ") and f"coverage {100 * cov[1]:.1f} %" in text, text
    assert review_hud.hud_text(phases, n, total, total).startswith(f"returning home after view {n} of {n} ")


def test_heads_up_page_escapes_the_title():
    """The part's name goes into <title> escaped; the line, its style and script go before </body>."""
    page = "<html><head><title>Drake MeshCat</title></head><body><div id=x></div></body></html>"
    out = review_hud.add_heads_up(page, "a</title><b>&", [review_hud.Phase(0.0, 0, "moving to", 0.0)], 1, 1.0)
    assert "<title>a&lt;/title&gt;&lt;b&gt;&amp;</title>" in out and "Drake MeshCat" not in out
    assert out.index(f'<div id="{review_hud.HUD_ID}">') > out.index("<div id=x>") and out.endswith("</body></html>")


def test_view_colours_avoid_red_and_the_robot_blue():
    hues = [colorsys.rgb_to_hsv(*c)[0] for c in review_html.view_colors(40)]
    blue = colorsys.rgb_to_hsv(*UR_BLUE)[0]
    assert all(min(abs(h - blue), 1 - abs(h - blue)) > 0.1 and 0.08 < h < 0.95 for h in hues)
    assert len({round(h, 3) for h in hues}) == 40


@pytest.mark.parametrize("tty", [False, True])
def test_meshcat_flag_waits_only_on_a_terminal(monkeypatch, capsys, tmp_path, tty):
    from vpdrake.cli import plan_cmd

    plan, workpiece, spec, config = _fake_plan()
    asked = []
    monkeypatch.setattr("sys.stdin", SimpleNamespace(isatty=lambda: tty))
    monkeypatch.setattr("builtins.input", lambda prompt="": asked.append(prompt) or "")
    plan_cmd._show(plan, workpiece, spec, config, tmp_path)
    assert len(asked) == (1 if tty else 0)
    if not tty:
        assert "stdin is not a terminal" in capsys.readouterr().out


def screenshot_page(page: Path, png: Path, view: int | None = None, size: tuple[int, int] = SIZE) -> str:
    """Save a PNG of `page` paused in the middle of a view's capture (1-based, default the last) and return its
    heads-up line."""
    from PIL import Image

    with __import__("tempfile").TemporaryDirectory() as profile:
        browser = Chromium(Path(profile), size=size)
        try:
            browser.call("Page.navigate", session=True, url=Path(page).resolve().as_uri())
            browser.wait_for("Page.loadEventFired", timeout=120)
            browser.idle(1.0)
            phases = _page_value(browser, "vpdrakeHud.data.phases")
            shot = [i for i, p in enumerate(phases) if p[2] == "capturing" and (view is None or p[1] == view - 1)]
            if not shot:
                raise SystemExit(f"{page} has no capture of view {view}")
            i = shot[-1]
            t_end = phases[i + 1][0] if i + 1 < len(phases) else _page_value(browser, "vpdrakeHud.data.total")
            _seek(browser, 0.5 * (phases[i][0] + t_end))
            img = browser.screenshot()
            line = _page_value(browser, f"document.getElementById('{review_hud.HUD_ID}').textContent")
        finally:
            browser.close()
    Image.fromarray(img).save(png, optimize=True)
    return line


if __name__ == "__main__":
    import sys

    if len(sys.argv) not in (3, 4):
        raise SystemExit("usage: python tests/test_review.py REVIEW.html OUT.png [VIEW]")
    print(screenshot_page(Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3]) if len(sys.argv) == 4 else None))
