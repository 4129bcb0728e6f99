#!/usr/bin/env python3
"""Checks docs/schema/ with the reference JSON Schema validator (the `jsonschema`
package): every schema is a valid draft 2020-12 schema, every frozen instance's
problem matches problem.schema.json, and every message of a transcript matches
its schema.

    check_schemas.py SCHEMA_DIR INSTANCE_DIR [TRANSCRIPT]

TRANSCRIPT: lines `> JSON` (sent by castaway) or `< JSON` (sent by the planner).
"""
import glob
import json
import os
import sys

from jsonschema import Draft202012Validator
from referencing import Registry, Resource

schema_dir, instance_dir = sys.argv[1], sys.argv[2]
schemas = {os.path.basename(f): json.load(open(f)) for f in glob.glob(os.path.join(schema_dir, "*.json"))}
for s in schemas.values():
    Draft202012Validator.check_schema(s)
registry = Registry().with_resources([(n, Resource.from_contents(s)) for n, s in schemas.items()])
validators = {n: Draft202012Validator(s, registry=registry) for n, s in schemas.items()}
errors = 0
count = 0
for f in sorted(glob.glob(os.path.join(instance_dir, "*.json"))):
    for e in validators["problem.schema.json"].iter_errors(json.load(open(f))["problem"]):
        print(f, e.message)
        errors += 1
    count += 1
if len(sys.argv) > 3:
    for line in open(sys.argv[3]):
        sent, msg = line[0] == ">", json.loads(line[2:])
        kind = msg["type"]
        name = ("harness-hello" if sent else "planner-hello") if kind == "hello" else kind
        for e in validators[name + ".schema.json"].iter_errors(msg):
            print(name, e.message, line[:200])
            errors += 1
        count += 1
print("%d documents checked, %d errors" % (count, errors))
sys.exit(1 if errors else 0)
