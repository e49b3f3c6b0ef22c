"""The Ray backend: each run a Ray task, retried by Ray when its worker dies (see :mod:`~sb3_mprs.experiments.runner`).

Ray is the optional extra ``ray`` (:data:`RAY_HINT`), imported only when this backend is asked for.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from sb3_mprs.experiments.runner.run import worker
from sb3_mprs.experiments.spec import RunSpec

RAY_HINT = "pip install sb3_mprs[ray]"
"""How to install the Ray backend (printed by its ``ImportError``)."""
RAY_MAX_RETRIES = 3
"""Times Ray reruns a run whose worker died (a system failure, not an exception of the run)."""


def import_ray() -> Any:
    """The ``ray`` module; an ``ImportError`` that says how to install it (:data:`RAY_HINT`) if it is missing."""
    try:
        import ray
    except ImportError as err:
        raise ImportError(f"the Ray backend needs the optional extra: {RAY_HINT} ({err})") from err
    return ray


def run_ray(
    runs: Sequence[RunSpec],
    out_dir: Path,
    workers: int,
    address: str | None,
    tensorboard: bool,
    on_done: Callable[[str, float, str], None],
    failures: dict[str, str],
    checkpoint_every: int | None = None,
) -> None:
    """Run ``runs`` as Ray tasks; each finished one goes to ``on_done``, each exception to ``failures`` by run id.

    Uses the Ray already initialised in this process, else ``ray.init(address)`` (``None``: a local cluster of
    ``workers`` CPUs), shut down again at the end.
    """
    ray = import_ray()
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address is None:
            kwargs["num_cpus"] = max(1, workers)  # a local cluster of `workers` CPUs
        ray.init(address=address, **kwargs)
        started = True
    try:
        # a dead worker is retried (and resumes from the run's checkpoint); an exception of the run is not
        remote = ray.remote(num_cpus=1, max_retries=RAY_MAX_RETRIES, retry_exceptions=False)(worker)
        refs = {remote.remote(run.to_dict(), str(out_dir), tensorboard, checkpoint_every): run for run in runs}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                try:
                    on_done(*ray.get(ref))
                except Exception as err:  # noqa: BLE001
                    failures[refs[ref].run_id] = f"{type(err).__name__}: {err}"
    finally:
        if started:
            ray.shutdown()
