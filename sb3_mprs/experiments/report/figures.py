"""Figures of the report (Matplotlib, Agg canvas, no pyplot state): curves, fusion weights, trajectories.

Every PNG is written atomically.  The trajectory panel (Fig. 14) loads no model: it replays each
run's recorded episode (:mod:`~sb3_mprs.experiments.trajectory`).
"""

from __future__ import annotations

import io
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_mprs.experiments import trajectory
from sb3_mprs.experiments.methods import display_name
from sb3_mprs.experiments.report.paper import PAPER
from sb3_mprs.experiments.report.stats import curve_stats, final_rows, group, seed_stats, trained
from sb3_mprs.experiments.runner import is_finished, run_dir
from sb3_mprs.experiments.spec import STD_WINDOW, ExperimentSpec
from sb3_mprs.experiments.storage import DamagedFileError, atomic_write
from sb3_mprs.shaping.potentials import FIELDS

FIGSIZE = (11.0, 3.6)
"""Size (inches) of a three-panel curve figure."""
DPI = 120
"""Resolution of the PNGs."""
PNG_COLOURS = 256
"""Colours of a report PNG's palette.  A figure holds a few dozen line and fill colours plus their
anti-aliasing; a 256-colour palette PNG of it is about a third of the size of Matplotlib's RGBA PNG,
and the tracked reports must stay under the repository's size limit (``tests/test_repository.py``)."""
X_AXES = ("agent-steps", "env-steps")
"""The x axes of :func:`plot_curves`: agent-steps (the budget's unit), or environment steps (agent-steps over
the run's number of UAVs: the unit in which fig12's scaled budgets are equal)."""


def new_figure(n_panels: int, figsize: tuple[float, float] = FIGSIZE) -> tuple[Any, list[Any]]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(1, n_panels, i + 1) for i in range(n_panels)]
    return fig, axes


def steps_axis(ax: Any) -> None:
    """Tick labels ``500k``, ``1M``... on the x axis, instead of Matplotlib's ``1e6`` offset text, which sits on
    the axis label of a constrained layout."""
    from matplotlib.ticker import EngFormatter

    ax.xaxis.set_major_formatter(EngFormatter(sep=""))


def save_png(fig: Any, path: str | os.PathLike) -> Path:
    """Write ``fig`` atomically to ``path`` as a :data:`PNG_COLOURS`-colour palette PNG (undithered, so flat
    areas stay flat)."""
    from PIL import Image

    def write(tmp: str) -> None:
        rgba = io.BytesIO()
        fig.savefig(rgba, format="png", dpi=DPI)
        rgba.seek(0)
        with Image.open(rgba) as image:
            palette = image.convert("RGB").quantize(
                colors=PNG_COLOURS, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE
            )
        palette.save(tmp, format="PNG", optimize=True)

    return atomic_write(path, write)


def _plot_group(
    ax: Any,
    rows: Sequence[Mapping[str, Any]],
    metric: str,
    label: str,
    color: Any,
    x_range: tuple[float, float],
    scale: float = 1.0,
) -> None:
    ts, mean, low, high = curve_stats(rows, metric)
    if ts.size == 0:
        return
    if not trained(rows[0]):  # a fixed policy: a flat line over the training range
        finals = final_rows(rows)
        values = [r[metric] for r in finals]
        m, lo, hi, n = seed_stats(values)
        if np.ptp(values) == 0.0 and finals[0].get(f"{metric}_ci_low") is not None:
            lo, hi = finals[0][f"{metric}_ci_low"], finals[0][f"{metric}_ci_high"]
        ax.hlines(m * scale, *x_range, colors=[color], linestyles="--", label=label)
        ax.fill_between(x_range, lo * scale, hi * scale, color=color, alpha=0.12, linewidth=0)
    elif ts.size == 1:  # a group evaluated at a single point
        ax.errorbar(
            ts,
            mean * scale,
            yerr=[(mean - low) * scale, (high - mean) * scale],
            fmt="o",
            color=color,
            capsize=3,
            label=label,
        )
    else:
        ax.plot(ts, mean * scale, color=color, label=label)
        ax.fill_between(ts, low * scale, high * scale, color=color, alpha=0.2, linewidth=0)


def on_x_axis(rows: Sequence[Mapping[str, Any]], x_axis: str = "agent-steps") -> list[dict[str, Any]]:
    """The rows with ``timesteps`` in the unit of ``x_axis`` (:data:`X_AXES`).

    >>> on_x_axis([{"timesteps": 600, "n_uavs": 6}], "env-steps")[0]["timesteps"]
    100.0

    :param rows: result rows (``"env-steps"`` needs their ``n_uavs`` column)
    :param x_axis: ``"agent-steps"`` (the rows as they are) or ``"env-steps"`` (``timesteps / n_uavs``)
    :return: new rows; the given ones are not changed
    """
    if x_axis not in X_AXES:
        raise ValueError(f"x_axis must be one of {X_AXES}, got {x_axis!r}")
    if x_axis == "agent-steps":
        return [dict(r) for r in rows]
    missing = [r.get("run_id", "?") for r in rows if not r.get("n_uavs")]
    if missing:
        raise ValueError(f"x_axis='env-steps' needs each row's n_uavs (>= 1); rows of {sorted(set(missing))} lack it")
    return [{**r, "timesteps": r["timesteps"] / r["n_uavs"]} for r in rows]


def plot_curves(
    rows: Sequence[Mapping[str, Any]],
    path: str | os.PathLike,
    group_by: str = "method",
    title: str = "",
    table: str = "",
    window: int = STD_WINDOW,
    x_axis: str = "agent-steps",
) -> Path:
    """Return, detection-rate and rolling-return-std curves (mean and 95% CI over seeds), one line per group.

    :param rows: rows of the runs to draw
    :param path: the PNG to write
    :param group_by: ``"method"`` (Figs. 9, 13, 15) or ``"scenario"`` (Fig. 12)
    :param title: figure title
    :param table: display-name context (``"table5"`` names ``none`` "Baseline")
    :param window: the rolling window of ``return_std`` (for the axis label)
    :param x_axis: ``"agent-steps"`` or ``"env-steps"`` (:func:`on_x_axis`; Fig. 12, whose scales train for
        the same environment steps)
    :return: the path written
    """
    from matplotlib import colormaps

    rows = on_x_axis(rows, x_axis)
    groups = group(rows, lambda r: r[group_by])
    learned = [r["timesteps"] for r in rows if trained(r)]
    x_range = (0.0, float(max(learned) if learned else max((r["timesteps"] for r in rows), default=1) or 1))
    fig, axes = new_figure(3)
    colors = colormaps["tab10"]
    panels = (
        ("global_return", "global return", 1.0),
        ("detection_rate", "detection rate (%)", 100.0),
        ("return_std", f"return std (rolling, last {window} evals)", 1.0),
    )
    for i, name in enumerate(groups):
        label = display_name(name, table) if group_by == "method" else name
        for ax, (metric, _, scale) in zip(axes, panels, strict=True):
            if metric == "return_std" and not trained(groups[name][0]):  # no curve, no rolling std
                continue
            _plot_group(ax, groups[name], metric, label, colors(i % 10), x_range, scale)
    for ax, (_, ylabel, _) in zip(axes, panels, strict=True):
        steps_axis(ax)
        ax.set_xlabel("agent-steps" if x_axis == "agent-steps" else "environment steps (agent-steps / UAVs)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    return save_png(fig, path)


def plot_fusion_weights(
    rows: Sequence[Mapping[str, Any]], path: str | os.PathLike, warmup_steps: float | None = None, title: str = ""
) -> Path:
    """Fig. 10: the three fusion weights over training (mean and 95% CI over seeds).

    :param rows: rows of the MPRS-MAPPO runs
    :param path: the PNG to write
    :param warmup_steps: agent-steps at the end of the warm-up (a vertical line), if known
    :param title: figure title
    :return: the path written
    """
    from matplotlib import colormaps

    fig, (ax,) = new_figure(1, (6.0, 3.8))
    colors = colormaps["tab10"]
    for i, f in enumerate(FIELDS):
        ts, mean, low, high = curve_stats(rows, f"weight_{f}")
        if ts.size == 0:
            continue
        ax.plot(ts, 100 * mean, color=colors(i), label=f"$\\phi_{{{f}}}$")
        ax.fill_between(ts, 100 * low, 100 * high, color=colors(i), alpha=0.2, linewidth=0)
        ax.axhline(PAPER["fig10"]["final"][f], color=colors(i), linestyle=":", linewidth=1)
    if warmup_steps:
        ax.axvline(warmup_steps, color="grey", linestyle="--", linewidth=1, label="end of warm-up")
    steps_axis(ax)
    ax.set_xlabel("agent-steps")
    ax.set_ylabel("fusion weight (%)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, title="dotted: paper's final", title_fontsize=7)
    if title:
        ax.set_title(title)
    return save_png(fig, path)


def plot_trajectories(
    spec: ExperimentSpec, out_dir: str | os.PathLike, path: str | os.PathLike, seed: int | None = None
) -> tuple[Path | None, list[str]]:
    """Fig. 14: one evaluation episode per method, side by side, replayed from each run's ``trajectory.json``.

    No model is loaded: the recorded joint actions are flown again in the recorded world
    (:func:`~sb3_mprs.experiments.trajectory.replay`); a run whose replay does not end with the
    recorded metrics (the world changed since) is left out with a note, as is a run without the file.

    :param spec: the experiment (its first scenario)
    :param out_dir: the experiment folder holding the runs
    :param path: the PNG to write
    :param seed: training seed of the runs drawn (default: the spec's first)
    :return: the path written (``None`` if nothing could be drawn) and notes on the methods left out
    """
    from PIL import Image

    from sb3_mprs.envs.render import save_trajectory_png
    from sb3_mprs.envs.uav_search import UAVSearchEnv

    seed = spec.seeds[0] if seed is None else seed
    runs = {
        r.method: r for r in spec.runs() if r.seed == seed and r.scenario == spec.scenarios[0] and r.cooperative is None
    }
    panels: list[tuple[str, np.ndarray, dict]] = []
    notes: list[str] = []
    tmp_dir = Path(path).parent
    tmp_dir.mkdir(parents=True, exist_ok=True)
    for method, run in runs.items():
        file = run_dir(out_dir, run) / trajectory.TRAJECTORY
        if not is_finished(out_dir, run):
            notes.append(f"{display_name(method)}: run not finished")
            continue
        if not file.is_file():
            notes.append(f"{display_name(method)}: its run has no {trajectory.TRAJECTORY} (rerun it to record one)")
            continue
        png = tmp_dir / f".{Path(path).stem}_{method}.png"
        env = None
        try:
            recorded = trajectory.read(file)
            env = UAVSearchEnv(trajectory.config_of(recorded))
            metrics = trajectory.replay(recorded, env)
            save_trajectory_png(env, png)
            with Image.open(png) as image:
                panels.append((method, np.asarray(image.convert("RGB")), metrics))
        except trajectory.ReplayMismatch as err:
            notes.append(f"{display_name(method)}: its recorded episode no longer replays ({err}); not drawn")
        except (ValueError, TypeError, KeyError, IndexError) as err:  # parses, but no trajectory (edited?)
            notes.append(
                f"{display_name(method)}: its recorded episode cannot be flown again; not drawn ({file}: "
                f"{_problem(file, err)}; rerun the run to record it again)"
            )
        finally:
            png.unlink(missing_ok=True)
            if env is not None:
                env.close()
    if not panels:
        return None, notes
    fig, axes = new_figure(len(panels), (4.2 * len(panels), 4.4))
    for ax, (method, pixels, metrics) in zip(axes, panels, strict=True):
        ax.imshow(pixels)
        ax.set_axis_off()
        ax.set_title(
            f"{display_name(method)}: {metrics['n_found']} found in {metrics['episode_length']} steps", fontsize=9
        )
    return save_png(fig, path), notes


def _problem(file: Path, err: Exception) -> str:
    """What is wrong with a trajectory file, from the error reading or flying it: the message without the file's
    name (said before it), or the exception's type for a bare ``KeyError``."""
    if isinstance(err, DamagedFileError):
        return err.problem
    text = str(err)
    for name in (str(file), str(file.resolve())):
        if text.startswith(name):
            text = text[len(name) :].lstrip(": ")
    return text if not isinstance(err, KeyError) else f"no {text} (KeyError)"
