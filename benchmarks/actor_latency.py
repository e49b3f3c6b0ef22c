"""Latency of one joint decision of a team on one CPU thread: the exported actor vs PyTorch and SB3's ``predict``.

One decision is the actions of every UAV of the scenario (4v6: a batch of 4 local observations
of 257 values, from a real reset), numpy in, numpy actions out.  Timed, each over ``--calls``
calls after a warm-up, on one thread (``torch.set_num_threads(1)``, onnxruntime with one intra-
and one inter-op thread):

- ``model.predict``: SB3's ``predict`` on the ``{"local", "state"}`` dict (what evaluation uses);
- ``PyTorch actor``: :class:`~sb3_mprs.deploy.LocalActor` (the actor alone, eager, ``inference_mode``);
- ``TorchScript``: the actor written by :func:`~sb3_mprs.deploy.export_actor`, read by
  :func:`~sb3_mprs.deploy.load_actor`;
- ``ONNX (onnxruntime)``: the same, in ONNX (skipped if onnx/onnxruntime are missing).

Prints the median and 90th percentile in microseconds and the ratio of each median to
``model.predict``'s and to the PyTorch actor's.  The weights do not matter for latency: by
default a fresh model is timed.

    python benchmarks/actor_latency.py [--scenario 4v6] [--calls 3000] [--model model.zip]
"""

from __future__ import annotations

import argparse
import importlib.util
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from sb3_mprs import MPRSPPO, make_vec_env, parallel_env
from sb3_mprs.deploy import LocalActor, export_actor, load_actor


def timings_us(fn: Callable[[], object], calls: int, warmup: int) -> np.ndarray:
    """Wall time of each of ``calls`` calls of ``fn`` (after ``warmup`` untimed ones), microseconds."""
    for _ in range(warmup):
        fn()
    out = np.empty(calls)
    for i in range(calls):
        start = time.perf_counter_ns()
        fn()
        out[i] = time.perf_counter_ns() - start
    return out / 1e3


def main(argv: list[str] | None = None) -> dict[str, tuple[float, float]]:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--scenario", default="4v6", help="scenario: its UAV count is the batch size")
    parser.add_argument("--calls", type=int, default=3000, help="timed calls per variant")
    parser.add_argument("--warmup", type=int, default=200, help="untimed calls first")
    parser.add_argument("--model", default=None, help="an MPRSPPO .zip (default: a fresh model)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    warnings.filterwarnings("ignore", category=DeprecationWarning)  # torch.jit.* in recent PyTorch
    warnings.filterwarnings("ignore", category=FutureWarning)
    if args.model is None:
        model = MPRSPPO("MlpPolicy", make_vec_env(args.scenario, n_envs=1, seed=0), shaping="none", device="cpu")
    else:
        model = MPRSPPO.load(args.model, device="cpu")
    env = parallel_env(args.scenario)
    obs, _ = env.reset(seed=0)
    batch = {key: np.stack([obs[a][key] for a in env.possible_agents]) for key in ("local", "state")}
    local = batch["local"]
    actor = LocalActor.from_model(model)
    variants: dict[str, Callable[[], object]] = {
        "model.predict": lambda: model.predict(batch, deterministic=True),
        "PyTorch actor": lambda: actor.predict(local),
    }
    with tempfile.TemporaryDirectory() as folder:
        ts = load_actor(export_actor(model, Path(folder) / "actor.pt", "torchscript"))
        variants["TorchScript"] = lambda: ts(local)
        if importlib.util.find_spec("onnxruntime") and importlib.util.find_spec("onnx"):
            ox = load_actor(export_actor(model, Path(folder) / "actor.onnx", "onnx"), num_threads=1)
            variants["ONNX (onnxruntime)"] = lambda: ox(local)
        else:
            print("(ONNX skipped: pip install 'sb3_mprs[deploy]')")
        reference = variants["model.predict"]()[0]
        for name, fn in variants.items():
            out = fn()
            actions = out[0] if isinstance(out, tuple) else out
            if not np.array_equal(actions, reference):
                raise RuntimeError(f"{name} chose {actions}, model.predict {reference}")
        results = {}
        for name, fn in variants.items():
            t = timings_us(fn, args.calls, args.warmup)
            results[name] = (float(np.median(t)), float(np.percentile(t, 90)))
    base, eager = results["model.predict"][0], results["PyTorch actor"][0]
    print(
        f"one joint decision, {args.scenario}: B={local.shape[0]} local observations of {local.shape[1]} values, "
        f"1 CPU thread, {args.calls} calls (torch {torch.__version__})"
    )
    print(f"{'variant':<22}{'median (us)':>13}{'p90 (us)':>11}{'vs predict':>12}{'vs PyTorch':>12}")
    for name, (median, p90) in results.items():
        print(f"{name:<22}{median:>13.1f}{p90:>11.1f}{median / base:>11.2f}x{median / eager:>11.2f}x")
    return results


if __name__ == "__main__":
    main()
