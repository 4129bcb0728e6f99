#!/usr/bin/env bash
# Regenerates the committed results under results/ at the current commit, with
# the commands written in each folder's README. Refuses to run on a tree with
# uncommitted changes: a committed result must come from one commit (its
# manifest records the code fingerprint, its report the commit).
#
#   scripts/regenerate-results.sh [paper|paper-robust|solve|all]   (default: all)
#
# paper and paper-robust take a few minutes each on 2 cores, solve about 6 (the
# MILP backends need the cbc and highs features: see .ci/run for the packages).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

if [ -n "$(git status --porcelain 2>/dev/null)" ] || ! git rev-parse HEAD >/dev/null 2>&1; then
    echo "regenerate-results: the tree is not a clean git checkout; commit or stash your changes first" >&2
    exit 2
fi
what="${1:-all}"
case "$what" in paper | paper-robust | solve | all) ;; *)
    echo "usage: scripts/regenerate-results.sh [paper|paper-robust|solve|all]" >&2
    exit 2 ;;
esac

cargo build --release --all-features --quiet
castaway=target/release/castaway
jobs="$(nproc 2>/dev/null || echo 2)"

study() { # study EXPERIMENT FOLDER SHOWCASE
    # --rerun: rows of another build are discarded, never mixed with these.
    "$castaway" sweep "$1" --out "$2" --jobs "$jobs" --rerun
    rm -rf "$2/showcase"
    "$castaway" run "$3" --solver bnb --out "$2/showcase"
}

if [ "$what" = paper ] || [ "$what" = all ]; then
    study experiments/paper.toml results/paper scenarios/paper-showcase.toml
fi
if [ "$what" = paper-robust ] || [ "$what" = all ]; then
    study experiments/paper-robust.toml results/paper-robust scenarios/paper-showcase-robust.toml
fi
if [ "$what" = solve ] || [ "$what" = all ]; then
    for k in 3 5; do
        rm -rf "results/solve/k$k"
        "$castaway" solve --instances scenarios/instances --horizon "$k" \
            --solvers exhaustive,bnb,greedy,centroid,milp-microlp,milp-cbc,milp-highs,bnb-continuous \
            --out "results/solve/k$k"
    done
fi
echo "regenerated ($what) at $(git rev-parse --short HEAD); review with git status, then commit"
