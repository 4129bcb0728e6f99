#!/usr/bin/env python3
"""A greedy planner for castaway, protocol v1, Python standard library only.

It plans one control at a time: control k is the lattice control (3 levels
per axis, the paper's lattice: force m*a_max per axis, 27 controls) whose plan
-- the controls chosen so far, this one, then zero -- has the lowest true
objective J among the feasible ones, as castaway's own evaluator scores it
through the `evaluate` callback. So it needs no model of its own: K * 27
callbacks per solve, each costing K evaluations of the budget. Ties keep the
first control in lattice order. Under a work budget it stops when castaway
refuses a callback and answers its best plan so far (status time_limit).

Protocol: docs/EXTERNAL-PLANNERS.md. Run by `solvers/external-greedy-py.toml`.
"""
import json
import sys


def send(msg):
    sys.stdout.write(json.dumps(msg, separators=(",", ":"), allow_nan=False) + "\n")
    sys.stdout.flush()


def receive():
    line = sys.stdin.readline()
    if not line:  # castaway closed our stdin: exit
        sys.exit(0)
    return json.loads(line)


def lattice(uav, levels=3):
    f = uav["mass"] * uav["max_accel"]
    values = [-f + 2.0 * f * i / (levels - 1) for i in range(levels)]
    return [[x, y, z] for x in values for y in values for z in values]


def solve(msg):
    sid, problem = msg["id"], msg["problem"]
    k_max = problem["horizon"]
    zero = [0.0, 0.0, 0.0]
    chosen, best_j, cut = [], None, False

    def evaluate(controls):
        send({"type": "evaluate", "id": sid, "controls": controls})
        return receive()

    for k in range(k_max):
        best = None
        for u in lattice(problem["uav"]):
            answer = evaluate(chosen + [u] + [zero] * (k_max - k - 1))
            if answer["error"] is not None:  # the work budget is spent
                cut = True
                break
            if answer["feasible"] and (best is None or answer["objective"] < best[0]):
                best = (answer["objective"], u)
        if best is None:
            break
        chosen.append(best[1])
        best_j = best[0]
        if cut:
            break
    plan = chosen + [zero] * (k_max - len(chosen))
    if best_j is None:
        status = "time_limit" if cut else "infeasible"
    else:
        status = "time_limit" if cut or len(chosen) < k_max else "heuristic"
    reply = {"type": "plan", "id": sid, "controls": plan, "status": status}
    if best_j is not None and len(chosen) == k_max:
        reply["objective"] = best_j
    send(reply)


def main():
    while True:
        msg = receive()
        kind = msg["type"]
        if kind == "hello":
            send({"type": "hello", "protocol": 1, "name": "greedy-py"})
        elif kind == "ping":
            send({"type": "pong", "id": msg["id"]})
        elif kind == "solve":
            solve(msg)
        elif kind == "shutdown":
            return


if __name__ == "__main__":
    main()
