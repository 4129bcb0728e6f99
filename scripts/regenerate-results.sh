#!/usr/bin/env bash
# Regenerates the committed results under results/ at the current commit, with
# the commands written in each folder's README. Refuses to run on a tree with
# uncommitted changes: a committed result must come from one commit (its
# manifest records the code fingerprint, its report the commit).
#
#   scripts/regenerate-results.sh [paper|paper-robust|solve|budget|faults|deadline|lattice|all|external|forecast|clutter]   (default: all)
#
# paper and paper-robust take a few minutes each on 2 cores, solve about 6 (the
# MILP backends need the cbc and highs features: see .ci/run for the packages),
# budget about 3, faults and deadline about 1 each, lattice one or two. external (not in
# all: it needs a python3 with stonesoup first on PATH, docs/EXTERNAL-PLANNERS.md) compares
# bnb, greedy and the Stone Soup planner on the showcase, literal and robust.
# forecast (not in all; about 10 minutes of CPU with --jobs 1) is the study of the
# drift-aware filter under forecast error (results/forecast/README.md); it needs python3.
# clutter (not in all; about 40 minutes of CPU) is the study of sea clutter and data
# association (results/clutter/README.md); it needs python3.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

if [ -n "$(git status --porcelain 2>/dev/null)" ] || ! git rev-parse HEAD >/dev/null 2>&1; then
    echo "regenerate-results: the tree is not a clean git checkout; commit or stash your changes first" >&2
    exit 2
fi
what="${1:-all}"
case "$what" in paper | paper-robust | solve | budget | faults | deadline | lattice | all | external | forecast | clutter) ;; *)
    echo "usage: scripts/regenerate-results.sh [paper|paper-robust|solve|budget|faults|deadline|lattice|all|external|forecast|clutter]" >&2
    exit 2 ;;
esac

if [ "$what" = forecast ] || [ "$what" = clutter ]; then
    cargo build --release --quiet # the study uses no optional backend
else
    cargo build --release --all-features --quiet
fi
castaway=target/release/castaway
jobs="$(nproc 2>/dev/null || echo 2)"

# Each result is made in a temporary folder while the tree is still clean (so
# the report's environment names the commit without "uncommitted changes"),
# then moved in place beside the folder's README.md.
stage="$(mktemp -d)"
trap 'rm -rf "$stage"' EXIT
# Installs are deferred until every study has run, so that the tree stays
# clean while any report records its environment.
installs=()
install_result() { # install_result STAGED FOLDER
    installs+=("$1" "$2")
}
install_all() {
    local i
    for ((i = 0; i < ${#installs[@]}; i += 2)); do
        mkdir -p "${installs[i + 1]}"
        find "${installs[i + 1]}" -mindepth 1 -maxdepth 1 ! -name README.md -exec rm -rf {} +
        cp -R "${installs[i]}"/. "${installs[i + 1]}"/
    done
}

# Copies the "By horizon" and "Paired ratios" tables of results/solve/k<K>/report.md
# into results/solve/README.md, between its `<!-- headline k<K> -->` markers.
refresh_solve_headlines() {
    local readme=results/solve/README.md k report tables
    for k in 3 5; do
        report="results/solve/k$k/report.md"
        [ -f "$report" ] && grep -q "<!-- headline k$k begin -->" "$readme" || continue
        tables="$(mktemp)"
        awk '/^## / { keep = ($0 ~ /^## By horizon/ || $0 ~ /^## Paired ratios against/); if (keep && printed) print ""; next }
             keep && /^\|/ { print; printed = 1 }' "$report" >"$tables"
        awk -v begin="<!-- headline k$k begin -->" -v end="<!-- headline k$k end -->" -v tables="$tables" '
            $0 == begin { print; while ((getline line < tables) > 0) print line; skip = 1; next }
            $0 == end { skip = 0 }
            !skip { print }' "$readme" >"$readme.tmp"
        mv "$readme.tmp" "$readme"
        rm -f "$tables"
    done
}

study() { # study EXPERIMENT FOLDER SHOWCASE
    local s="$stage/$(basename "$2")"
    "$castaway" sweep "$1" --out "$s" --jobs "$jobs"
    "$castaway" run "$3" --solver bnb --out "$s/showcase"
    install_result "$s" "$2"
}

if [ "$what" = paper ] || [ "$what" = all ]; then
    study experiments/paper.toml results/paper scenarios/paper-showcase.toml
fi
if [ "$what" = paper-robust ] || [ "$what" = all ]; then
    study experiments/paper-robust.toml results/paper-robust scenarios/paper-showcase-robust.toml
fi
if [ "$what" = solve ] || [ "$what" = all ]; then
    for k in 3 5; do
        "$castaway" solve --instances scenarios/instances --horizon "$k" \
            --solvers exhaustive,bnb,greedy,centroid,milp-microlp,milp-cbc,milp-highs,bnb-continuous \
            --out "$stage/k$k"
        install_result "$stage/k$k" "results/solve/k$k"
    done
fi
if [ "$what" = budget ] || [ "$what" = all ]; then
    # The gap-versus-budget study (results/budget/README.md): work budgets, so
    # the figures do not depend on the machine or on --jobs.
    "$castaway" solve --instances scenarios/instances --horizon 3 \
        --solvers exhaustive,bnb,greedy,mcts,centroid,milp-microlp \
        --budgets 10,30,100,300,1000,3000,10%,unlimited --jobs "$jobs" --out "$stage/budget-k3"
    install_result "$stage/budget-k3" results/budget/k3
    "$castaway" solve --instances scenarios/instances --horizon 5 \
        --solvers exhaustive,bnb,greedy,mcts,centroid \
        --budgets 30,100,300,1000,3000,10000,30000,100000,10%,unlimited --jobs "$jobs" --out "$stage/budget-k5"
    install_result "$stage/budget-k5" results/budget/k5
fi
if [ "$what" = faults ] || [ "$what" = all ]; then
    # Tracking with and without faults on the same seeds (results/faults/README.md).
    "$castaway" run scenarios/faults/paper-showcase-robust-dropout.toml --solver bnb --out "$stage/faults/showcase"
    "$castaway" compare --scenarios scenarios/paper-showcase-robust.toml,scenarios/faults/ \
        --solvers bnb,mcts,greedy --seeds 0..10 --jobs "$jobs" --out "$stage/faults/compare"
    install_result "$stage/faults" results/faults
fi
if [ "$what" = deadline ] || [ "$what" = all ]; then
    # The closed loop under a per-step work budget (results/deadline/README.md).
    for s in bnb mcts greedy; do
        "$castaway" sweep "experiments/deadline-$s.toml" --out "$stage/deadline/$s" --jobs "$jobs"
    done
    install_result "$stage/deadline" results/deadline
fi
if [ "$what" = lattice ] || [ "$what" = all ]; then
    "$castaway" compare \
        --scenarios scenarios/paper-showcase.toml,experiments/lattice/paper-showcase-robust-mean.toml \
        --solvers bnb,bnb-5,bnb-continuous-loop --seeds 1..=50 --steps 300 \
        --out "$stage/lattice" --jobs "$jobs"
    install_result "$stage/lattice" results/lattice
fi
if [ "$what" = external ]; then
    # bnb, greedy and the Stone Soup planner (an external planner) on the showcase.
    python3 -c "import stonesoup" 2>/dev/null ||
        { echo "regenerate-results: external needs a python3 with stonesoup first on PATH" >&2; exit 2; }
    "$castaway" compare --scenarios scenarios/paper-showcase.toml,scenarios/paper-showcase-robust.toml \
        --solvers bnb,greedy,external-stonesoup-py --seeds 0..10 --jobs "$jobs" --out "$stage/external/showcase"
    install_result "$stage/external" results/external
fi
if [ "$what" = forecast ]; then
    # The drift-aware filter under forecast error (results/forecast/README.md):
    # one thread (the rows do not depend on it), then the tables of summary.md.
    f="$stage/forecast"
    for e in grid grid-damped grid-realistic sweep-amplitude sweep-direction sweep-current sweep-waves sweep-extra; do
        "$castaway" sweep "experiments/forecast/$e.toml" --out "$f/$e" --jobs 1
    done
    "$castaway" compare --scenarios scenarios/replayed-drifters-robust.toml,experiments/forecast/replay-drift-aware.toml,experiments/forecast/replay-drift-aware-damped.toml,experiments/forecast/replay-drift-aware-stated.toml \
        --solvers bnb --seeds 0..50 --jobs 1 --out "$f/replay"
    "$castaway" run scenarios/paper-showcase-robust.toml --solver bnb --out "$f/showcase-random-walk"
    "$castaway" run experiments/forecast/showcase-drift-aware.toml --solver bnb --out "$f/showcase-drift-aware"
    "$castaway" run experiments/forecast/showcase-drift-aware-realistic.toml --solver bnb --out "$f/showcase-drift-aware-realistic"
    "$castaway" run experiments/forecast/showcase-drift-aware-realistic-damped.toml --solver bnb --out "$f/showcase-drift-aware-realistic-damped"
    python3 scripts/forecast-study.py "$f"
    install_result "$f" results/forecast
fi
if [ "$what" = clutter ]; then
    # Sea clutter and data association (results/clutter/README.md): the grid, the
    # headline and their missions without clutter, then the tables of summary.md.
    f="$stage/clutter"
    for e in clutter clutter-headline clutter-none; do
        "$castaway" sweep "experiments/$e.toml" --out "$f/${e#clutter-}" --jobs "$jobs"
    done
    mv "$f/clutter" "$f/grid"
    python3 scripts/clutter-study.py "$f"
    install_result "$f" results/clutter/study
fi
install_all
refresh_solve_headlines
# Each installed result's README names the commit it was made at.
commit="$(git rev-parse --short HEAD)"
# (results/solve/k3's README is results/solve/README.md: the folder's own or its parent's.)
for ((i = 1; i < ${#installs[@]}; i += 2)); do
    for readme in "${installs[i]}/README.md" "$(dirname "${installs[i]}")/README.md"; do
        if [ -f "$readme" ] && [ "$readme" != results/README.md ]; then
            sed -i -E "s/([Mm]ade at commit )\`[0-9a-f]{7,40}\`/\1\`$commit\`/g" "$readme"
        fi
    done
done
echo "regenerated ($what) at $(git rev-parse --short HEAD); review with git status, then commit"
