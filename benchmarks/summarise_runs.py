"""Final evaluation of every finished run in an ``--out-dir``, grouped by method and overrides, as a markdown table.

For probes that are not one of the paper's experiments (e.g. MAPPO with each ``critic_state``, MPRS-MAPPO
with each shaping ``scale``): each group is the runs that share method, scenario, budget and overrides and
differ only in their seed; a cell is the mean over seeds of each run's final evaluation with a 95%
percentile bootstrap CI over the seeds (:func:`sb3_mprs.evaluation.bootstrap_ci`), and ``p`` is the
two-sided Welch t-test of the group's per-seed detection rates against the reference group
(``--reference``, default MAPPO without overrides), ``scipy.stats.ttest_ind(equal_var=False)``.  When rliable is
installed (extra ``stats``), the trained rows also show rliable's interquartile mean over seeds of the detection rate
and the return, with a 95% stratified bootstrap CI (:func:`sb3_mprs.experiments.report.stats.iqm_stats`, seed 0).  A
run's final evaluation is its row with the largest ``timesteps`` (the later one on a tie: the final evaluation on more
episodes).

Below the table, the same-world pairs (:func:`world_pairs`): in each world (scenario, budget and ``env_overrides``)
that holds the reference method and another trained method, both without other overrides, the other against the
reference: the differences of the means, Welch's p on detection and on return, and (with rliable) the probability
that a seed of the method beats one of the reference
(:func:`sb3_mprs.experiments.report.stats.improvement_probability`).
A probe in another world (``--env local_obs=paper``) is so compared with the reference *in that world*, which the
table's p column (against the reference without overrides) does not do.

    python benchmarks/summarise_runs.py results/calibrated [more out-dirs...] [--reference none] [--out table.md]

Several out-dirs are read as one: a run found in more than one (the same run id) counts once.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from sb3_mprs.evaluation import bootstrap_ci
from sb3_mprs.experiments import methods
from sb3_mprs.experiments.report.stats import improvement_probability, iqm_stats, rliable_unavailable


def finished_runs(out_dir: Path) -> list[dict[str, Any]]:
    """One record per finished run (a folder with ``done.json``): its spec and its final evaluation row."""
    records = []
    for done in sorted((out_dir / "runs").glob("*/done.json")):
        folder = done.parent
        spec = json.loads((folder / "spec.json").read_text())
        with open(folder / "results.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        if not rows:
            continue
        final = rows[max(range(len(rows)), key=lambda i: (int(rows[i]["timesteps"]), i))]  # later row on a tie
        records.append({"spec": spec, "final": final})
    return records


OTHER_OVERRIDES = (
    "algo_overrides",
    "shaping_overrides",
    "benchmarl_overrides",
    "benchmarl_algorithm_overrides",
    "benchmarl_model_overrides",
)
"""Spec fields that change how a method trains, not the world it is measured in (``env_overrides``)."""


def world_key(spec: dict[str, Any]) -> tuple[str, ...] | None:
    """``(scenario, budget, env overrides)`` of a run without other overrides (:data:`OTHER_OVERRIDES`, a reward scale).

    :param spec: a run's ``spec.json``
    :return: the run's world, or ``None`` for a run that also changes how its method trains
    """
    if any(spec.get(field) for field in OTHER_OVERRIDES) or spec.get("benchmarl_reward_scale", 1.0) != 1.0:
        return None
    env = " ".join(f"{k}={v}" for k, v in sorted((spec.get("env_overrides") or {}).items())) or "-"
    return (spec["scenario"], str(spec["budget"]), env)


def group_key(spec: dict[str, Any]) -> tuple[str, ...]:
    overrides = []
    for field in ("env_overrides", "algo_overrides", "shaping_overrides", "benchmarl_overrides"):
        for key, value in sorted((spec.get(field) or {}).items()):
            overrides.append(f"{key}={value}")
    # a run's algorithm config fields (flat, for its own BenchMARL method) and MLP fields, named as on the CLI
    for key, value in sorted((spec.get("benchmarl_algorithm_overrides") or {}).items()):
        overrides.append(f"{spec['method']}.{key}={value}")
    for key, value in sorted((spec.get("benchmarl_model_overrides") or {}).items()):
        overrides.append(f"model.{key}={value}")
    scale = spec.get("benchmarl_reward_scale", 1.0)  # absent from the spec.json of a run at the default
    if scale != 1.0:
        overrides.append(f"reward_scale={scale}")
    return (spec["method"], spec["scenario"], str(spec["budget"]), " ".join(overrides) or "-")


def _cell(values: np.ndarray, scale: float, digits: int) -> str:
    if values.size == 1 or np.ptp(values) == 0.0:
        return f"{values.mean() * scale:.{digits}f}"
    low, high = bootstrap_ci(values)
    return f"{values.mean() * scale:.{digits}f} [{low * scale:.{digits}f}, {high * scale:.{digits}f}]"


def _iqm_cell(values: np.ndarray, scale: float, digits: int) -> str:
    iqm, low, high, n = iqm_stats(values)
    if n == 1:
        return f"{iqm * scale:.{digits}f}"
    return f"{iqm * scale:.{digits}f} [{low * scale:.{digits}f}, {high * scale:.{digits}f}]"


def _trained(method: str) -> bool:
    return method in methods.REGISTRY and methods.get(method).kind.trained


def table(records: list[dict[str, Any]], reference: str, iqm: bool | None = None) -> str:
    """The markdown table; ``iqm``: add rliable's IQM columns (default: when rliable can be imported)."""
    iqm = rliable_unavailable() is None if iqm is None else iqm
    groups: dict[tuple[str, ...], list[dict[str, Any]]] = {}
    for record in records:
        groups.setdefault(group_key(record["spec"]), []).append(record)
    ref = next((v for k, v in groups.items() if k[0] == reference and k[3] == "-"), None)
    ref_det = None if ref is None else np.array([float(r["final"]["detection_rate"]) for r in ref])
    columns = ["method", "scenario", "budget", "overrides", "seeds", "detection rate %"]
    columns += ["IQM detection rate %"] if iqm else []
    columns += ["global return"] + (["IQM global return"] if iqm else [])
    columns += ["return std", f"p vs {reference} (detection)"]
    lines = ["| " + " | ".join(columns) + " |", "|" + "|".join("---" for _ in columns) + "|"]
    for key in sorted(groups):
        runs = groups[key]
        det = np.array([float(r["final"]["detection_rate"]) for r in runs])
        ret = np.array([float(r["final"]["global_return"]) for r in runs])
        std = np.array([float(r["final"]["return_std"]) for r in runs if r["final"].get("return_std")])
        p = "—"
        if ref_det is not None and runs is not ref and det.size > 1 and ref_det.size > 1 and np.ptp(det) > 0:
            p = f"{stats.ttest_ind(det, ref_det, equal_var=False).pvalue:.2f}"
        seeds = ",".join(str(r["spec"]["seed"]) for r in sorted(runs, key=lambda r: r["spec"]["seed"]))
        cells = [key[0], key[1], f"{int(key[2]):,}", key[3], seeds, _cell(det, 100, 1)]
        if iqm:
            cells.append(_iqm_cell(det, 100, 1) if _trained(key[0]) else "—")
        cells.append(_cell(ret, 1, 1))
        if iqm:
            cells.append(_iqm_cell(ret, 1, 1) if _trained(key[0]) else "—")
        cells += [_cell(std, 1, 1) if std.size else "—", p]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def world_pairs(records: list[dict[str, Any]], reference: str, iqm: bool | None = None) -> str:
    """The same-world pairs as a markdown table (see the module docstring); ``""`` when there are none.

    ``iqm``: add rliable's probability of improvement (default: when rliable can be imported).
    """
    iqm = rliable_unavailable() is None if iqm is None else iqm
    worlds: dict[tuple[str, ...], dict[str, list[dict[str, Any]]]] = {}
    for record in records:
        world = world_key(record["spec"])
        method = record["spec"]["method"]
        if world is not None and _trained(method):
            worlds.setdefault(world, {}).setdefault(method, []).append(record)
    columns = ["scenario", "budget", "world (env overrides)", "method", "seeds", f"seeds of {reference}"]
    columns += ["Δ detection (pp)", "p (detection)", "Δ global return", "p (return)"]
    columns += [f"P(method > {reference}) detection", f"P(method > {reference}) return"] if iqm else []
    lines = []
    for world in sorted(worlds):
        ref = worlds[world].get(reference)
        if not ref:
            continue
        ref_det = np.array([float(r["final"]["detection_rate"]) for r in ref])
        ref_ret = np.array([float(r["final"]["global_return"]) for r in ref])
        for method in sorted(m for m in worlds[world] if m != reference):
            runs = worlds[world][method]
            det = np.array([float(r["final"]["detection_rate"]) for r in runs])
            ret = np.array([float(r["final"]["global_return"]) for r in runs])
            cells = [world[0], f"{int(world[1]):,}", world[2], method, str(det.size), str(ref_det.size)]
            cells += [f"{(det.mean() - ref_det.mean()) * 100:+.1f}", _welch(det, ref_det)]
            cells += [f"{ret.mean() - ref_ret.mean():+.1f}", _welch(ret, ref_ret)]
            if iqm:
                for x, y in ((det, ref_det), (ret, ref_ret)):
                    prob, low, high = improvement_probability(x, y)
                    cells.append(f"{prob:.2f} [{low:.2f}, {high:.2f}]")
            lines.append("| " + " | ".join(cells) + " |")
    if not lines:
        return ""
    return "\n".join(["| " + " | ".join(columns) + " |", "|" + "|".join("---" for _ in columns) + "|", *lines])


def _welch(x: np.ndarray, y: np.ndarray) -> str:
    if x.size < 2 or y.size < 2 or (np.ptp(x) == 0.0 and np.ptp(y) == 0.0):
        return "—"
    return f"{stats.ttest_ind(x, y, equal_var=False).pvalue:.2f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out_dirs", type=Path, nargs="+", help="--out-dirs of sb3-mprs reproduce/train")
    parser.add_argument("--reference", default="none", help="method whose runs without overrides are the reference")
    parser.add_argument("--out", type=Path, default=None, help="also write the table to this markdown file")
    args = parser.parse_args(argv)
    for out_dir in args.out_dirs:
        if not (out_dir / "runs").is_dir():
            parser.error(f"{out_dir} has no runs/ folder")
    runs: dict[str, dict[str, Any]] = {}
    for out_dir in args.out_dirs:  # one record per run id, whichever folder holds it
        for record in finished_runs(out_dir):
            runs.setdefault(record["final"]["run_id"], record)
    records = list(runs.values())
    missing = rliable_unavailable()
    text = table(records, args.reference, iqm=missing is None)
    iqm_note = (
        "IQM: rliable's interquartile mean over seeds (trained rows) [95% stratified bootstrap CI, seed 0]."
        if missing is None
        else f"IQM: {missing}: no IQM columns."
    )
    pairs = world_pairs(records, args.reference, iqm=missing is None)
    if pairs:
        pairs_note = (
            f"Same-world pairs: each trained method against `{args.reference}` in the same world (scenario, budget, "
            f"env overrides; runs without other overrides): differences of the means over seeds, two-sided Welch "
            f"t-tests of the per-seed final values"
            + (
                ", and rliable's probability that a seed of the method beats one of the reference [95% bootstrap CI, "
                "seed 0]."
                if missing is None
                else "."
            )
        )
        text = f"{text}\n\n{pairs_note}\n\n{pairs}"
    print(text)
    print(iqm_note)
    if args.out is not None:
        from sb3_mprs._files import atomic_write

        command = "python benchmarks/summarise_runs.py " + " ".join(argv if argv is not None else sys.argv[1:])
        page = (
            f"# Probes in {', '.join(str(d) for d in args.out_dirs)}: final evaluation by method and overrides\n\n"
            f"Generated by `{command}`. Each row is the runs that differ only in their seed; a cell is the mean "
            f"over seeds of each run's final evaluation [95% bootstrap CI over seeds]; p: two-sided Welch t-test "
            f"of the per-seed detection rates against `{args.reference}` without overrides. Heuristic rows are "
            f"the same for every seed (one value). {iqm_note}\n\n{text}\n"
        )
        atomic_write(args.out, lambda tmp: Path(tmp).write_text(page))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
