#!/usr/bin/env python3
"""The null planner (protocol v1): zero controls, no work. For the protocol
overhead benchmark (benches/external.rs) and the tests; with `--evaluate N` it
first makes N evaluate callbacks of the zero plan."""
import json
import sys


def main():
    calls = int(sys.argv[sys.argv.index("--evaluate") + 1]) if "--evaluate" in sys.argv else 0
    out = sys.stdout
    for line in sys.stdin:
        msg = json.loads(line)
        kind = msg["type"]
        if kind == "hello":
            out.write('{"type":"hello","protocol":1,"name":"null-py"}\n')
        elif kind == "ping":
            out.write('{"type":"pong","id":%d}\n' % msg["id"])
        elif kind == "solve":
            sid, k = msg["id"], msg["problem"]["horizon"]
            zero = "[" + ",".join(["[0,0,0]"] * k) + "]"
            for _ in range(calls):
                out.write('{"type":"evaluate","id":%d,"controls":%s}\n' % (sid, zero))
                out.flush()
                sys.stdin.readline()
            out.write('{"type":"plan","id":%d,"controls":%s,"status":"heuristic"}\n' % (sid, zero))
        elif kind == "shutdown":
            return
        out.flush()


if __name__ == "__main__":
    main()
