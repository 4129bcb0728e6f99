#!/usr/bin/env python3
"""Random search for castaway, protocol v1, Python standard library only.

Draws plans of K lattice controls (3 levels per axis, 27 controls per step)
uniformly at random from a generator seeded with the solve's `seed`, asks
castaway's evaluator for each one's true objective J and feasibility (the
`evaluate` callback, K evaluations of the work budget each), and answers the
best feasible plan. It stops when castaway refuses a callback (the budget
`max_evaluations` is spent: status time_limit), when less than 5 ms of the time
limit is left, or after SAMPLES plans when the budget is unlimited (status
heuristic). The same seed gives the same plan, so rows are reproducible.

Protocol: docs/EXTERNAL-PLANNERS.md. Run by `solvers/external-random-py.toml`.
"""
import json
import random
import sys

SAMPLES = 1000  # plans drawn when the solve has no work budget


def send(msg):
    sys.stdout.write(json.dumps(msg, separators=(",", ":"), allow_nan=False) + "\n")
    sys.stdout.flush()


def receive():
    line = sys.stdin.readline()
    if not line:
        sys.exit(0)
    return json.loads(line)


def lattice(uav, levels=3):
    f = uav["mass"] * uav["max_accel"]
    values = [-f + 2.0 * f * i / (levels - 1) for i in range(levels)]
    return [[x, y, z] for x in values for y in values for z in values]


def solve(msg):
    sid, problem, budget = msg["id"], msg["problem"], msg["budget"]
    k_max = problem["horizon"]
    controls = lattice(problem["uav"])
    rng = random.Random(msg["seed"])
    limited = budget["max_evaluations"] is not None
    best, cut = None, False
    for _ in range(10**12 if limited else SAMPLES):
        plan = [rng.choice(controls) for _ in range(k_max)]
        send({"type": "evaluate", "id": sid, "controls": plan})
        answer = receive()
        if answer["error"] is not None:
            cut = True
            break
        if answer["feasible"] and (best is None or answer["objective"] < best[0]):
            best = (answer["objective"], plan)
        left = answer["time_left_ms"]
        if answer["evaluations_left"] == 0 or (left is not None and left < 5.0):
            cut = True
            break
    status = "time_limit" if cut else "heuristic"
    if best is None:
        # No feasible plan drawn: say so (a time_limit plan without an
        # objective would be a placeholder, no incumbent).
        send({"type": "plan", "id": sid, "status": "infeasible",
              "controls": [[0.0, 0.0, 0.0]] * k_max})
    else:
        send({"type": "plan", "id": sid, "status": status, "controls": best[1],
              "objective": best[0]})


def main():
    while True:
        msg = receive()
        kind = msg["type"]
        if kind == "hello":
            send({"type": "hello", "protocol": 1, "name": "random-search-py"})
        elif kind == "ping":
            send({"type": "pong", "id": msg["id"]})
        elif kind == "solve":
            solve(msg)
        elif kind == "shutdown":
            return


if __name__ == "__main__":
    main()
