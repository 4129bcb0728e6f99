#!/usr/bin/env python3
"""Tables of the clutter study (issue 24, results/clutter/README.md).

    python3 scripts/clutter-study.py FOLDER

FOLDER holds the sweep folders grid (experiments/clutter.toml), headline
(experiments/clutter-headline.toml) and none (experiments/clutter-none.toml),
as scripts/regenerate-results.sh clutter writes them. Writes
FOLDER/summary.md. Standard library only.

Every comparison is paired mission for mission: the experiments share the
master seed, so the same (castaways, agents, seed index) flies the same
castaways, sea, cue and detections in every variant. Intervals are 95 %
percentile bootstraps over the pairs (10,000 resamples, a fixed seed, so the
file is the same at every run):

- avg tr(P): the geometric mean of the per-mission ratio irf / known;
- identity switches: the ratio of the mean switches irf / known;
- losses: the share of missions ending with a castaway lost, by label
  (`lost_final`, a swap counts) and whatever the label
  (`lost_final_unlabelled`: no confident track within 10 m), with the exact
  (Clopper-Pearson) 95 % upper bound;
- CPU: the total `cpu_s` of timing.csv over the variant's missions against
  the same missions of `none` (known identities, no clutter).
"""

import csv
import math
import random
import sys
from pathlib import Path

RESAMPLES = 10_000
SEED = 24


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def fields(rs):
    """The varied scenario fields of a sweep's rows (its columns before the seed)."""
    return [k for k in rs[0] if k.startswith(("detection.", "estimator.", "planning."))]


def mission_key(r):
    return (int(r["castaways"]), int(r["agents"]), int(r["seed_index"]))


def variant_key(r, fs):
    return tuple(r[f] for f in fs)


def bootstrap(pairs, stat):
    """Percentile interval of stat over resamples of pairs (fixed seed)."""
    rng = random.Random(SEED)
    n = len(pairs)
    draws = [stat([pairs[rng.randrange(n)] for _ in range(n)]) for _ in range(RESAMPLES)]
    # A resample whose statistic is undefined (a ratio over zero switches) is
    # dropped; the interval is over the rest.
    values = sorted(v for v in draws if math.isfinite(v))
    if not values:
        return float("nan"), float("nan")
    m = len(values)
    return values[int(0.025 * m)], values[min(int(0.975 * m), m - 1)]


def geo_ratio(pairs):
    return math.exp(sum(math.log(b / a) for a, b in pairs) / len(pairs))


def mean_ratio(pairs):
    a = sum(p[0] for p in pairs)
    b = sum(p[1] for p in pairs)
    return b / a if a > 0 else float("nan")


def clopper_pearson_upper(k, n, level=0.95):
    """Exact one-sided upper bound of a binomial share, by bisection."""
    if k >= n:
        return 1.0
    alpha = 1.0 - level

    def cdf(p):
        return sum(math.comb(n, i) * p**i * (1 - p) ** (n - i) for i in range(k + 1))

    lo, hi = k / n, 1.0
    for _ in range(100):
        mid = (lo + hi) / 2
        if cdf(mid) > alpha:
            lo = mid
        else:
            hi = mid
    return hi


def sig(x, digits=4):
    if x != x:
        return "–"
    if x == 0:
        return "0"
    return f"{x:.{max(digits - 1 - int(math.floor(math.log10(abs(x)))), 0)}f}"


def pct(k, n):
    return f"{k} of {n} ({100 * k / n:.1f} %, ≤ {100 * clopper_pearson_upper(k, n):.1f} %)"


def losses_table(rs, fs, title):
    lines = [f"### {title}", ""]
    header = fs + ["missions", "lost by label", "lost whatever the label", "identity switches (mean [95 %])", "track re-initiations (mean)", "avg tr(P) (mean)", "RMSE (m, median)"]
    lines.append("| " + " | ".join(f"`{h}`" if h in fs else h for h in header) + " |")
    lines.append("|" + "---|" * len(header))
    by = {}
    for r in rs:
        by.setdefault(variant_key(r, fs), []).append(r)
    for v, group in sorted(by.items()):
        n = len(group)
        sw = [float(r["identity_switches"]) for r in group]
        lo, hi = bootstrap([(x,) for x in sw], lambda p: sum(x[0] for x in p) / len(p))
        rmse = sorted(float(r["rmse"]) for r in group)
        lines.append(
            "| "
            + " | ".join(
                list(v)
                + [
                    str(n),
                    pct(sum(int(r["lost_final"]) > 0 for r in group), n),
                    pct(sum(int(r["lost_final_unlabelled"]) > 0 for r in group), n),
                    f"{sig(sum(sw) / n)} [{sig(lo)}, {sig(hi)}]",
                    sig(sum(float(r["track_reinitiations"]) for r in group) / n),
                    sig(sum(float(r["avg_trace"]) for r in group) / n),
                    sig(rmse[len(rmse) // 2] if n % 2 else (rmse[n // 2 - 1] + rmse[n // 2]) / 2),
                ]
            )
            + " |"
        )
    return lines + [""]


def irf_table(rs, fs, title):
    """Paired irf / known per variant of the other fields."""
    others = [f for f in fs if f != "planning.objective"]
    by = {}
    for r in rs:
        by.setdefault(variant_key(r, others), {}).setdefault(r["planning.objective"], {})[mission_key(r)] = r
    header = others + ["pairs", "avg tr(P) irf / known (geometric mean [95 %])", "identity switches irf / known (ratio of means [95 %])", "lost whatever the label, known → irf"]
    lines = [f"### {title}", "", "| " + " | ".join(f"`{h}`" if h in others else h for h in header) + " |", "|" + "---|" * len(header)]
    verdicts = []
    for v, objectives in sorted(by.items()):
        known, irf = objectives.get("known", {}), objectives.get("irf", {})
        keys = sorted(set(known) & set(irf))
        if not keys:
            continue
        tr = [(float(known[k]["avg_trace"]), float(irf[k]["avg_trace"])) for k in keys]
        sw = [(float(known[k]["identity_switches"]), float(irf[k]["identity_switches"])) for k in keys]
        g = geo_ratio(tr)
        glo, ghi = bootstrap(tr, geo_ratio)
        s = mean_ratio(sw)
        slo, shi = bootstrap(sw, mean_ratio)
        lk = sum(int(known[k]["lost_final_unlabelled"]) > 0 for k in keys)
        li = sum(int(irf[k]["lost_final_unlabelled"]) > 0 for k in keys)
        lines.append("| " + " | ".join(list(v) + [str(len(keys)), f"{sig(g)} [{sig(glo)}, {sig(ghi)}]", f"{sig(s)} [{sig(slo)}, {sig(shi)}]", f"{lk} → {li}"]) + " |")
        verdicts.append((v, g, glo, ghi, s, slo, shi))
    return lines + [""], verdicts


def cpu_table(folder, name, none_cpu):
    t = rows(folder / "timing.csv")
    fs = fields(t)
    by = {}
    for r in t:
        by.setdefault(variant_key(r, fs), {})[mission_key(r)] = float(r["cpu_s"])
    header = fs + ["missions", "CPU s (total)", "CPU s without clutter (same missions)", "ratio"]
    lines = [f"### CPU time: {name}", "", "| " + " | ".join(f"`{h}`" if h in fs else h for h in header) + " |", "|" + "---|" * len(header)]
    total_c = total_n = 0.0
    for v, cpu in sorted(by.items()):
        keys = [k for k in cpu if k in none_cpu]
        c = sum(cpu[k] for k in keys)
        n = sum(none_cpu[k] for k in keys)
        total_c += c
        total_n += n
        lines.append("| " + " | ".join(list(v) + [str(len(keys)), sig(c), sig(n), f"{sig(c / n)}×" if n > 0 else "–"]) + " |")
    whole = total_c / total_n if total_n > 0 else float("nan")
    lines += ["", f"Whole sweep: {sig(total_c)} s of CPU against {sig(total_n)} s for the same missions without clutter once per variant: **{sig(whole)}×**.", ""]
    return lines, whole


def main():
    folder = Path(sys.argv[1])
    grid = rows(folder / "grid" / "runs.csv")
    headline = rows(folder / "headline" / "runs.csv")
    none_rows = rows(folder / "none" / "timing.csv")
    none_cpu = {mission_key(r): float(r["cpu_s"]) for r in none_rows}
    out = ["# Clutter study: summary", "", "Written by `scripts/clutter-study.py` from the sweep folders beside it (results/clutter/README.md).", ""]

    out += ["## Headline: JPDA, 10⁻³ per m², C ∈ {3, 4, 5}, N ∈ {2, 3}", ""]
    hf = fields(headline)
    out += losses_table(headline, hf, "Losses and identity switches per objective")
    lines, verdicts = irf_table(headline, hf, "irf against known, paired")
    out += lines
    by_cell = {}
    for r in headline:
        by_cell.setdefault((int(r["castaways"]), int(r["agents"])), []).append(r)
    out += ["### Per cell (irf)", "", "| C | N | missions | lost by label | lost whatever the label | identity switches (mean [95 %]) |", "|---|---|---|---|---|---|"]
    for (c, n), group in sorted(by_cell.items()):
        g = [r for r in group if r["planning.objective"] == "irf"]
        sw = [float(r["identity_switches"]) for r in g]
        lo, hi = bootstrap([(x,) for x in sw], lambda p: sum(x[0] for x in p) / len(p))
        out.append(f"| {c} | {n} | {len(g)} | {pct(sum(int(r['lost_final']) > 0 for r in g), len(g))} | {pct(sum(int(r['lost_final_unlabelled']) > 0 for r in g), len(g))} | {sig(sum(sw) / len(sw))} [{sig(lo)}, {sig(hi)}] |")
    out.append("")

    out += ["## Grid: clutter density × association × objective, C ∈ {3, 5}, N ∈ {1, 2, 3}", ""]
    gf = fields(grid)
    out += losses_table(grid, gf, "Losses and identity switches per variant")
    lines, _ = irf_table(grid, gf, "irf against known, paired, per density and association")
    out += lines

    out += ["## CPU time against the same missions without clutter", ""]
    lines, whole_grid = cpu_table(folder / "grid", "grid", none_cpu)
    out += lines
    lines, whole_head = cpu_table(folder / "headline", "headline", none_cpu)
    out += lines

    (folder / "summary.md").write_text("\n".join(out))
    for v, g, glo, ghi, s, slo, shi in verdicts:
        print("headline", v, f"avg tr irf/known {g:.4f} [{glo:.4f}, {ghi:.4f}]", f"switches {s:.3f} [{slo:.3f}, {shi:.3f}]")
    print(f"cpu ratio grid {whole_grid:.2f}x headline {whole_head:.2f}x")


if __name__ == "__main__":
    main()
