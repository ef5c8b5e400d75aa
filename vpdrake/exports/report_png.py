"""report.png: one page a reviewer reads: the part from four named viewpoints coloured by what the plan does
with each part of its surface, the coverage against the number of views with the planner's bound, and the
plan's figures (views, coverage, cycle, gap) with the robot, the vpdrake version and the machine that planned.

Drawing it costs the plan command ~1.7 s of matplotlib on one core while the other idles, so `ReportJob`
draws it in a process of its own (`python -m vpdrake.exports.report_png`, which imports numpy and matplotlib
only) from the few arrays it needs, while the plan goes on with the seed voxel figure, the view clouds and the
other exports. The process starts with the plan, at the lowest CPU priority: it imports matplotlib on whatever
core the plan leaves idle and waits for the figure's data, so after verification only the drawing is left.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import logging
import os
import pickle
import platform
import subprocess
import sys
import threading
from pathlib import Path
from typing import BinaryIO

import numpy as np

from vpdrake.exports.report_views import VIEWPOINTS, render_view
from vpdrake.util.errors import VpdrakeError

log = logging.getLogger(__name__)

# The drawing process's CPU priority: the lowest, so its early imports take only a core the plan leaves idle.
NICENESS = 19
# What the plan does with each sample, in drawing order of the legend: (name, RGB). Covered: some view
# measures it; missed: a reachable view could, none of the plan's does; unreachable: the sensor alone could
# measure it, no reachable collision-free view can; unmeasurable: no sensor pose can (occluded, too steep);
# on the table: the face the part rests on, not inspectable. Hues far apart, so each reads apart when shaded.
CATEGORIES: tuple[tuple[str, tuple[float, float, float]], ...] = (
    ("covered", (0.13, 0.63, 0.30)),
    ("missed (reachable)", (0.86, 0.12, 0.12)),
    ("unreachable (measurable)", (0.98, 0.60, 0.00)),
    ("unmeasurable", (0.45, 0.25, 0.85)),
    ("on the table (not inspectable)", (0.72, 0.72, 0.72)),
)
COVERED, MISSED, UNREACHABLE, UNMEASURABLE, ON_TABLE = range(len(CATEGORIES))
# The curve's normalisations: (plan.curve key, legend label, line style, marker); distinct styles so that
# curves a fraction of a percent apart (reachable and inspectable often are) both stay visible.
CURVES = (("reachable", "of the reachable area", "-", "o"), ("inspectable", "of the inspectable area", "--", "s"),
          ("total_area", "of the whole mesh (seed)", ":", "^"))
FIGSIZE = (14.0, 9.6)  # inches; at DPI a 1400 x 960 px page
DPI = 100


def sample_categories(covered: np.ndarray, inspectable: np.ndarray, reachable: np.ndarray,
                      measurable: np.ndarray) -> np.ndarray:
    """(n,) int8 index into CATEGORIES of each sample, from the plan's masks (n,) bool: on the table, else
    covered, else missed where reachable, unreachable where measurable, unmeasurable otherwise."""
    cat = np.full(len(covered), UNMEASURABLE, dtype=np.int8)
    cat[np.asarray(measurable, bool)] = UNREACHABLE
    cat[np.asarray(reachable, bool)] = MISSED
    cat[np.asarray(covered, bool)] = COVERED
    cat[~np.asarray(inspectable, bool)] = ON_TABLE
    return cat


def _bound(cover, reachable_m2: float) -> dict:
    """The planner's proven bound as the curve draws it: a coverage at its budget, or a fewest number of views."""
    b = {"objective": cover.objective, "method": cover.bound_method, "views": len(cover.views), "value": float(cover.bound)}
    if cover.objective == "max_coverage":
        b["coverage"] = float(cover.bound / reachable_m2) if reachable_m2 > 0 else 0.0
    return b


def _figure_rows(plan, category: np.ndarray, spacing: float) -> list[tuple[str, str]]:
    """The figures a reviewer checks first, as (label, text) rows."""
    from vpdrake import __version__
    from vpdrake.controllers import controller_of

    c, cyc, cover = plan.coverage, plan.path.timeline.cycle, plan.cover
    config = plan.prepared.engine.config
    robot = config.robot_model()
    bound = (f"at least {cover.bound:g} views reach the target" if cover.objective == "set_cover"
             else f"at most {cover.bound:.4g} m2 with {len(cover.views)} views")
    created = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return [
        ("views", f"{len(plan.views)} ({cover.objective.replace('_', ' ')} by {cover.solver}, "
                  f"{'proven optimal' if cover.optimal else 'not proven optimal'})"),
        ("coverage", " · ".join(f"{c[k]:.1%} of the {name}" for k, name in (
            ("reachable", "reachable area"), ("measurable", "measurable area"), ("inspectable", "inspectable area"),
            ("total_area", "whole mesh")))),
        ("cycle", f"{cyc['total_s']:.1f} s home to home (motion {cyc['motion_s']:.1f} s, settle {cyc['settle_s']:.1f} s, "
                  f"capture {cyc['capture_s']:.1f} s)"),
        ("gap", f"{cover.gap:.1%} (bound: {bound}; {cover.bound_method})"),
        ("samples", f"{len(category):,} samples, {spacing * 1000:.1f} mm apart; "
                    f"{np.count_nonzero(category == COVERED):,} covered"),
        ("robot", f"{robot.label} ({robot.name}), {controller_of(config).name} program"),
        ("made by", f"vpdrake {__version__}, Python {platform.python_version()}, on {platform.node()} "
                    f"({platform.system()} {platform.machine()}, {os.cpu_count()} cores), {created}"),
    ]


def report_data(plan, workpiece) -> dict:
    """What the report shows, as plain arrays and strings: every sample with its category, the coverage
    curve and the bound, the figures and the title."""
    from vpdrake.util.names import sanitize_name

    s = plan.prepared.engine.samples
    basis = plan.prepared.basis
    category = sample_categories(plan.covered, s.inspectable, basis.reachable, basis.measurable)
    areas = np.asarray(s.areas, dtype=float)
    m2 = basis.areas_m2()
    # Shares of the inspectable area (the four that sum to it), the table's of the whole mesh.
    shares = [float(areas[category == k].sum() / (m2["total_area"] if k == ON_TABLE else m2["inspectable"]))
              for k in range(len(CATEGORIES))]
    cyc = plan.path.timeline.cycle
    return {"title": f"{sanitize_name(workpiece.name)}: {len(plan.views)} views, {plan.coverage['reachable']:.1%} "
                     f"of the reachable area, {cyc['total_s']:.1f} s cycle",
            "points": np.asarray(s.points, np.float32), "normals": np.asarray(s.normals, np.float32),
            "category": category, "spacing": float(s.spacing), "shares": shares,
            "counts": [int(np.count_nonzero(category == k)) for k in range(len(CATEGORIES))],
            "curve": {key: [float(c[key]) for c in plan.curve] for key, *_ in CURVES},
            "bound": _bound(plan.cover, m2["reachable"]), "figures": _figure_rows(plan, category, float(s.spacing))}


def _axis_word(v: np.ndarray) -> str:
    """A view axis as the world axis it runs along ("+x"), or "" for an oblique one."""
    k = int(np.argmax(np.abs(v)))
    return f"{'+' if v[k] > 0 else '-'}{'xyz'[k]}" if abs(v[k]) > 0.999 else ""


def _draw_views(fig, cells, data: dict) -> None:
    """The part from each of VIEWPOINTS, its samples in their category's colour."""
    rgb = np.array([c for _, c in CATEGORIES])[np.asarray(data["category"])]
    for cell, (name, toward) in zip(cells, VIEWPOINTS):
        ax = fig.add_subplot(cell)
        img = render_view(data["points"], data["normals"], rgb, data["spacing"], toward)
        ax.imshow(img.rgba, extent=img.extent, interpolation="nearest")
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        for spine in ax.spines.values():
            spine.set_color("0.85")
        ax.set_title(name, fontsize=11)
        right, up = _axis_word(img.right), _axis_word(img.up)
        if right:  # which way the world runs in the picture, where it runs along an axis
            ax.set_xlabel(f"{right} \u2192", fontsize=9, labelpad=2)
            ax.set_ylabel(f"{up} \u2192", fontsize=9, labelpad=2)


def _draw_curve(ax, data: dict) -> None:
    """Coverage after 1..k views in the planner's order, each normalisation in its own style, and the bound."""
    from matplotlib.ticker import MaxNLocator, PercentFormatter

    for (key, label, style, marker), width, size in zip(CURVES, (3.0, 1.4, 1.4), (8, 4, 5)):
        y = data["curve"][key]  # the first drawn widest: a curve drawn over it leaves its edges showing
        ax.plot(np.arange(1, len(y) + 1), y, linestyle=style, marker=marker, markersize=size, linewidth=width,
                label=label)
    b = data["bound"]
    if "coverage" in b:
        ax.plot([b["views"]], [b["coverage"]], marker="*", markersize=14, color="k", linestyle="none",
                label=f"bound with {b['views']} views: {b['coverage']:.1%} ({b['method']})")
    else:
        ax.axvline(b["value"], color="k", linestyle="-.", linewidth=1.2,
                   label=f"bound: at least {b['value']:g} views ({b['method']})")
    ax.set_xlim(0.5, max(len(data["curve"]["reachable"]), b["value"] if "coverage" not in b else 1) + 0.5)
    ax.set_ylim(0.0, 1.02)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.yaxis.set_major_formatter(PercentFormatter(1.0, decimals=0))
    ax.set_xlabel("views (the planner's order, largest gain first)", fontsize=10)
    ax.set_ylabel("coverage", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize=9)
    ax.set_title("coverage against the number of views", fontsize=11)


def _draw_legend(ax, data: dict) -> None:
    """The categories' colours, each with its share of the area and its number of samples."""
    from matplotlib.patches import Patch

    handles = []
    for k, ((name, rgb), share, count) in enumerate(zip(CATEGORIES, data["shares"], data["counts"])):
        of = " of the whole mesh" if k == ON_TABLE else ""  # the others: of the inspectable area (the title)
        handles.append(Patch(color=rgb, label=f"{name}: {share:.1%}{of}\n    {count:,} samples"))
    ax.axis("off")
    ax.legend(handles=handles, loc="center left", fontsize=10, frameon=False,
              title="the surface, share of the inspectable area",
              title_fontproperties={"size": 10.5, "weight": "bold"}, handlelength=2.5, handleheight=1.4)


def build_report(data: dict):
    """The report's matplotlib Figure (Agg, no pyplot state) from `report_data`'s dict."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=FIGSIZE, dpi=DPI)
    gs = fig.add_gridspec(3, 3, height_ratios=(1.0, 1.0, 0.52), width_ratios=(1.0, 1.0, 1.3), left=0.035,
                          right=0.985, top=0.925, bottom=0.015, hspace=0.22, wspace=0.16)
    fig.text(0.035, 0.965, data["title"], fontsize=15, fontweight="bold", va="center")
    _draw_views(fig, [gs[0, 0], gs[0, 1], gs[1, 0], gs[1, 1]], data)
    _draw_curve(fig.add_subplot(gs[0, 2]), data)
    _draw_legend(fig.add_subplot(gs[1, 2]), data)
    ax = fig.add_subplot(gs[2, :])
    ax.axis("off")
    rows = data["figures"]
    for i, (label, text) in enumerate(rows):
        y = 1.0 - (i + 0.5) / len(rows)
        ax.text(0.0, y, label, fontsize=10, fontweight="bold", va="center", transform=ax.transAxes)
        ax.text(0.08, y, text, fontsize=10, va="center", transform=ax.transAxes)
    return fig


def draw_report(path: Path | BinaryIO, data: dict) -> None:
    """Draw `report_data`'s figure into `path` (PNG; a path or a binary file)."""
    import matplotlib

    matplotlib.use("Agg")
    build_report(data).savefig(path, format="png", dpi=DPI)


def write_report_png(path: Path, plan, workpiece) -> None:
    """report.png of the plan: the part by coverage category from four viewpoints, the curve and the figures."""
    draw_report(path, report_data(plan, workpiece))


class ReportJob:
    """report.png drawn by a process of its own: started early (it imports matplotlib meanwhile), handed the
    plan by `draw`, written out by `write(path)`. The PNG comes back on the process's stdout: no temporary
    file to leave behind whatever ends the run."""

    def __init__(self) -> None:
        from vpdrake.util.folders import child_env

        self._proc = subprocess.Popen([sys.executable, "-m", "vpdrake.exports.report_png"], stdin=subprocess.PIPE,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=child_env())
        with contextlib.suppress(OSError):  # where not allowed, it shares the cores evenly: still correct
            os.setpriority(os.PRIO_PROCESS, self._proc.pid, NICENESS)
        self._drawing: threading.Thread | None = None
        self._answer: tuple[bytes, bytes] = (b"", b"")

    @classmethod
    def start(cls) -> ReportJob | None:
        """The drawing process, or None (with a warning: report.png is then drawn in the caller's process)
        where no interpreter can be started."""
        try:
            return cls()
        except OSError as e:
            log.warning("report.png is drawn in this process: its own did not start (%s)", e)
            return None

    def draw(self, plan, workpiece) -> None:
        """Hand the process the plan's figure; it draws while this process goes on."""
        self._send(report_data(plan, workpiece))

    def _send(self, figure: dict) -> None:
        data = pickle.dumps(figure)
        # A thread hands the data over and collects the PNG: the pipe holds 64 kB, and the rest waits until
        # the child reads it.
        self._drawing = threading.Thread(target=self._communicate, args=(data,), daemon=True)
        self._drawing.start()

    def _communicate(self, data: bytes) -> None:
        with contextlib.suppress(OSError, ValueError):  # the child died or was closed: `write` says so
            self._answer = self._proc.communicate(data)

    def write(self, path: Path) -> None:
        """Wait for the drawing, then write it to `path`; VpdrakeError where the drawing process failed."""
        if self._drawing is None:
            raise RuntimeError("ReportJob.write before draw: there is no figure to wait for")
        self._drawing.join()
        png, err = self._answer
        if self._proc.wait() != 0 or not png:
            text = err.decode(errors="replace").strip()
            last = text.splitlines()[-1] if text else f"exit status {self._proc.returncode}"
            raise VpdrakeError(f"drawing report.png failed ({last}); re-run the plan")
        Path(path).write_bytes(png)

    def close(self) -> None:
        """End the drawing process if it still runs, without waiting for it to go: killed at the lowest
        priority on a loaded machine it takes up to ~0.3 s, and an interrupted command has 0.8 s to stop
        (cli.interrupts.GRACE_S). Python's subprocess module reaps it later."""
        if self._proc.poll() is None:
            self._proc.kill()
        if self._drawing is None:  # never handed a figure: its pipes are ours to close (else the thread's)
            for f in (self._proc.stdin, self._proc.stdout, self._proc.stderr):
                with contextlib.suppress(OSError):
                    f.close()


def _serve() -> None:
    """The drawing process: matplotlib imported before the data comes; the PNG to stdout, nothing if no data came."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot  # noqa: F401
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401

    data = sys.stdin.buffer.read()
    if data:
        png = io.BytesIO()
        draw_report(png, pickle.loads(data))
        sys.stdout.buffer.write(png.getvalue())


if __name__ == "__main__":
    _serve()
