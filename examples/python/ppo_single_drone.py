"""PPO (stable-baselines3) on the single-drone environment, then the trained policy
against bnb and greedy on the same seeds through castaway.run_mission(planner=...).

Not run in CI. Needs `pip install stable-baselines3` (and its torch) besides castaway[env].

    python examples/python/ppo_single_drone.py --timesteps 200000 --seeds 50 --out results/python-ppo

Training: drone 0 of the robust showcase learns (Discrete(27) lattice actions,
observation and reward of castaway.env); drone 1 is flown by bnb. Evaluation: the
policy flies *every* drone of the mission (castaway.env.policy_planner maps each
drone's MPC problem to the observation it was trained on), on seeds 1..=N, beside
bnb and greedy on the same seeds; the table is written to OUT/table.md.
"""

import argparse
import statistics
import time
from pathlib import Path

import castaway
from castaway.env import policy_planner, single_agent


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="scenarios/paper-showcase-robust.toml")
    ap.add_argument("--timesteps", type=int, default=200_000)
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--train-seed", type=int, default=0)
    ap.add_argument("--out", default="out/python-ppo")
    args = ap.parse_args()
    from stable_baselines3 import PPO

    s = castaway.Scenario.load(args.scenario)
    env = single_agent(s, agent=0, solver="bnb")
    t0 = time.time()
    model = PPO("MlpPolicy", env, seed=args.train_seed, verbose=0)
    model.learn(total_timesteps=args.timesteps)
    train_s = time.time() - t0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / "ppo_policy")

    policy = lambda obs: model.predict(obs, deterministic=True)[0]
    ppo = policy_planner(policy, env._c.max_targets, lattice=env._c.lattice)
    rows = {}
    for name, kw in (("ppo", dict(planner=ppo, name="ppo")), ("bnb", dict(solver="bnb")), ("greedy", dict(solver="greedy"))):
        rows[name] = [castaway.run_mission(s, seed=seed, record=False, **kw).metrics for seed in range(1, args.seeds + 1)]

    def col(name, key):
        v = [m[key] for m in rows[name]]
        return statistics.mean(v), statistics.median(v)

    lines = [
        f"PPO ({args.timesteps} timesteps, {train_s:.0f} s of training, train seed {args.train_seed}) against bnb and greedy",
        f"on {args.scenario}, seeds 1..={args.seeds}, every drone flown by the planner.",
        "",
        "| planner | mean avg tr(P) | median avg tr(P) | mean RMSE (m) | missions with a castaway lost at the end | mean fallbacks |",
        "|---|---|---|---|---|---|",
    ]
    for name in rows:
        mt, md = col(name, "avg_trace")
        mr, _ = col(name, "rmse")
        lost = sum(m["lost_final"] > 0 for m in rows[name])
        fb = statistics.mean(m["fallbacks"] for m in rows[name])
        lines.append(f"| {name} | {mt:.4f} | {md:.4f} | {mr:.3f} | {lost}/{args.seeds} | {fb:.1f} |")
    (out / "table.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
