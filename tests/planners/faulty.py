#!/usr/bin/env python3
"""A planner that misbehaves on purpose, for tests/external.rs.

    faulty.py STATE_DIR MODE AT [EVERY]

Every process appends its pid to STATE_DIR/pids. Solves are counted across
processes (STATE_DIR/count); solve number AT (1-based) misbehaves as MODE, and
with EVERY = "every" also every later one. AT = "targets=N" instead picks the
problems with N castaways, whatever the process (a stateless fault). Other
solves answer the zero plan (heuristic). MODE `version` and `slow_start`
misbehave at start instead; MODE `exit_after` answers, then exits.
"""
import json
import os
import sys
import time

state, mode, at = sys.argv[1], sys.argv[2], sys.argv[3]
by_targets = at.startswith("targets=")
at = int(at.split("=")[-1])
every = len(sys.argv) > 4 and sys.argv[4] == "every"

with open(os.path.join(state, "pids"), "a") as f:
    f.write("%d\n" % os.getpid())


def send(text):
    sys.stdout.write(text + "\n")
    sys.stdout.flush()


def next_count():
    path = os.path.join(state, "count")
    n = int(open(path).read()) + 1 if os.path.exists(path) else 1
    open(path, "w").write(str(n))
    return n


def hang():
    while True:  # busy, never reads stdin again
        time.sleep(0.01)


def misbehave(sid, k):
    zero = [[0.0, 0.0, 0.0]] * k
    if mode == "exit":
        sys.exit(3)
    if mode == "exit_after":
        send(json.dumps({"type": "plan", "id": sid, "controls": zero, "status": "heuristic"}))
        sys.exit(0)
    if mode == "hang":
        hang()
    if mode == "block":  # waits on stdin without answering; exits at end of file
        while sys.stdin.readline():
            pass
        sys.exit(0)
    if mode == "evaluate_then_hang":
        send(json.dumps({"type": "evaluate", "id": sid, "controls": zero}))
        sys.stdin.readline()
        hang()
    if mode == "nonjson":
        send("this is not JSON \x1b[31m<script>")
    elif mode == "huge":
        sys.stdout.write("x" * (17 << 20))
        sys.stdout.flush()
        hang()
    elif mode == "wrong_id":
        send(json.dumps({"type": "plan", "id": sid + 1000, "controls": zero, "status": "heuristic"}))
    elif mode == "wrong_count":
        send(json.dumps({"type": "plan", "id": sid, "controls": zero[:-1], "status": "heuristic"}))
    elif mode == "nan":
        send(json.dumps({"type": "plan", "id": sid, "controls": [[float("nan"), 0, 0]] * k,
                         "status": "heuristic"}))
    elif mode == "unknown_status":
        send(json.dumps({"type": "plan", "id": sid, "controls": zero, "status": "splendid\n"}))
    else:
        raise SystemExit("unknown mode " + mode)


def main():
    while True:
        line = sys.stdin.readline()
        if not line:
            return
        msg = json.loads(line)
        kind = msg["type"]
        if kind == "hello":
            if mode == "slow_start":
                hang()
            send(json.dumps({"type": "hello", "protocol": 2 if mode == "version" else 1,
                             "name": "faulty"}))
        elif kind == "ping":
            send(json.dumps({"type": "pong", "id": msg["id"]}))
        elif kind == "solve":
            sid, k = msg["id"], msg["problem"]["horizon"]
            if by_targets:  # no shared count: processes may run at once
                chosen = len(msg["problem"]["targets"]) == at
            else:
                n = next_count()
                chosen = n == at or (every and n > at)
            if chosen:
                misbehave(sid, k)
            else:
                send(json.dumps({"type": "plan", "id": sid, "controls": [[0.0, 0.0, 0.0]] * k,
                                 "status": "heuristic"}))
        elif kind == "shutdown":
            return


main()
