"""Reports of the experiments: markdown tables beside the paper's numbers, and Matplotlib (Agg) figures.

:func:`write_report` turns the rows of a finished experiment (:func:`~sb3_mprs.experiments.runner.grid.run_experiment`)
into ``<report_dir>/<name>.md`` and its figures ``<report_dir>/<name>_*.png`` (default ``docs/results/``),
each written atomically.  One module per job:

- :mod:`~sb3_mprs.experiments.report.paper`: the paper's numbers (:data:`PAPER`), as data;
- :mod:`~sb3_mprs.experiments.report.stats`: final points, bootstrap CIs over seeds, Welch's t-test, convergence
  speed, rliable's interquartile mean and probability of improvement (optional extra ``stats``);
- :mod:`~sb3_mprs.experiments.report.tables`: the markdown tables;
- :mod:`~sb3_mprs.experiments.report.figures`: the curves, the fusion weights, the replayed trajectories;
- :mod:`~sb3_mprs.experiments.report.header`: what every report says first (runs, budget, missing runs, cost);
- :mod:`~sb3_mprs.experiments.report.builders`: one builder per experiment (:data:`BUILDERS`).

The paper's numbers come from a different simulator and a much larger budget: compare orderings and
trends, not values.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from sb3_mprs.experiments.report.builders import BUILDERS, Context, Section, builder_for
from sb3_mprs.experiments.report.figures import plot_curves, plot_fusion_weights, plot_trajectories
from sb3_mprs.experiments.report.header import header_lines
from sb3_mprs.experiments.report.paper import PAPER
from sb3_mprs.experiments.report.stats import curve_stats, final_rows, seed_stats, welch_p
from sb3_mprs.experiments.report.tables import (
    ablation_table,
    cooperation_table,
    method_table,
    scale_table,
    weights_table,
)
from sb3_mprs.experiments.runner import read_experiment
from sb3_mprs.experiments.spec import ExperimentSpec
from sb3_mprs.experiments.storage import atomic_write_text

REPORT_DIR = Path("docs/results")
"""Default folder of the reports."""

__all__ = [
    "BUILDERS",
    "PAPER",
    "REPORT_DIR",
    "Context",
    "Section",
    "ablation_table",
    "builder_for",
    "cooperation_table",
    "curve_stats",
    "final_rows",
    "method_table",
    "plot_curves",
    "plot_fusion_weights",
    "plot_trajectories",
    "scale_table",
    "seed_stats",
    "weights_table",
    "welch_p",
    "write_report",
]


def write_report(
    spec: ExperimentSpec,
    out_dir: str | os.PathLike,
    report_dir: str | os.PathLike = REPORT_DIR,
    rows: Sequence[Mapping[str, Any]] | None = None,
    trajectories: bool = True,
    command: str | None = None,
) -> Path:
    """Write ``<report_dir>/<name>.md`` and its figures for a finished (or partly finished) experiment.

    The header (:func:`~sb3_mprs.experiments.report.header.header_lines`) comes first, then what the
    experiment's builder (:func:`~sb3_mprs.experiments.report.builders.builder_for`) makes of the rows.

    :param spec: the experiment
    :param out_dir: its output folder (the runs, for rows and recorded trajectories)
    :param report_dir: where the markdown and PNGs go (created)
    :param rows: the rows (default: read the finished runs from ``out_dir``)
    :param trajectories: draw the Fig. 14-style trajectory comparison (table3)
    :param command: the command line to quote in the report
    :return: the markdown file written
    """
    out_dir = Path(out_dir)
    report_dir = Path(report_dir)
    copies = [dict(r) for r in (read_experiment(spec, out_dir) if rows is None else rows)]
    lines = header_lines(spec, out_dir, command)
    if copies:
        section = builder_for(spec.name)(Context(spec, copies, out_dir, report_dir, trajectories))
    else:
        section = Section(["No finished runs yet."])
    lines += section.lines
    for caption, file in section.figures:
        lines += [f"![{caption}]({file})", "", f"*{caption}.*", ""]
    path = report_dir / f"{spec.name}.md"
    atomic_write_text(path, "\n".join(lines).rstrip() + "\n")
    return path
