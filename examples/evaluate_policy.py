"""Evaluate a policy on the paper's three scenarios through the Gymnasium environment.

    python examples/evaluate_policy.py                 # the zero action (the paper's controller)
    python examples/evaluate_policy.py --policy random

A policy is a function of the observation (N, obs_dim) returning the action (N, 2): a
velocity correction added to the paper's controller, in m/s.
"""

from __future__ import annotations

import argparse

import numpy as np


def zero(obs, rng):
    return np.zeros((obs.shape[0], 2), np.float32)


def random(obs, rng):
    return rng.uniform(-0.1, 0.1, (obs.shape[0], 2)).astype(np.float32)


def evaluate(policy, scenario: str, seed: int = 0) -> dict:
    import gymnasium as gym

    import reformation.envs  # noqa: F401  (registers the id)

    env = gym.make("reformation/FormationAvoidance-v0", scenario=scenario)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    total, contacts, steps = 0.0, 0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs, rng))
        total += reward
        contacts += int(info["contact"].any())
        steps += 1
        if terminated or truncated:
            break
    return {"scenario": scenario, "return": total, "steps": steps, "collided": bool(terminated),
            "final_error": float(info["formation_error"].max())}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", choices=["zero", "random"], default="zero")
    args = p.parse_args()
    policy = {"zero": zero, "random": random}[args.policy]
    print(f"| scenario | return | steps | collided | final max error [m] |\n|---|---:|---:|---|---:|")
    for name in ("paper-linear", "paper-circular", "paper-broken"):
        r = evaluate(policy, name)
        print(f"| {r['scenario']} | {r['return']:.1f} | {r['steps']} | {r['collided']} | {r['final_error']:.3g} |")


if __name__ == "__main__":
    main()
