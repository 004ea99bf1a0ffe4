"""Benchmark reports: a paper-style Markdown table, a CSV and plots.

:func:`write_report` takes the result sets of several agents on one benchmark
and writes to an output directory:

* ``report.md`` — the table laid out like the NavOL paper's (one row per
  agent; per scene SR and SPL in %, then mSR / mSPL = means over scenes), a
  second table with the overall 95 % bootstrap CIs, the anchors' Euclidean SPL
  (labelled), termination counts and collisions, and rows for DD-PPO,
  iPlanner, ViPlanner and NavDP's released weights left empty: those weights
  are not available here.
* ``summary.csv`` — one row per (agent, scene) plus the overall row, with CIs.
* ``rates.png`` (SR / SPL with CIs per agent), ``difficulty.png`` (success
  by difficulty), ``failures_<agent>.png`` (top-down traces of a seeded
  sample of failures, when records carry trajectories).
"""

from __future__ import annotations

import csv
import io
import logging
import os
import re
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from navol.bench import metrics
from navol.bench.manifest import DIFFICULTIES
from navol.bench.records import ResultSet, check_same_benchmark
from navol.errors import InputError

__all__ = ["UNAVAILABLE_BASELINES", "write_report", "markdown_report", "summary_rows"]

logger = logging.getLogger(__name__)

#: Methods of the paper's table whose weights/code cannot run here; their rows stay empty.
UNAVAILABLE_BASELINES = ("DD-PPO", "iPlanner", "ViPlanner", "NavDP (released weights)")
UNAVAILABLE_NOTE = (
    "DD-PPO, iPlanner, ViPlanner and NavDP's released weights are not available in this environment "
    "(no network, no downloads at run time), so their rows are left empty. Users who have them can fill "
    "the rows by evaluating them on this benchmark as NavOL Agents (NavDP checkpoints load through "
    "the policy part's NavDP checkpoint import) and passing the results to `navol bench report`.")


def _radius(result: ResultSet) -> float:
    """Success radius [m] the results were scored with (from their meta; default 1.0)."""
    return float(result.meta.get("success_radius", metrics.DEFAULT_SUCCESS_RADIUS))


def _radius_text(results: Sequence[ResultSet]) -> str:
    radii = sorted({_radius(r) for r in results})
    return " / ".join(f"{r:g} m" for r in radii) + (" (differs between agents!)" if len(radii) > 1 else "")


def _stop_text(results: Sequence[ResultSet]) -> str:
    """The stop speed(s) the results were scored with, from their meta (the evaluator records the manifest's)."""
    speeds = sorted({float(r.meta["stop_speed"]) for r in results if "stop_speed" in r.meta})
    text = " / ".join(f"{v:g} m/s" for v in speeds) + (" (differs between agents!)" if len(speeds) > 1 else "")
    if len(speeds) < len(results):
        missing = [r.agent for r in results if "stop_speed" not in r.meta]
        text += ("; " if text else "") + (f"not recorded for {', '.join(missing)} (scored with the default "
                                          f"{metrics.DEFAULT_STOP_SPEED:g} m/s unless their benchmark says otherwise)")
    return text


def _pct(x: float) -> str:
    return f"{100.0 * x:.1f}"


def markdown_report(results: Sequence[ResultSet], summaries: Sequence[dict[str, dict[str, metrics.Estimate]]],
                    benchmark: str, seed: int) -> str:
    """The Markdown text of ``report.md`` (see the module docstring)."""
    scenes = sorted({s for r in results for s in r.scenes})
    head = ["Method"] + [f"{s} {m}" for s in scenes for m in ("SR", "SPL")] + ["mSR", "mSPL"]
    lines = [f"# Benchmark `{benchmark}`", "",
             "SR = success rate, SPL = success weighted by (geodesic) path length "
             "(Anderson et al. 2018), both in %. mSR / mSPL = mean over scenes. "
             f"Success: stopped (slower than {_stop_text(results)}) within {_radius_text(results)} of the goal; "
             "stuck = failure.", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r, summ in zip(results, summaries):
        cells = [r.agent] + [_pct(summ[s][m].mean) if s in summ else "–" for s in scenes
                             for m in ("success", "spl")]
        cells += [f"**{_pct(summ[metrics.OVERALL]['success'].mean)}**",
                  f"**{_pct(summ[metrics.OVERALL]['spl'].mean)}**"]
        lines.append("| " + " | ".join(cells) + " |")
    for name in UNAVAILABLE_BASELINES:
        lines.append("| " + " | ".join([f"{name} †"] + ["n/a"] * (len(head) - 1)) + " |")
    lines += ["", f"† {UNAVAILABLE_NOTE}", "", "## Overall, with 95 % confidence intervals", "",
              f"Percentile bootstrap over episodes, stratified by scene, 2000 resamples, seed {seed}. "
              "Euclidean SPL is what the NavDP/NavOL evaluation code computes (straight-line L); it is "
              "not the standard SPL and is shown only for comparison with their numbers.", "",
              "| Method | episodes | mSR [95% CI] | mSPL [95% CI] | Euclidean mSPL | arrive | stuck | timeout "
              "| other | collisions / episode |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r, summ in zip(results, summaries):
        o = summ[metrics.OVERALL]
        term = [t.termination for t in r.records]
        other = len(term) - sum(term.count(k) for k in ("arrive", "stuck", "timeout"))
        coll = float(np.mean([t.collisions for t in r.records]))
        lines.append(f"| {r.agent} | {len(r.records)} | {_pct(o['success'].mean)} [{_pct(o['success'].lo)}, "
                     f"{_pct(o['success'].hi)}] | {_pct(o['spl'].mean)} [{_pct(o['spl'].lo)}, {_pct(o['spl'].hi)}] "
                     f"| {_pct(o['spl_euclidean'].mean)} | {term.count('arrive')} | {term.count('stuck')} | "
                     f"{term.count('timeout')} | {other} | {coll:.2f} |")
    lines += ["", "Compare two agents with `navol bench compare A.csv B.csv` (paired, same episodes): "
              "unpaired numbers on a few hundred episodes swing by several points between checkpoints.", ""]
    return "\n".join(lines)


def summary_rows(results: Sequence[ResultSet], summaries: Sequence[dict[str, dict[str, metrics.Estimate]]]
                 ) -> list[dict[str, Any]]:
    """Rows of ``summary.csv``: agent, scene (``overall`` last), n, and mean/lo/hi of each metric (fractions)."""
    rows = []
    for r, summ in zip(results, summaries):
        for scene in sorted(k for k in summ if k != metrics.OVERALL) + [metrics.OVERALL]:
            row: dict[str, Any] = {"agent": r.agent, "scene": "overall" if scene == metrics.OVERALL else scene,
                                   "episodes": summ[scene]["success"].n}
            for m, e in summ[scene].items():
                row.update({f"{m}": e.mean, f"{m}_lo": e.lo, f"{m}_hi": e.hi})
            rows.append(row)
    return rows


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    path.write_text(buf.getvalue())


# --------------------------------------------------------------------- plots
def _figure(w: float, h: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def plot_rates(results: Sequence[ResultSet], summaries, path: Path) -> Path:
    """Bar chart of overall SR and SPL (%) per agent with 95 % CI error bars."""
    fig = _figure(1.6 + 1.1 * len(results), 3.6)
    ax = fig.add_subplot(1, 1, 1)
    x = np.arange(len(results))
    for k, (m, label) in enumerate((("success", "SR"), ("spl", "SPL"))):
        est = [s[metrics.OVERALL][m] for s in summaries]
        mean = np.array([100 * e.mean for e in est])
        err = np.array([[100 * (e.mean - e.lo) for e in est], [100 * (e.hi - e.mean) for e in est]])
        ax.bar(x + (k - 0.5) * 0.38, mean, 0.38, yerr=err, capsize=3, label=label)
    ax.set_xticks(x, [r.agent for r in results], rotation=20, ha="right")
    ax.set_ylabel("% (mean over scenes, 95 % CI)")
    ax.set_ylim(0, 105)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    return path


def plot_difficulty(results: Sequence[ResultSet], path: Path, seed: int = 0) -> Path:
    """Success rate (%) by difficulty bin per agent, with 95 % CIs (bins with no episodes are omitted)."""
    fig = _figure(5.0, 3.6)
    ax = fig.add_subplot(1, 1, 1)
    for r in results:
        xs, ys, lo, hi = [], [], [], []
        diff = np.array([t.difficulty for t in r.records])
        succ = r.column("success")
        for i, d in enumerate(DIFFICULTIES):
            sel = diff == d
            if sel.any():
                e = metrics.bootstrap_mean(succ[sel], seed=seed)
                xs.append(i)
                ys.append(100 * e.mean)
                lo.append(100 * (e.mean - e.lo))
                hi.append(100 * (e.hi - e.mean))
        ax.errorbar(xs, ys, yerr=[lo, hi], marker="o", capsize=3, label=r.agent)
    ax.set_xticks(range(len(DIFFICULTIES)), [f"{d}" for d in DIFFICULTIES])
    ax.set_xlabel("difficulty (keypoints of the shortest path)")
    ax.set_ylabel("success rate %")
    ax.set_ylim(-5, 105)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    return path


def _draw_scene(ax, scene) -> None:
    """Top-down silhouette of a scene's obstacles (non-floor faces) on ``ax``."""
    from matplotlib.collections import PolyCollection

    n = scene.face_normals()
    kinds = np.array([m.kind for m in scene.materials])[scene.face_material]
    lv = scene.levels[0]
    tri = scene.triangles()
    keep = (kinds != "floor") & (kinds != "ceiling") & (np.abs(n[:, 2]) < 0.9) & \
        (tri[:, :, 2].min(axis=1) < lv.floor_z + 2.0) & (scene.face_level == 0)
    ax.add_collection(PolyCollection(tri[keep][:, :, :2], facecolors="0.35", edgecolors="0.35", linewidths=0.3))


def plot_failures(result: ResultSet, path: Path, num: int = 6, seed: int = 0,
                  scene_lookup: Callable[[str], Any] | None = None) -> Path | None:
    """Top-down traces of up to ``num`` failed episodes (sampled with ``seed``); None if none fit.

    Needs records with trajectories (JSON results). scene_lookup: optional
    ``scene name -> Scene`` for drawing walls under the trace.
    """
    fails = [t for t in result.records if not t.success and t.trajectory]
    if not fails:
        return None
    pick = np.random.default_rng(seed).choice(len(fails), size=min(num, len(fails)), replace=False)
    chosen = sorted((fails[i] for i in pick), key=lambda t: t.key)
    cols = min(3, len(chosen))
    rows = -(-len(chosen) // cols)
    fig = _figure(3.3 * cols, 3.3 * rows)
    for i, t in enumerate(chosen):
        ax = fig.add_subplot(rows, cols, i + 1)
        if scene_lookup is not None:
            try:
                _draw_scene(ax, scene_lookup(t.scene))
            except Exception as e:  # a missing scene must not lose the report
                logger.warning("no background for scene %s: %s", t.scene, e)
        xy = np.asarray(t.trajectory)
        ax.plot(xy[:, 0], xy[:, 1], "-", color="tab:red", lw=1.2)
        ax.plot(t.start_x, t.start_y, "o", color="tab:blue", ms=5)
        ax.plot(t.goal_x, t.goal_y, "*", color="tab:green", ms=10)
        ax.add_patch(_circle((t.goal_x, t.goal_y), _radius(result)))
        pts = np.vstack([xy, [[t.start_x, t.start_y], [t.goal_x, t.goal_y]]])
        lo, hi = pts.min(0) - 1.5, pts.max(0) + 1.5
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_title(f"{t.scene}/{t.episode_id}: {t.termination}, d={t.final_distance:.1f} m", fontsize=8)
        ax.tick_params(labelsize=6)
    fig.suptitle(f"{result.agent}: failures (blue start, green goal, red path)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    return path


def _circle(center, radius):
    from matplotlib.patches import Circle

    return Circle(center, radius, fill=False, ls="--", color="tab:green", lw=0.8)


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "agent"


def write_report(results: Sequence[ResultSet], out_dir: str | os.PathLike, seed: int = 0,
                 num_failures: int = 6, scene_lookup: Callable[[str], Any] | None = None) -> dict[str, Path]:
    """Write ``report.md``, ``summary.csv`` and the plots for ``results`` into ``out_dir``.

    All result sets must come from the same benchmark; agent labels must be
    unique. Returns a mapping of artefact name -> path.
    """
    if not results:
        raise InputError("report: no results given")
    check_same_benchmark(results)
    agents = [r.agent for r in results]
    if len(set(agents)) != len(agents):
        raise InputError(f"report: agent labels must be unique, got {agents}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summaries = [r.summary(seed=seed) for r in results]
    paths = {"markdown": out / "report.md", "csv": out / "summary.csv"}
    paths["markdown"].write_text(markdown_report(results, summaries, results[0].benchmark, seed))
    _write_csv(paths["csv"], summary_rows(results, summaries))
    paths["rates"] = plot_rates(results, summaries, out / "rates.png")
    paths["difficulty"] = plot_difficulty(results, out / "difficulty.png", seed)
    for r in results:
        p = plot_failures(r, out / f"failures_{_slug(r.agent)}.png", num_failures, seed, scene_lookup)
        if p is not None:
            paths[f"failures:{r.agent}"] = p
    logger.info("report written to %s", out)
    return paths
