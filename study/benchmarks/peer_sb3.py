"""Target 2: chac against Stable-Baselines3 DDPG + HerReplayBuffer at matched work.

Both learn ``chac/AntFourRooms-v0`` (or ``--env``) with one flat goal-conditioned DDPG learner: episodes of H
primitive actions, actor and critic 3x64, batch 1024, 40 gradient steps after every episode,
Gaussian action noise 0.2 of the half-range, gamma 0.98, learning rate 1e-3, hindsight goals
("future", 2 per transition), the same replay capacity. chac runs as ``--levels 1 --time-scales H
--eta 1``; SB3 as ``DDPG("MultiInputPolicy", net_arch=[64, 64, 64], train_freq=(1, "episode"),
gradient_steps=40)`` on the env under a ``TimeLimit`` of H.

Each measurement runs in a fresh interpreter: 2 warm-up episodes, then ``--episodes`` timed ones.
SB3 is measured with one torch thread and with torch's default (all cores), and chac is compared
with the faster. chac is measured at its default (one thread: bitwise reproducible) and, for
reference, with ``--threads 2`` (which changes the low bits of its sums). Prints one JSON line:
``ratio`` = chac / SB3 per H (target: at most 0.5), and per H a row with the seconds per episode
of each and the physics floor per episode.

Needs the ``bench`` extra (``pip install -c constraints.txt -e ".[bench]"``).

Usage: ``python study/benchmarks/peer_sb3.py [--horizons 50,100,729] [--episodes 10]``
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

ENV_ID = "chac/AntFourRooms-v0"
BUFFER_EPISODES = 500


def chac_worker(env_id: str, horizon: int, episodes: int, seed: int, threads: int = 1) -> dict[str, float]:
    import tempfile

    from floors import updating_trainer

    with tempfile.TemporaryDirectory() as runs_dir:
        # Updates after every episode from the first, whatever H, as SB3 does.
        trainer = updating_trainer(
            env_id, 1.0, runs_dir, levels=1, time_scales=(horizon,), seed=seed, her_goals=2, threads=threads
        )
        for _ in range(2):
            trainer.train_episode()
        steps = trainer.env_steps
        start = time.perf_counter()
        for _ in range(episodes):
            trainer.train_episode()
        elapsed = time.perf_counter() - start
    return {"per_episode_s": elapsed / episodes, "steps_per_episode": (trainer.env_steps - steps) / episodes}


def sb3_worker(env_id: str, horizon: int, episodes: int, seed: int, threads: int) -> dict[str, float]:
    import gymnasium as gym
    import numpy as np
    import torch
    from stable_baselines3 import DDPG, HerReplayBuffer
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.noise import NormalActionNoise

    from chac.envs import make_env
    from chac.training.trainer import buffer_capacity

    if threads > 0:
        torch.set_num_threads(threads)
    env = gym.wrappers.TimeLimit(make_env(env_id), max_episode_steps=horizon)
    space = env.action_space
    half_range = (space.high - space.low) / 2

    model = DDPG(
        "MultiInputPolicy",
        env,
        learning_rate=1e-3,
        buffer_size=buffer_capacity(0, [horizon], BUFFER_EPISODES, 10_000_000),
        learning_starts=horizon,
        batch_size=1024,
        gamma=0.98,
        train_freq=(1, "episode"),
        gradient_steps=40,
        action_noise=NormalActionNoise(np.zeros(space.shape), 0.2 * half_range),
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 2, "goal_selection_strategy": "future"},
        policy_kwargs={"net_arch": [64, 64, 64]},
        seed=seed,
        device="cpu",
        verbose=0,
    )
    # A logger of its own: SB3's default one makes a directory in the temp folder at every learn().
    model.set_logger(Logger(folder=None, output_formats=[]))
    model.learn(2 * horizon)
    steps, first = model.num_timesteps, model._episode_num
    start = time.perf_counter()
    model.learn(episodes * horizon, reset_num_timesteps=False)
    elapsed = time.perf_counter() - start
    finished = model._episode_num - first  # episodes end at H (the env never terminates early)
    return {
        "per_episode_s": elapsed / finished,
        "steps_per_episode": (model.num_timesteps - steps) / finished,
        "torch_threads": torch.get_num_threads(),
    }


def physics_per_episode(env_id: str, horizon: int, seed: int) -> float | None:
    """The bare ``mj_step`` floor per episode; None for an env without a MuJoCo model."""
    from floors import physics_floor

    from chac.envs import make_env

    env = make_env(env_id)
    if not hasattr(env.unwrapped, "model"):
        return None
    return physics_floor(env, [horizon] * 3, seed=seed) / 3


def measure(kind: str, env_id: str, horizon: int, episodes: int, seed: int) -> dict[str, float]:
    """One measurement in a fresh interpreter (its own torch threads and allocator)."""
    command = [sys.executable, __file__, "--worker", kind, "--env", env_id, "--horizons", str(horizon)]
    command += ["--episodes", str(episodes), "--seed", str(seed)]
    out = subprocess.run(command, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise SystemExit(f"{kind} worker failed: {out.stderr.strip().splitlines()[-1]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--horizons", default="50,100,729", help="episode lengths H (default 50,100,729)")
    parser.add_argument("--episodes", type=int, default=10, help="timed episodes per measurement")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--env", default=ENV_ID, help=f"a goal env both can learn (default {ENV_ID})")
    parser.add_argument(
        "--worker", choices=["chac", "chac-2", "sb3-1", "sb3-default", "physics"], help=argparse.SUPPRESS
    )
    args = parser.parse_args()
    horizons = [int(h) for h in args.horizons.split(",")]
    if args.worker:
        h = horizons[0]
        if args.worker in ("chac", "chac-2"):
            threads = 2 if args.worker == "chac-2" else 1
            result = chac_worker(args.env, h, args.episodes, args.seed, threads)
        elif args.worker == "physics":
            result = {"per_episode_s": physics_per_episode(args.env, h, args.seed)}
        else:
            threads = 1 if args.worker == "sb3-1" else 0
            result = sb3_worker(args.env, h, args.episodes, args.seed, threads)
        print(json.dumps(result), flush=True)
        return

    import stable_baselines3
    from floors import machine

    rows = []
    for h in horizons:
        run = [args.env, h, args.episodes, args.seed]
        chac, chac_2 = measure("chac", *run), measure("chac-2", *run)
        sb3 = {kind: measure(kind, *run) for kind in ("sb3-1", "sb3-default")}
        best = min(sb3.values(), key=lambda r: r["per_episode_s"])
        physics = measure("physics", *run)["per_episode_s"]
        rows.append(
            {
                "horizon": h,
                "chac_per_episode_s": round(chac["per_episode_s"], 4),
                "chac_steps_per_episode": chac["steps_per_episode"],
                "chac_2_threads_per_episode_s": round(chac_2["per_episode_s"], 4),
                "sb3_per_episode_s": {k: round(v["per_episode_s"], 4) for k, v in sb3.items()},
                "sb3_best_threads": best["torch_threads"],
                "physics_floor_per_episode_s": None if physics is None else round(physics, 4),
                "ratio": round(chac["per_episode_s"] / best["per_episode_s"], 3),
                "ratio_without_physics": None
                if physics is None
                else round((chac["per_episode_s"] - physics) / (best["per_episode_s"] - physics), 3),
                "ratio_chac_2_threads": round(chac_2["per_episode_s"] / best["per_episode_s"], 3),
            }
        )
    summary = {
        "benchmark": "peer_sb3",
        "env": args.env,
        "episodes": args.episodes,
        "ratio": {str(r["horizon"]): r["ratio"] for r in rows},
        "target": 0.5,
        "rows": rows,
        "stable_baselines3": stable_baselines3.__version__,
        **machine(),
    }
    print(json.dumps(summary), flush=True)


if __name__ == "__main__":
    main()
