"""A random policy through castaway.env.parallel_env, scored by the harness's metrics.

    python examples/python/random_policy.py [--scenario FILE] [--seed S] [--steps T]

Each drone picks a uniformly random lattice control every step (the harness
still verifies every plan and flies its fallback when a random control breaks a
limit or the separation). Prints the mission metrics of summary.json.
"""

import argparse

import castaway
from castaway.env import parallel_env


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="scenarios/paper-showcase-robust.toml")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--steps", type=int, default=None)
    args = ap.parse_args()
    env = parallel_env(castaway.Scenario.load(args.scenario), steps=args.steps)
    env.reset(seed=args.seed)
    ret = 0.0
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        _, rewards, _, _, _ = env.step(actions)
        ret += next(iter(rewards.values()), 0.0)
    m = env.result().metrics
    print(f"random policy, seed {args.seed}: return {ret:.1f}, avg tr(P) {m['avg_trace']:.4f}, "
          f"RMSE {m['rmse']:.3f} m, lost at the end {m['lost_final']}, GOSPA {m['gospa']:.3f} m, "
          f"fallbacks {m['fallbacks']}")


if __name__ == "__main__":
    main()
