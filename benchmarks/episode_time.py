"""Seconds per training episode of the installed (or PYTHONPATH's) chac: the before/after check.

Uses only ``Trainer(config).train_episode()``, which every chac version has, so the same script
times an older checkout: ``git worktree add /tmp/before <commit>`` then
``PYTHONPATH=/tmp/before/src python benchmarks/episode_time.py``. CHAC (eta 0.5) on
``chac/AntFourRooms-v0`` with the paper's settings, updates from the first episode; 2 warm-up
episodes, then ``--episodes`` timed ones (every level updating: ``min_buffer`` 0). Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

import chac
from chac.config import TrainConfig
from chac.envs import preset_for
from chac.trainer import Trainer

ENV_ID = "chac/AntFourRooms-v0"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--eta", type=float, default=0.5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as runs_dir:
        values = {**preset_for(ENV_ID), "env": ENV_ID, "eta": args.eta}
        values.update(pretrain_episodes=0, min_buffer=0)
        trainer = Trainer(TrainConfig(**values, runs_dir=runs_dir, quiet=True))
        for _ in range(2):
            trainer.train_episode()
        steps = trainer.env_steps
        start = time.perf_counter()
        for _ in range(args.episodes):
            trainer.train_episode()
        elapsed = time.perf_counter() - start
    print(
        json.dumps(
            {
                "benchmark": "episode_time",
                "chac": chac.__file__,
                "env": ENV_ID,
                "eta": args.eta,
                "episode_s": round(elapsed / args.episodes, 3),
                "actions_per_episode": (trainer.env_steps - steps) / args.episodes,
            }
        ),
        flush=True,
    )


if __name__ == "__main__":
    main()
