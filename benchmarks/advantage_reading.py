"""Which advantages should the fusion weights correlate with?  The paper's shaped ones, or the base reward's?

Trains MPRSPPO on a scenario twice with the same seed, once per ``ShapingConfig.advantage``
reading (``"shaped"``, ``"base"``), and prints every ``--every``-th rollout's logged
``shaping/rho_*`` (Pearson correlation of each field with the advantages), ``shaping/weight_*`` and
the number of updates that moved the weights.

    python benchmarks/advantage_reading.py --scenario 2v3 --rollouts 60 --warmup 10
"""

from __future__ import annotations

import argparse
import csv
import tempfile
from pathlib import Path

import torch
from stable_baselines3.common.logger import configure

from sb3_mprs import MPRSPPO, ShapingConfig, make_vec_env
from sb3_mprs.shaping.potentials import FIELDS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="2v3")
    parser.add_argument("--rollouts", type=int, default=60)
    parser.add_argument("--warmup", type=int, default=10)
    parser.add_argument("--every", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    for reading in ("shaped", "base"):
        env = make_vec_env(args.scenario, n_envs=8, seed=args.seed)
        shaping = ShapingConfig(warmup_rollouts=args.warmup, advantage=reading)
        model = MPRSPPO("MlpPolicy", env, shaping=shaping, seed=args.seed)
        with tempfile.TemporaryDirectory() as tmp:
            model.set_logger(configure(tmp, ["csv"]))
            model.learn(args.rollouts * model.n_steps * model.n_envs)
            rows = list(csv.DictReader(open(Path(tmp) / "progress.csv")))
        print(f"advantage={reading!r}: rollout, updates, rho {FIELDS}, weights {FIELDS}")
        for row in rows[args.warmup - 1 :: args.every]:
            rho = [f"{float(row[f'shaping/rho_{f}']):+.3f}" for f in FIELDS]
            w = [f"{float(row[f'shaping/weight_{f}']):.3f}" for f in FIELDS]
            print(f"  {row['time/iterations']:>4} {row['shaping/updates']:>4}  rho {' '.join(rho)}  w {' '.join(w)}")


if __name__ == "__main__":
    main()
