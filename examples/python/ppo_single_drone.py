"""PPO (stable-baselines3) on the single-drone environment, then the trained policy
against bnb and greedy on the same seeds through castaway.run_mission(planner=...).

Not run in CI. Needs `pip install stable-baselines3` (and its torch) besides castaway[env].

    python examples/python/ppo_single_drone.py --timesteps 200000 --seeds 50 --out results/python-ppo

Training: drone 0 of the robust showcase learns (Discrete(27) lattice actions,
observation and reward of castaway.env); drone 1 is flown by bnb. PPO runs with
stable-baselines3's default hyperparameters on the CPU, torch on one thread
(--torch-threads; more threads only slowed this small MLP on a shared 2-core machine). Evaluation: the policy
flies *every* drone of the mission (castaway.env.policy_planner maps each
drone's MPC problem to the observation it was trained on), on seeds 1..=N,
beside bnb and greedy on the same seeds. Written to OUT: table.md (the table),
runs.csv (one row per planner and seed), ppo_policy.zip (the trained policy).
"""

import argparse
import csv
import statistics
import time
from pathlib import Path

import castaway
from castaway.env import policy_planner, single_agent

PLANNERS = ("ppo", "bnb", "greedy")
COLUMNS = ("avg_trace", "rmse", "lost_final", "fallbacks", "gospa")


def train(scenario, timesteps, seed, threads):
    """The trained PPO model, the training environment and the training wall time (s)."""
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(threads)
    env = single_agent(scenario, agent=0, solver="bnb")
    t0 = time.time()
    model = PPO("MlpPolicy", env, seed=seed, device="cpu", verbose=0)
    model.learn(total_timesteps=timesteps)
    return model, env, time.time() - t0


def evaluate(scenario, model, env, seeds):
    """Mission metrics per planner, seeds 1..=seeds."""
    policy = lambda obs: model.predict(obs, deterministic=True)[0]
    ppo = policy_planner(policy, env._c.max_targets, lattice=env._c.lattice)
    kws = {"ppo": dict(planner=ppo, name="ppo"), "bnb": dict(solver="bnb"), "greedy": dict(solver="greedy")}
    return {
        name: [castaway.run_mission(scenario, seed=seed, record=False, **kws[name]).metrics for seed in range(1, seeds + 1)]
        for name in PLANNERS
    }


def table(rows, args, train_s):
    """The lines of table.md."""
    n = args.seeds
    lines = [
        f"PPO ({args.timesteps} timesteps, {train_s:.0f} s of training, train seed {args.train_seed}) against bnb and greedy",
        f"on {args.scenario}, seeds 1..={n}, every drone flown by the planner.",
        "",
        "| planner | mean avg tr(P) | median avg tr(P) | mean RMSE (m) | missions with a castaway lost at the end | mean fallbacks |",
        "|---|---|---|---|---|---|",
    ]
    for name in PLANNERS:
        tr = [m["avg_trace"] for m in rows[name]]
        rmse = statistics.mean(m["rmse"] for m in rows[name])
        lost = sum(m["lost_final"] > 0 for m in rows[name])
        fb = statistics.mean(m["fallbacks"] for m in rows[name])
        lines.append(
            f"| {name} | {statistics.mean(tr):.4f} | {statistics.median(tr):.4f} | {rmse:.3f} | {lost}/{n} | {fb:.1f} |"
        )
    lines.append("")
    for other in ("bnb", "greedy"):
        better = sum(p["avg_trace"] < o["avg_trace"] for p, o in zip(rows["ppo"], rows[other]))
        lines.append(f"PPO's avg tr(P) is lower than {other}'s on {better} of the {n} seeds (paired by seed).")
    return lines


def write_runs(path, rows):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(("planner", "seed") + COLUMNS)
        for name in PLANNERS:
            for seed, m in enumerate(rows[name], start=1):
                w.writerow((name, seed) + tuple(m[k] for k in COLUMNS))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="scenarios/paper-showcase-robust.toml")
    ap.add_argument("--timesteps", type=int, default=200_000)
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--train-seed", type=int, default=0)
    ap.add_argument("--out", default="out/python-ppo")
    ap.add_argument("--torch-threads", type=int, default=1, help="torch's intra-op threads (1: the MLP is small)")
    args = ap.parse_args()

    s = castaway.Scenario.load(args.scenario)
    model, env, train_s = train(s, args.timesteps, args.train_seed, args.torch_threads)
    print(f"trained {args.timesteps} timesteps in {train_s:.0f} s", flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / "ppo_policy")
    t0 = time.time()
    rows = evaluate(s, model, env, args.seeds)
    print(f"evaluated {args.seeds} seeds x {len(PLANNERS)} planners in {time.time() - t0:.0f} s", flush=True)
    write_runs(out / "runs.csv", rows)
    lines = table(rows, args, train_s)
    (out / "table.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
