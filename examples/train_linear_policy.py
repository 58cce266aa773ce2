"""Train a linear correction policy on paper-broken with the cross-entropy method, in NumPy.

Every agent applies the same policy to its own observation: ``a_i = max_action *
tanh(W o_i + c)``. A generation evaluates a population of (W, c) at once: one episode per
candidate, all stepped together by the vector environment (one engine call per step).
The best candidates set the next generation's mean and spread. Prints the mean return of
each generation, and the baseline (the zero action, the paper's controller) first.

    python examples/train_linear_policy.py                     # 15 generations of 24, a few CPU minutes
    python examples/train_linear_policy.py --generations 2 --population 8 --duration 20   # a smoke test
"""

from __future__ import annotations

import argparse

import numpy as np


def returns(vec, params: np.ndarray, max_action: float) -> np.ndarray:
    """One episode per row of ``params`` (P, 2 * D + 2); the summed reward of each."""
    P = params.shape[0]
    obs, _ = vec.reset(seed=0)
    D = obs.shape[-1]
    W = params[:, : 2 * D].reshape(P, 2, D)
    c = params[:, 2 * D:]
    total = np.zeros(P)
    contact_steps = np.zeros(P, int)
    alive = np.ones(P, bool)
    core = vec.unwrapped.core
    while alive.any():
        a = max_action * np.tanh(np.einsum("pkd,pnd->pnk", W, obs) + c[:, None])
        obs, reward, terminated, truncated, _ = vec.step(a.astype(np.float32))
        total += reward * alive
        contact_steps += core.reward()[1]["contact"].any(axis=1) & alive
        alive &= ~(terminated | truncated)
    returns.contact_steps = contact_steps
    return total


def main() -> None:
    import gymnasium as gym

    import reformation.envs  # noqa: F401  (registers the id)

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--generations", type=int, default=15)
    p.add_argument("--population", type=int, default=24)
    p.add_argument("--elite", type=float, default=0.25, help="share of the population kept")
    p.add_argument("--duration", type=float, default=100.0, help="episode length, s (the encounter is near 40 s)")
    p.add_argument("--max-action", type=float, default=0.3, help="bound on the correction, m/s")
    args = p.parse_args()
    # Episodes run to the end even after a contact (collisions cost 10 per agent and step): with
    # every reward negative, ending at the first contact would pay, and the search would learn
    # to crash early.
    kw = dict(scenario="paper-broken", max_action=args.max_action, terminate_on_collision=False,
              overrides={"simulation.duration": args.duration})
    vec = gym.make_vec("reformation/FormationAvoidance-v0", num_envs=args.population,
                       vectorization_mode="vector_entry_point", **kw)
    D = vec.single_observation_space.shape[-1]
    n = 2 * D + 2
    baseline = returns(vec, np.zeros((args.population, n)), args.max_action)[0]
    print(f"baseline (zero action, the paper's controller): return {baseline:.1f}, "
          f"{returns.contact_steps[0]} steps in contact")
    rng = np.random.default_rng(0)
    mean, std = np.zeros(n), np.full(n, 0.05)
    keep = max(2, int(args.elite * args.population))
    for g in range(args.generations):
        pop = mean + std * rng.standard_normal((args.population, n))
        pop[0] = mean                                             # the current mean is evaluated too
        r = returns(vec, pop, args.max_action)
        best = pop[np.argsort(r)[-keep:]]
        mean, std = best.mean(axis=0), best.std(axis=0) + 1e-3
        print(f"generation {g + 1:2d}: mean return {r.mean():10.1f}, best {r.max():10.1f}, "
              f"current mean policy {r[0]:10.1f} ({returns.contact_steps[0]} steps in contact)")


if __name__ == "__main__":
    main()
