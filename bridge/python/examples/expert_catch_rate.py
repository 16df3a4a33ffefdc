"""Runs the catcher (the expert) through the gym API and prints its catch rate.

Each step sends the expert's action of the previous step (``info["expert_action"]``), so
the arm moves exactly as under ``catchds demo``'s controller; the same seeds give the same
throws as ``catchds demo --seed S``.

    catchds gym --listen tcp/127.0.0.1:7447 &
    python bridge/python/examples/expert_catch_rate.py --connect tcp/127.0.0.1:7447 --episodes 20
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym

import catchds  # noqa: F401 - registers catchds/ICubCatch-v0


def run(connect: str, episodes: int, seed: int, scenario: str | None, env_id: str, mode: str) -> dict:
    """Runs ``episodes`` expert episodes (seeds ``seed`` .. ``seed + episodes - 1``); returns
    the outcome counts, the catch rate, the speed and, per episode, its outcome and whether
    the catcher attempted the catch (entered its ``reach`` phase)."""
    env = gym.make(
        "catchds/ICubCatch-v0",
        connect=connect,
        env_id=env_id,
        action_mode=mode,
        scenario=scenario,
        expert=True,
    )
    outcomes: dict[str, int] = {}
    per_episode: list[dict] = []
    steps = 0
    started = time.perf_counter()
    try:
        for k in range(episodes):
            obs, info = env.reset(seed=seed + k)
            terminated = truncated = False
            attempted = False
            while not (terminated or truncated):
                obs, reward, terminated, truncated, info = env.step(info["expert_action"])
                attempted |= info.get("expert_phase") == "reach"
                steps += 1
            end = info.get("outcome", "truncated")
            outcomes[end] = outcomes.get(end, 0) + 1
            per_episode.append({"seed": seed + k, "outcome": end, "attempted": attempted})
    finally:
        env.close()
    elapsed = time.perf_counter() - started
    caught = outcomes.get("caught", 0)
    return {
        "episodes": episodes,
        "seed": seed,
        "outcomes": outcomes,
        "catch_rate": caught / episodes,
        "steps": steps,
        "steps_per_s": steps / elapsed,
        "per_episode": per_episode,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--connect", default="tcp/127.0.0.1:7447", help="the server's endpoint")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=1, help="seed of the first episode")
    p.add_argument("--scenario", default=None, help="throw, slope or wire (default: the server's)")
    p.add_argument("--env-id", default="0")
    p.add_argument("--action-mode", default="joint", choices=["joint", "task", "residual"])
    p.add_argument("--json", action="store_true", help="print JSON")
    a = p.parse_args()
    r = run(a.connect, a.episodes, a.seed, a.scenario, a.env_id, a.action_mode)
    if a.json:
        print(json.dumps(r))
    else:
        print(
            f"expert through the gym API: caught {r['outcomes'].get('caught', 0)}/{r['episodes']} "
            f"(catch rate {r['catch_rate']:.2f}); outcomes {r['outcomes']}; {r['steps_per_s']:.0f} steps/s"
        )


if __name__ == "__main__":
    main()
