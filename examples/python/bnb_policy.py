"""bnb's plans through castaway.env.parallel_env: the same mission as `castaway run`.

    python examples/python/bnb_policy.py [--scenario FILE] [--seed S] [--steps T]

Every step the drones take the actions the environment's solver (bnb) proposes
(`env.planner_actions()`, each drone planning against the plans of the drones
before it); an action equal to its proposal flies bnb's whole plan, so the
mission is `castaway run --solver bnb --seed S` row for row. The script checks
that against castaway.run_mission and prints the metrics.
"""

import argparse

import castaway
from castaway.env import parallel_env

TIMING = ("solve_time_us", "solve_cpu_us", "deadline_misses")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="scenarios/paper-showcase-robust.toml")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--steps", type=int, default=None)
    args = ap.parse_args()
    s = castaway.Scenario.load(args.scenario)
    env = parallel_env(s, steps=args.steps)
    env.reset(seed=args.seed)
    while env.agents:
        env.step(env.planner_actions())
    r = env.result()
    ref = castaway.run_mission(s, solver="bnb", seed=args.seed, steps=args.steps)
    same = all(r.csv[t] == ref.csv[t] for t in ("agents", "targets", "measurements"))
    same &= {k: v for k, v in r.metrics.items() if k not in TIMING} == {
        k: v for k, v in ref.metrics.items() if k not in TIMING
    }
    m = r.metrics
    print(f"bnb through the env, seed {args.seed}: avg tr(P) {m['avg_trace']:.4f}, RMSE {m['rmse']:.3f} m, "
          f"lost at the end {m['lost_final']}, GOSPA {m['gospa']:.3f} m; same as castaway run: {same}")


if __name__ == "__main__":
    main()
