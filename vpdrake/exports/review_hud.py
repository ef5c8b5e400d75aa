"""review.html's title and heads-up line: which view, what time in the cycle and what coverage is shown.

Meshcat's StaticHtml() page is titled "Drake MeshCat" and says nothing about the plan. This module
post-processes that HTML string: a <title> naming the part and the plan, and a fixed-position line
over the 3D view ("capturing view 2 of 7 · t 3.61 / 14.30 s · coverage 54.2 % of the reachable
area"), kept current by a small script that reads the time of Meshcat's own animator (the same
`viewer.animator` the Animations panel's scrubber drives), so playing, pausing and scrubbing all
update it. The phases are worked out here from the program's movej timeline and embedded as JSON:
the page stays one offline file, with no fetch.
"""

from __future__ import annotations

import html
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass

COVERAGE_KEY = "reachable"  # the area a coverage target is stated on (plan.json coverage.target)
HUD_ID = "vpdrake-hud"


@dataclass(frozen=True)
class Phase:
    """From t0 (s) on, until the next phase: what the robot does and the coverage of the captures done."""

    t0: float
    view: int           # 0-based view (execution order) the phase belongs to
    doing: str          # "moving to", "settling at", "capturing", "returning home after"
    coverage: float     # fraction of the reachable area measured by the captures started so far


def hud_phases(timeline, view_coverage: Sequence[float]) -> list[Phase]:
    """The timeline's phases in time order; view_coverage[i]: the coverage after views 0..i (execution order).

    A view's samples count from the start of its capture segment on (not its settle): the line and the
    part's colours then agree that a settling sensor has measured nothing yet.
    """
    from vpdrake.planning.movej import CAPTURE, SETTLE

    phases: list[Phase] = []
    covered = 0.0
    still = [s for s in timeline.segments if s.kind in (SETTLE, CAPTURE) and s.view_index is not None]
    still.sort(key=lambda s: (s.t0, s.kind != SETTLE))
    last_end, last_view = 0.0, None
    for s in still:
        v = int(s.view_index)
        if v != last_view:  # the move towards v starts where the previous view's still time ends
            phases.append(Phase(last_end, v, "moving to", covered))
        if s.kind == CAPTURE:
            covered = float(view_coverage[v])
        phases.append(Phase(s.t0, v, "settling at" if s.kind == SETTLE else "capturing", covered))
        last_end, last_view = s.t0 + s.duration, v
    if last_view is not None and last_end < timeline.total_s:
        phases.append(Phase(last_end, last_view, "returning home after", covered))
    # Zero-length phases (no settle, a view reached at t=0) would never show: drop all but the last at a time.
    return [p for i, p in enumerate(phases) if i + 1 == len(phases) or phases[i + 1].t0 > p.t0]


def hud_text(phases: Sequence[Phase], n_views: int, total_s: float, t: float) -> str:
    """The line the page shows at time t (s); the page's script builds the same string (tests compare them)."""
    p = next((q for q in reversed(phases) if q.t0 <= t), phases[0] if phases else None)
    where = f"{p.doing} view {p.view + 1} of {n_views}" if p else f"{n_views} views"
    return (f"{where} · t {min(max(t, 0.0), total_s):.2f} / {total_s:.2f} s · "
            f"coverage {100 * (p.coverage if p else 0.0):.1f} % of the {COVERAGE_KEY} area")


def review_title(part: str, n_views: int, total_s: float, coverage: float) -> str:
    """The page's <title>: the part and the plan (views, cycle, coverage)."""
    return (f"{part}: {n_views} views, {total_s:.1f} s cycle, {100 * coverage:.1f} % of the {COVERAGE_KEY} "
            "area - vpdrake review")


# The line's script: the animator's time is the latest of its actions' (what Meshcat's scrubber shows);
# each frame the phase at that time is looked up and the text rebuilt as hud_text() builds it.
_SCRIPT = """
(function () {
  const hud = __DATA__;
  const el = document.getElementById("__ID__");
  const pct = (x) => (100 * x).toFixed(1);
  function text(t) {
    let p = null;
    for (const q of hud.phases) { if (q[0] <= t) p = q; }
    if (p === null && hud.phases.length) p = hud.phases[0];
    const where = p ? `${p[2]} view ${p[1] + 1} of ${hud.n}` : `${hud.n} views`;
    const tt = Math.min(Math.max(t, 0), hud.total);
    return `${where} \\u00b7 t ${tt.toFixed(2)} / ${hud.total.toFixed(2)} s \\u00b7 ` +
           `coverage ${pct(p ? p[3] : 0)} % of the ${hud.key} area`;
  }
  function now() {
    const a = (typeof viewer !== "undefined") ? viewer.animator : null;
    return (a && a.actions.length) ? a.actions.reduce((m, x) => Math.max(m, x.time), 0) : 0;
  }
  let shown = null;
  function tick() {
    const s = text(now());
    if (s !== shown) { el.textContent = s; shown = s; }
    requestAnimationFrame(tick);
  }
  // For a reader of the page (tests, a screenshot script): the phases and the text at a time.
  window.vpdrakeHud = {data: hud, text: text};
  tick();
})();
"""

_STYLE = """
#__ID__ {
  position: fixed; left: 8px; bottom: 8px; z-index: 10; pointer-events: none;
  padding: 4px 10px; border-radius: 4px; background: rgba(0, 0, 0, 0.65); color: #fff;
  font: 14px/1.4 monospace; white-space: pre;
}
"""


def add_heads_up(page: str, title: str, phases: Sequence[Phase], n_views: int, total_s: float) -> str:
    """StaticHtml's page with `title` and the heads-up line (a div, its style and script before </body>)."""
    data = {"n": n_views, "total": total_s, "key": COVERAGE_KEY,
            "phases": [[p.t0, p.view, p.doing, p.coverage] for p in phases]}
    # "</" inside a script would end it early (a part named "</script>"): JSON allows "<\/" for it.
    js = _SCRIPT.replace("__DATA__", json.dumps(data).replace("</", "<\\/")).replace("__ID__", HUD_ID)
    block = (f'<style>{_STYLE.replace("__ID__", HUD_ID)}</style>\n<div id="{HUD_ID}"></div>\n'
             f"<script>{js}</script>\n")
    page, n = re.subn(r"<title>.*?</title>", lambda m: f"<title>{html.escape(title)}</title>", page, count=1,
                      flags=re.S)
    if n == 0:  # a Drake whose page has no title: give it one at the top of <head>
        page = page.replace("<head>", f"<head><title>{html.escape(title)}</title>", 1)
    at = page.rfind("</body>")
    return page[:at] + block + page[at:] if at >= 0 else page + block
