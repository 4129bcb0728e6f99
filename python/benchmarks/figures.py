"""Benchmarks of the done-when figures of the Python package (run from the repository root):

1. Evaluator.evaluate_many on 10,000 K = 3 plans against the Rust evaluator on the
   same plans, timed in Rust in the same process (ratio, best of R repeats each);
2. the overhead of one Evaluator.evaluate call: its time minus the Rust
   evaluator's time per plan;
3. a 600-step showcase driven through parallel_env by bnb's planner_actions:
   exactness against run_mission (castaway run) and the time per step against the
   Rust closed loop of the same mission.

    python python/benchmarks/figures.py [--repeats R]
"""

import argparse
import time

import numpy as np

import castaway
from castaway.env import parallel_env


def best(f, repeats):
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        out.append(time.perf_counter() - t)
    return min(out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    inst = [i for i in castaway.load_instances("scenarios/instances") if i.problem.horizon == 3]
    inst = max(inst, key=lambda i: len(i.problem.target_ids))  # the largest K = 3 problem
    ev = castaway.Evaluator(inst)
    lat = inst.problem.lattice(3)
    rng = np.random.default_rng(0)
    plans = np.ascontiguousarray(lat[rng.integers(0, len(lat), size=(10_000, 3))])
    # Interleaved pairs (the machine is shared): the median of the per-pair ratios.
    ratios, t_pys, t_rss, overheads = [], [], [], []
    one, n = plans[0], 20_000
    for _ in range(args.repeats):
        t = time.perf_counter()
        ev.evaluate_many(plans)
        t_py = time.perf_counter() - t
        t_rs = castaway._core._rust_evaluate_seconds(ev, plans)
        t = time.perf_counter()
        for _ in range(n):
            ev.evaluate(one)
        t_one = (time.perf_counter() - t) / n
        t_rs_one = castaway._core._rust_evaluate_seconds(ev, np.repeat(one[None], n, axis=0)) / n
        ratios.append(t_py / t_rs)
        t_pys.append(t_py)
        t_rss.append(t_rs)
        overheads.append(t_one - t_rs_one)
    med = lambda v: float(np.median(v))
    print(f"instance {inst.id} ({len(inst.problem.target_ids)} targets, {len(inst.problem.other_ids)} others), {args.repeats} interleaved repeats")
    print(f"evaluate_many 10,000 plans: median {med(t_pys) * 1e3:.2f} ms; Rust evaluator median {med(t_rss) * 1e3:.2f} ms; median ratio {med(ratios):.3f} (range {min(ratios):.3f}-{max(ratios):.3f})")
    print(f"evaluate one plan from Python: median overhead over the Rust evaluator {med(overheads) * 1e6:.2f} µs per call (range {min(overheads) * 1e6:.2f}-{max(overheads) * 1e6:.2f})")

    s = castaway.Scenario.load("scenarios/paper-showcase.toml")

    def drive():
        env = parallel_env(s)
        env.reset(seed=1)
        while env.agents:
            env.step(env.planner_actions())
        return env

    t = time.perf_counter()
    env = drive()
    t_env = time.perf_counter() - t
    ref = castaway.run_mission(s, solver="bnb", seed=1)
    r = env.result()
    same = all(r.csv[k] == ref.csv[k] for k in ("agents", "targets", "measurements"))
    strip = lambda m: {k: v for k, v in m.items() if k not in ("solve_time_us", "solve_cpu_us", "deadline_misses")}
    same = same and strip(r.metrics) == strip(ref.metrics)
    t_env = min([t_env] + [best(drive, 1) for _ in range(args.repeats - 1)])
    t_rust = min(castaway._core._rust_mission_seconds(s, seed=1) for _ in range(args.repeats))
    print(f"600-step showcase through parallel_env with bnb's plans: identical to castaway run: {same}")
    print(f"  env {t_env / 600 * 1e6:.1f} µs per step, Rust closed loop {t_rust / 600 * 1e6:.1f} µs per step, ratio {t_env / t_rust:.2f}")


if __name__ == "__main__":
    main()
