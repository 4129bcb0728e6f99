#!/usr/bin/env python3
"""Stone Soup's JPDA and PDA on castaway's recorded association cases
(issue 24, part 6; docs/ASSOCIATION.md, "Independent checks").

    PYTHON scripts/jpda-stonesoup.py CASES.json [--tolerance T]

CASES.json is written by `cargo run --release --example jpda-cases -- CASES.json`
(examples/jpda-cases.rs): seeded scans (tracks, detections, sigma, P_D, P_G,
lambda) with castaway's JPDA and PDA weights and updated estimates. PYTHON is a
Python with stonesoup 1.9.1, e.g. the venv .ci/run makes
(${CASTAWAY_VENV:-$HOME/.cache/castaway/venv-stonesoup}/bin/python; or
`python3 -m venv V && V/bin/pip install stonesoup==1.9.1`).

Each case is rebuilt in Stone Soup (state order [x, vx, y, vy]; castaway's is
[x, y, vx, vy]): a Gaussian track per castaway track at one timestamp (so its
KalmanPredictor, constant velocity, predicts over a zero interval: the prior
itself), detections of a LinearGaussian position model with noise sigma^2 I, a
PDAHypothesiser (clutter_spatial_density = lambda, prob_detect = P_D,
prob_gate = P_G, include_all off) and the JPDA and PDA data associators.

The conventions are castaway's (src/estimate/association.rs), so nothing is
converted but the state order and lambda = 0: the PDAHypothesiser gates a
detection when the squared Mahalanobis distance of the innovation, on the
measurement prediction's covariance S = H P H' + R, is at most
chi2.ppf(P_G, 2), which is castaway's g^2 = -2 ln(1 - P_G) (the 2-dof
chi-square quantile in closed form; Stone Soup computes it with scipy, so the
two gates can differ by rounding only); a gated detection's weight is
P_D N(z; H m, S) / lambda and the missed detection's 1 - P_D P_G, as
castaway's w_tm and w_t0 (castaway's P_D,t = p(z) M_t is p(z) here: the cases
have a footprint holding all of every track's mass). JPDA enumerates every
joint hypothesis, as castaway's does (no cap in the cases). With no clutter
(lambda = 0) castaway's weights use its floor, 1e-9 per m^2; the cases record
that as `lambda`, and Stone Soup gets it (its None would estimate lambda from
the gate instead).

The association probabilities are compared with castaway's weights, and the
PDAUpdater's update (the innovation form, and gm_method=True, the
moment-matched mixture as Stone Soup reduces it) with castaway's update (the
moments of the mixture of Joseph-form Kalman updates and the prior).

Prints the largest absolute differences: of the probabilities, and of the
means and covariances relative to the prior's standard deviations
(|dm_i| / sqrt(P_ii), |dP_ij| / sqrt(P_ii P_jj)); the largest relative
difference of the detection probabilities is printed too, for information. A
detection gated by one side only is a mismatch. Exit status 0 when every
absolute difference is within the tolerance (default 1e-9) and no gate
differs, 1 when not, 2 for a usage error or a Python without stonesoup.

The tolerance: both sides compute in double precision, where the rounding of
these sums and products of at most a few hundred terms is of order 1e-15; any
slip of convention moves the figures by far more than 1e-9 (the miss weight
without P_G moves by P_D (1 - P_G) >= 5e-4 in these cases, a dropped 2 pi or
a lambda of the wrong area by factors). 1e-9 separates the two by six orders
of magnitude each way.
"""

import argparse
import json
import math
import sys
import time
from datetime import datetime

try:
    import numpy as np
    from stonesoup.dataassociator.probability import JPDA, PDA
    from stonesoup.hypothesiser.probability import PDAHypothesiser
    from stonesoup.models.measurement.linear import LinearGaussian
    from stonesoup.models.transition.linear import (
        CombinedLinearGaussianTransitionModel,
        ConstantVelocity,
    )
    from stonesoup.predictor.kalman import KalmanPredictor
    from stonesoup.types.array import CovarianceMatrix, StateVector
    from stonesoup.types.detection import Detection
    from stonesoup.types.state import GaussianState
    from stonesoup.types.track import Track
    from stonesoup.updater.probability import PDAUpdater
except ImportError as e:
    sys.stderr.write(
        f"jpda-stonesoup: this Python cannot import stonesoup ({e}); run it with a "
        "Python that has stonesoup==1.9.1 (the venv .ci/run makes)\n"
    )
    sys.exit(2)

EPOCH = datetime(2000, 1, 1)
# Stone Soup's state index i holds castaway's index ORDER[i].
ORDER = [0, 2, 1, 3]


def to_stonesoup(mean, cov):
    m = StateVector([mean[k] for k in ORDER])
    p = CovarianceMatrix([[cov[a][b] for b in ORDER] for a in ORDER])
    return m, p


def to_castaway(state_vector, covar):
    mean = [0.0] * 4
    cov = [[0.0] * 4 for _ in range(4)]
    for i, a in enumerate(ORDER):
        mean[a] = float(state_vector[i, 0])
        for j, b in enumerate(ORDER):
            cov[a][b] = float(covar[i, j])
    return mean, cov


class Worst:
    """The largest difference of one quantity: raw, and scaled (checked)."""

    def __init__(self):
        self.abs = 0.0
        self.scaled = 0.0
        self.where = None

    def add(self, got, want, scale, where):
        d = abs(got - want)
        r = d / scale if scale > 0 else (0.0 if d == 0 else math.inf)
        self.abs = max(self.abs, d)
        if r > self.scaled or self.where is None:
            self.scaled, self.where = max(r, self.scaled), where


def stone_soup(case, associator_class):
    """Per track: the association probability of each detection (0 when
    not a hypothesis) and of "none", and the two PDAUpdater updates."""
    sigma = case["sigma"]
    measurement_model = LinearGaussian(
        ndim_state=4, mapping=(0, 2), noise_covar=np.eye(2) * sigma * sigma
    )
    transition = CombinedLinearGaussianTransitionModel(
        [ConstantVelocity(0.01), ConstantVelocity(0.01)]
    )
    updater = PDAUpdater(measurement_model)
    hypothesiser = PDAHypothesiser(
        predictor=KalmanPredictor(transition),
        updater=updater,
        clutter_spatial_density=case["lambda"],
        prob_detect=case["p_detect"],
        prob_gate=case["gate_probability"],
    )
    associator = associator_class(hypothesiser=hypothesiser)
    tracks = []
    for t in case["tracks"]:
        m, p = to_stonesoup(t["mean"], t["cov"])
        tracks.append(Track([GaussianState(m, p, timestamp=EPOCH)]))
    detections = [
        Detection(StateVector(y), timestamp=EPOCH, measurement_model=measurement_model)
        for y in case["detections"]
    ]
    # A list, not a set: a set's order (by object hash) changes the order of
    # the sums from run to run, and so their last bits.
    hypotheses = associator.associate(tracks, detections, EPOCH)
    out = []
    for track in tracks:
        multi = hypotheses[track]
        beta, miss = [0.0] * len(detections), 0.0
        for h in multi:
            if h:
                index = next(k for k, d in enumerate(detections) if d is h.measurement)
                beta[index] = float(h.probability)
            else:
                miss = float(h.probability)
        updates = {}
        for name, gm in (("innovation", False), ("gm", True)):
            u = updater.update(multi, gm_method=gm)
            updates[name] = to_castaway(u.state_vector, u.covar)
        out.append((beta, miss, updates))
    return out


def compare(cases, method, associator_class, worst, mismatches):
    """Adds one method's differences to `worst`: the probabilities
    absolute (scale 1), the updates relative to the prior's deviations;
    `worst["<method> beta rel"]` the detection probabilities relative to
    castaway's, for information."""
    for case in cases:
        ours = case[method]["tracks"]
        theirs = stone_soup(case, associator_class)
        for t, (mine, (beta, miss, updates)) in enumerate(zip(ours, theirs)):
            where = f"case {case['seed']} track {t}"
            for m, (a, b) in enumerate(zip(beta, mine["beta"])):
                if (a == 0.0) != (b == 0.0):
                    mismatches.append(f"{method} {where} detection {m}: stonesoup {a}, castaway {b}")
                elif b != 0.0:
                    worst[f"{method} beta"].add(a, b, 1.0, f"{where} detection {m}")
                    worst[f"{method} beta rel"].add(a, b, abs(b), f"{where} detection {m}")
            worst[f"{method} beta_miss"].add(miss, mine["beta_miss"], 1.0, where)
            prior = case["tracks"][t]["cov"]
            sd = [math.sqrt(prior[i][i]) for i in range(4)]
            for name, (mean, cov) in updates.items():
                want = mine["updated"]
                for i in range(4):
                    worst[f"{method} mean ({name})"].add(mean[i], want["mean"][i], sd[i], where)
                    for j in range(4):
                        worst[f"{method} cov ({name})"].add(
                            cov[i][j], want["cov"][i][j], sd[i] * sd[j], where
                        )


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("cases", help="the JSON of examples/jpda-cases.rs")
    parser.add_argument("--tolerance", type=float, default=1e-9)
    args = parser.parse_args()
    try:
        with open(args.cases) as f:
            data = json.load(f)
        cases = data["cases"]
    except (OSError, ValueError, KeyError) as e:
        sys.stderr.write(f"jpda-stonesoup: cannot read the cases of {args.cases}: {e}\n")
        return 2
    if data.get("state_order") != ["x", "y", "vx", "vy"]:
        sys.stderr.write(f"jpda-stonesoup: {args.cases}: state_order must be [x, y, vx, vy]\n")
        return 2
    import importlib.metadata

    start = time.process_time()
    checked = [
        f"{m} {q}"
        for m in ("jpda", "pda")
        for q in ("beta", "beta_miss", "mean (innovation)", "cov (innovation)", "mean (gm)", "cov (gm)")
    ]
    worst = {n: Worst() for n in checked + ["jpda beta rel", "pda beta rel"]}
    mismatches = []
    compare(cases, "jpda", JPDA, worst, mismatches)
    compare(cases, "pda", PDA, worst, mismatches)
    n_tracks = sum(len(c["tracks"]) for c in cases)
    n_det = sum(len(c["detections"]) for c in cases)
    n_pairs = sum(1 for c in cases for t in c["jpda"]["tracks"] for b in t["beta"] if b > 0)
    shared = sum(
        1
        for c in cases
        if any(
            sum(1 for t in c["jpda"]["tracks"] if t["beta"][m] > 0) > 1
            for m in range(len(c["detections"]))
        )
    )
    hypotheses = sum(c["jpda"]["hypotheses"] for c in cases)
    # The JPDA marginals differ from the PDA weights where tracks share a
    # detection: the largest such difference shows the cases test the joint
    # enumeration, not PDA twice.
    joint_effect = max(
        (
            abs(a - b)
            for c in cases
            for tj, tp in zip(c["jpda"]["tracks"], c["pda"]["tracks"])
            for a, b in zip(tj["beta"] + [tj["beta_miss"]], tp["beta"] + [tp["beta_miss"]])
        ),
        default=0.0,
    )
    print(
        f"Stone Soup {importlib.metadata.version('stonesoup')} against castaway on "
        f"{len(cases)} cases ({n_tracks} tracks, {n_det} detections, {n_pairs} gated pairs; "
        f"{shared} cases with a detection in two or more gates; {hypotheses} JPDA joint hypotheses; "
        f"largest |JPDA - PDA| probability {joint_effect:.3f})"
    )
    print(f"{'quantity':<26} {'largest abs':>12} {'checked':>12}  where (checked)")
    for n in checked:
        w = worst[n]
        print(f"{n:<26} {w.abs:12.3e} {w.scaled:12.3e}  {w.where or '-'}")
    print("checked: probabilities absolute; means and covariances over the prior's deviations")
    for n in ("jpda beta rel", "pda beta rel"):
        w = worst[n]
        print(f"{n:<26} {'':>12} {w.scaled:12.3e}  {w.where or '-'}  (relative, not checked)")
    print(f"gate mismatches: {len(mismatches)}")
    for m in mismatches[:20]:
        print(f"  {m}")
    largest = max(worst[n].scaled for n in checked)
    ok = largest <= args.tolerance and not mismatches
    print(
        f"{'agree' if ok else 'DIFFER'}: largest difference {largest:.3e} "
        f"(tolerance {args.tolerance:g})"
    )
    sys.stderr.write(f"jpda-stonesoup: {time.process_time() - start:.1f} s CPU\n")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
