"""One evaluation of a run's policy on its fixed episodes: the periodic rows and the final evaluation of every kind."""

from __future__ import annotations

from typing import Any

Rows = list[dict[str, Any]]
Run = Any  # a RunSpec (sb3_mprs.experiments.methods.Run), not imported: methods imports this module


def evaluate_once(spec: Run, policy: Any, timesteps: int, n_episodes: int | None = None) -> Rows:
    """One evaluation row of ``policy`` at ``timesteps`` agent-steps, on the episodes seeded ``eval_seed ..``.

    :param spec: the run
    :param policy: what to score (SB3's ``predict``)
    :param timesteps: the row's ``timesteps``
    :param n_episodes: episodes (default: the run's ``eval_episodes``)
    :return: the row, in a list
    """
    from sb3_mprs.evaluation import evaluate
    from sb3_mprs.experiments.metrics import evaluation_row

    episodes = spec.eval_episodes if n_episodes is None else n_episodes
    result = evaluate(policy, spec.search_config(), n_episodes=episodes, seed=spec.eval_seed)
    weights = policy.fusion_weights() if callable(getattr(policy, "fusion_weights", None)) else None
    updates = getattr(getattr(policy, "fusion_state", None), "updates", None)
    return [evaluation_row(spec.identity(), timesteps, result.summary, result.episodes, weights, updates)]


def final_evaluation(spec: Run, policy: Any, rows: Rows) -> Rows:
    """The final evaluation of a trained run: ``policy`` (the final model) on ``final_eval_episodes`` episodes.

    The row is at the ``timesteps`` of the last periodic row (the end of training), so it comes after
    it; ``[]`` when the spec sets no ``final_eval_episodes`` (the last periodic row is the final one).

    :param spec: the run (a trained method, not a cooperation run)
    :param policy: the trained policy
    :param rows: the periodic rows of the run
    :return: ``[row]`` or ``[]``
    """
    if spec.final_eval_episodes is None:
        return []
    if not spec.method_info.kind.trained or spec.cooperative is not None:
        raise ValueError(
            f"run {spec.run_id} is evaluated once (no periodic evaluations), on final_eval_episodes episodes: "
            f"it has no separate final evaluation"
        )
    if not rows:
        raise ValueError(f"run {spec.run_id} has no periodic evaluation row to follow")
    timesteps = max(int(row["timesteps"]) for row in rows)
    return evaluate_once(spec, policy, timesteps, spec.final_eval_episodes)
