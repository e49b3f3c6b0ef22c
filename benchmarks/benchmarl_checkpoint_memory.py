"""Peak memory of a BenchMARL run with and without resumable checkpoints, each in a process of its own.

Trains MASAC on 4v6 (``critic_input="observations"``) for ``--agent-steps`` with a replay buffer of
``--memory-frames`` frames and prints each configuration's peak RSS (``ru_maxrss``) beside the buffer's size:
no checkpoints, one checkpoint with the buffer half full, and one with it three quarters full. A checkpoint that
copied the buffer (TorchRL's ``ReplayBuffer.state_dict()`` does) would add about the filled part of the buffer.

    python benchmarks/benchmarl_checkpoint_memory.py [--agent-steps 160000] [--memory-frames 40000]

Needs the ``benchmarl`` extra.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

_RUN = """
import json, resource, sys, tempfile, torch
torch.set_num_threads(1)
from sb3_mprs.baselines import benchmarl_bridge as bb
agent_steps, frames, every = (int(a) for a in sys.argv[1:4])
overrides = {"off_policy_collected_frames_per_batch": frames // 4, "off_policy_n_optimizer_steps": 2,
             "off_policy_memory_size": frames}
with tempfile.TemporaryDirectory() as folder:
    bb.train_benchmarl("masac", "4v6", agent_steps=agent_steps, seed=0, save_dir=folder, checkpoint_every=every,
                       critic_input="observations", experiment_overrides=overrides)
buffer = bb.benchmarl_replay_bytes("masac", "4v6", agent_steps, experiment_overrides=overrides,
                                   critic_input="observations")
print(json.dumps({"peak": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024, "buffer": buffer}))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agent-steps", type=int, default=160_000)
    parser.add_argument("--memory-frames", type=int, default=40_000)
    args = parser.parse_args()
    n_uavs = 4
    configs = {
        "no checkpoints": 0,
        "a checkpoint at half full": args.memory_frames // 2 * n_uavs,
        "a checkpoint at 3/4 full": args.memory_frames * 3 // 4 * n_uavs,
    }
    print(f"{'configuration':<28} {'peak RSS (MiB)':>15} {'buffer (MiB)':>13}")
    for name, every in configs.items():
        out = subprocess.run(
            [sys.executable, "-c", _RUN, str(args.agent_steps), str(args.memory_frames), str(every)],
            capture_output=True, text=True, check=True,
        )  # fmt: skip
        result = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"{name:<28} {result['peak'] / 2**20:>15.1f} {result['buffer'] / 2**20:>13.1f}")


if __name__ == "__main__":
    main()
