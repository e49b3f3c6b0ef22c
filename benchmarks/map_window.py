"""The map encoder's egocentric window, built by one scatter against the gather it replaced, in one run.

``MapEncoderExtractor._window`` places each sample's ``G x G`` maps (and a channel of ones) in a zero
``(2G-1) x (2G-1)`` canvas centred on the UAV's cell. Until 2026-12-22 it padded the maps by ``G - 1`` zeros on
each side and gathered every window cell with an advanced index (:func:`gathered_window`, kept here as the
reference). For the map encoder on 4v6 (the paper observation and ours), with one torch thread, this prints:

- the window alone, both ways, at 32 samples (one acting step of 8 copies x 4 UAVs) and at SB3's minibatch of
  512, and whether the two are equal (``torch.equal``);
- one PPO minibatch (``evaluate_actions`` and the backward pass of its outputs) with each window;
- the ratio old / new of each (the median of ``--repeats`` interleaved timings of ``--seconds`` each).

    python benchmarks/map_window.py [--repeats 5] [--seconds 1.0]

Compare only the ratios of one run: the machine is shared and its speed varies between days.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from functools import partial

import torch
from torch import nn

from sb3_mprs import MPRSPPO, make_vec_env
from sb3_mprs.torch_layers import MapEncoderExtractor


def gathered_window(extractor: MapEncoderExtractor, maps: torch.Tensor, flat: torch.Tensor) -> torch.Tensor:
    """The window as it was built before: a padded copy of the maps, then one advanced-index gather per cell."""
    assert extractor.position is not None
    g = extractor.grid_size
    padded = nn.functional.pad(torch.cat([maps, torch.ones_like(maps[:, :1])], dim=1), (g - 1,) * 4)
    cell = torch.round(flat[:, list(extractor.position)] * (g - 1)).long().clamp(0, g - 1)
    offsets = torch.arange(2 * g - 1)
    rows = (cell[:, 0:1] + offsets)[:, :, None]
    cols = (cell[:, 1:2] + offsets)[:, None, :]
    batch = torch.arange(flat.size(0))[:, None, None]
    return padded.permute(0, 2, 3, 1)[batch, rows, cols].permute(0, 3, 1, 2)


def timed(fn: Callable[[], object], seconds: float) -> float:
    """Milliseconds per call of ``fn``, over calls for at least ``seconds``."""
    fn()
    start, calls = time.perf_counter(), 0
    while time.perf_counter() - start < seconds:
        fn()
        calls += 1
    return (time.perf_counter() - start) / calls * 1e3


def compare(local_obs: str, repeats: int, seconds: float) -> None:
    """Print the rows of one observation (``local_obs``)."""
    env = make_vec_env("4v6", n_envs=8, seed=0, local_obs=local_obs)
    model = MPRSPPO("MlpPolicy", env, shaping="none", seed=0, features_extractor="map", n_steps=64)
    model.learn(64 * env.num_envs)  # one rollout in the buffer, the normalisers fed
    policy, extractor = model.policy, model.policy.pi_features_extractor
    assert isinstance(extractor, MapEncoderExtractor)
    data = next(model.rollout_buffer.get(512))
    flat = extractor.flatten(data.observations[extractor.key])
    scatter = extractor._window

    def minibatch() -> torch.Tensor:
        values, log_prob, _ = policy.evaluate_actions(data.observations, data.actions.long().flatten())
        (values.sum() + log_prob.sum()).backward()
        return torch.cat([values.flatten(), log_prob.flatten()]).detach()

    def gather_window(maps: torch.Tensor, flat: torch.Tensor) -> torch.Tensor:
        return gathered_window(extractor, maps, flat)

    def with_gather() -> torch.Tensor:
        extractor._window = gather_window  # type: ignore[method-assign]
        try:
            return minibatch()
        finally:
            del extractor._window

    cases: list[tuple[str, Callable[[], object], Callable[[], object], bool]] = []
    for n in (32, 512):
        maps, _ = extractor._split(flat[:n])
        part = flat[:n]
        equal = torch.equal(gathered_window(extractor, maps, part), scatter(maps, part))
        cases.append(
            (
                f"window, {n} samples",
                partial(gathered_window, extractor, maps, part),
                partial(scatter, maps, part),
                equal,
            )
        )
    cases.append(("PPO minibatch fwd + bwd, 512", with_gather, minibatch, torch.equal(with_gather(), minibatch())))
    for what, old, new, equal in cases:
        olds, news = [], []
        for _ in range(repeats):
            olds.append(timed(old, seconds))
            news.append(timed(new, seconds))
        o, s = statistics.median(olds), statistics.median(news)
        print(f"{local_obs:<12} {what:<28} {o:>10.2f} {s:>11.2f} {o / s:>6.2f}  {equal}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=1.0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"{'observation':<12} {'what':<28} {'gather ms':>10} {'scatter ms':>11} {'ratio':>6}  equal")
    for local_obs in ("paper", "rich"):
        compare(local_obs, args.repeats, args.seconds)


if __name__ == "__main__":
    main()
