"""review.html in a real headless Chromium (Debian's `chromium`): loads offline without console errors, and
the screenshot shows the robot and the coverage-coloured part; the capture times; `--meshcat` never blocks."""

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

from vpdrake.exports import review_html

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
    plan = SimpleNamespace(path=SimpleNamespace(waypoints=waypoints, timeline=timeline),
                           views=[SimpleNamespace(X_WS=X_WB @ fk(q) @ spec.X_FS) for q in view_q],
                           prepared=SimpleNamespace(engine=SimpleNamespace(samples=samples)), first_view=first)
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
    return out, plan


def test_review_page_is_one_offline_file(review):
    out, _ = review
    html = (out / "review.html").read_text()
    assert sorted(p.name for p in out.iterdir()) == ["background.html", "review.html"]  # no temp file left
    # No <script src>, <link href> or <img src> pointing anywhere: three.js and the scene are inline.
    import re

    assert not re.findall(r"<(?:script|link|img)\b[^>]*\b(?:src|href)\s*=", html, flags=re.I)


def test_review_page_in_headless_chromium(review, tmp_path):
    """The page loads with no console error nor network request, and shows the robot and the coloured part."""
    out, plan = review
    end = plan.path.timeline.total_s
    c1 = review_html.plan_captures(plan.path.timeline, np.array([v.X_WS for v in plan.views]))[1]
    mid = round(0.5 * (c1.t_start + c1.t_end), 2)  # standing at view 1: views 0 and 1 measured, 2 not yet
    shots = {}
    browser = Chromium(tmp_path / "profile", size=SIZE)
    try:
        for name, times in (("review", (0.0, mid, end)), ("background", (end,))):
            browser.events.clear()
            browser.call("Page.navigate", session=True, url=(out / f"{name}.html").as_uri())
            browser.wait_for("Page.loadEventFired", timeout=120)
            browser.idle(1.0)
            if name == "review":
                assert problems(browser.events) == []
            for t in times:
                # Stop the playback and go to time t of the recording (Meshcat's own animator).
                browser.call("Runtime.evaluate", session=True,
                             expression=f"viewer.animator.pause(); viewer.animator.seek({t});")
                browser.idle(1.0)
                shots[name, t] = browser.screenshot()
    finally:
        browser.close()
    from PIL import Image

    for (name, t), img in shots.items():  # kept by pytest for a human look
        Image.fromarray(img).save(tmp_path / f"{name}_{t:.1f}.png")
    assert {img.shape for img in shots.values()} == {(SIZE[1], SIZE[0], 3)}
    colors = [tuple(c) for c in review_html.view_colors(3)]

    def count(img: np.ndarray) -> dict[str, int]:
        found = {"robot": _hue_mask(img, UR_BLUE).sum(),
                 "uncovered": _hue_mask(img, review_html.UNCOVERED_RGB, tol=0.02).sum()}
        return found | {f"view {i}": _hue_mask(img, c).sum() for i, c in enumerate(colors)}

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
