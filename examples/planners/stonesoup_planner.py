#!/usr/bin/env python3
"""A planner built on Stone Soup (https://github.com/dstl/Stone-Soup) for castaway,
protocol v1.

For each control of the lattice's first step (3 levels per axis: force
m*a_max, 27 controls), it flies the drone K steps (that control, then none)
and scores the plan with Stone Soup's Kalman predictor and updater: every
target of the problem is predicted with the problem's motion model (a
LinearGaussianTimeInvariantTransitionModel of `kalman.pv`, `kalman.vv` and
`kalman.q`) and, at each step where its predicted mean lies in a camera
footprint (the other drones' planned ones first, then this drone's), updated
with a position measurement of noise (lambda*sigma(z))^2 I (a LinearGaussian
measurement model). The score is the sum of the covariance traces over the
horizon, the paper's objective J; the first control by score whose plan the
`evaluate` callback reports feasible is answered (status heuristic). Expected
visibility is scored as mean visibility, and the `irf` objective (clutter) as
the known one (simplifications: castaway re-scores every plan with the true
objective anyway).

Needs `pip install stonesoup` (numpy, scipy). Run by
`solvers/external-stonesoup-py.toml` with that Python first on PATH.
"""
import json
import sys
import time
from datetime import datetime, timedelta

import numpy as np
from stonesoup.models.measurement.linear import LinearGaussian
from stonesoup.models.transition.linear import LinearGaussianTimeInvariantTransitionModel
from stonesoup.predictor.kalman import KalmanPredictor
from stonesoup.types.detection import Detection
from stonesoup.types.hypothesis import SingleHypothesis
from stonesoup.types.state import GaussianState
from stonesoup.updater.kalman import KalmanUpdater

EPOCH = datetime(2000, 1, 1)


def send(msg):
    sys.stdout.write(json.dumps(msg, separators=(",", ":"), allow_nan=False) + "\n")
    sys.stdout.flush()


def receive():
    line = sys.stdin.readline()
    if not line:
        sys.exit(0)
    return json.loads(line)


class Model:
    """The problem's drone, camera and target motion, with Stone Soup's filter."""

    def __init__(self, p):
        self.p = p
        uav, s, k = p["uav"], p["sensor"], p["kalman"]
        self.uav, self.sensor = uav, s
        dt = k["dt"]
        pv, vv = k.get("pv", dt), k.get("vv", 1.0)  # absent: constant velocity
        f = np.array([[1, 0, pv, 0], [0, 1, 0, pv], [0, 0, vv, 0], [0, 0, 0, vv]], float)
        q = np.array(k["q"], float).reshape(4, 4).T  # column-major (symmetric anyway)
        self.predictor = KalmanPredictor(
            LinearGaussianTimeInvariantTransitionModel(transition_matrix=f, covariance_matrix=q))
        self.dt = uav["dt"]
        self.updaters = {}

    def step(self, x, u):
        """The drone's linear dynamics (MODEL.md section 3)."""
        dt, rho, g = self.uav["dt"], self.uav["drag"], self.uav["dt"] / self.uav["mass"]
        return [x[0] + dt * x[3], x[1] + dt * x[4], x[2] + dt * x[5],
                rho * x[3] + g * u[0], rho * x[4] + g * u[1], rho * x[5] + g * u[2]]

    def sees(self, pos, mean):
        s = self.sensor
        return (abs(mean[0] - pos[0]) <= pos[2] * s["tan_half_x"]
                and abs(mean[1] - pos[1]) <= pos[2] * s["tan_half_y"])

    def sigma(self, z):
        s = self.sensor
        if z <= s["alpha1"]:
            p_det = 1.0
        elif z >= s["alpha2"]:
            p_det = s["p_min"]
        else:
            beta1 = (s["p_min"] - 1.0) / (s["alpha2"] - s["alpha1"])
            p_det = beta1 * z + 1.0 - beta1 * s["alpha1"]
        return s["zeta"] * z / p_det

    def updater(self, z):
        r2 = (self.p["noise_scale"] * self.sigma(z)) ** 2
        if r2 not in self.updaters:
            self.updaters[r2] = KalmanUpdater(LinearGaussian(
                ndim_state=4, mapping=(0, 1), noise_covar=np.eye(2) * r2))
        return self.updaters[r2]

    def observe(self, state, z):
        """The pseudo-update of `state` by a camera at altitude `z` (no real
        measurement: the covariance update does not depend on its value, and a
        detection at the predicted mean leaves the mean where it is)."""
        up = self.updater(z)
        det = Detection(up.measurement_model.function(state), timestamp=state.timestamp,
                        measurement_model=up.measurement_model)
        return up.update(SingleHypothesis(state, det))

    def prepare(self):
        """The targets' priors and predicted means (the means do not depend on
        the plan), and the other drones' views of them."""
        p = self.p
        self.priors = [GaussianState(np.array(t["mean"], float).reshape(4, 1),
                                     np.array(t["cov"], float), timestamp=EPOCH)
                       for t in p["targets"]]
        self.means = []
        for prior in self.priors:
            st, row = prior, []
            for k in range(p["horizon"]):
                st = self.predictor.predict(st, timestamp=self.when(k))
                row.append(st.state_vector.ravel())
            self.means.append(row)
        self.seen_by_others = [[tuple(o["positions"][k][2] for o in p["others"]
                                      if self.sees(o["positions"][k], m))
                                for k, m in enumerate(row)] for row in self.means]
        self.memo = {}

    def when(self, k):
        return EPOCH + timedelta(seconds=(k + 1) * self.dt)

    def filtered(self, j, views):
        """Sum over steps of tr(P_k) of target j, Stone Soup filtering it with the
        cameras `views[k]` (their altitudes) at each step; memoised per pattern."""
        key = (j, views)
        if key not in self.memo:
            st, total = self.priors[j], 0.0
            for k, zs in enumerate(views):
                st = self.predictor.predict(st, timestamp=self.when(k))
                for z in zs:
                    st = self.observe(st, z)
                total += float(np.trace(st.covar))
            self.memo[key] = total
        return self.memo[key]

    def score(self, controls):
        """Sum over steps 1..K and targets of tr(P_k), as Stone Soup filters it."""
        x, path = self.p["state"], []
        for u in controls:
            x = self.step(x, u)
            path.append(x)
        total = 0.0
        for j, row in enumerate(self.means):
            views = tuple(self.seen_by_others[j][k] + ((path[k][2],) if self.sees(path[k], m) else ())
                          for k, m in enumerate(row))
            total += self.filtered(j, views)
        return total


def lattice(uav, levels=3):
    f = uav["mass"] * uav["max_accel"]
    values = [-f + 2.0 * f * i / (levels - 1) for i in range(levels)]
    return [[x, y, z] for x in values for y in values for z in values]


def solve(msg):
    start = time.monotonic()
    sid, p, budget = msg["id"], msg["problem"], msg["budget"]
    k_max, zero = p["horizon"], [0.0, 0.0, 0.0]
    limit = budget["time_limit_ms"]
    model = Model(p)
    model.prepare()
    scored = []
    for u in lattice(p["uav"]):
        plan = [u] + [zero] * (k_max - 1)
        scored.append((model.score(plan), plan))
        if limit is not None and (time.monotonic() - start) * 1e3 > 0.8 * limit:
            break
    scored.sort(key=lambda s: s[0])  # stable: ties keep lattice order
    for cost, plan in scored:
        send({"type": "evaluate", "id": sid, "controls": plan})
        answer = receive()
        if answer["error"] is not None:
            break
        if answer["feasible"]:
            send({"type": "plan", "id": sid, "controls": plan, "status": "heuristic",
                  "objective": answer["objective"], "nodes": len(scored)})
            return
    send({"type": "plan", "id": sid, "controls": [zero] * k_max, "status": "infeasible",
          "nodes": len(scored)})


def main():
    while True:
        msg = receive()
        kind = msg["type"]
        if kind == "hello":
            send({"type": "hello", "protocol": 1, "name": "stonesoup-first-step"})
        elif kind == "ping":
            send({"type": "pong", "id": msg["id"]})
        elif kind == "solve":
            solve(msg)
        elif kind == "shutdown":
            return


if __name__ == "__main__":
    main()
