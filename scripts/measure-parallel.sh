#!/usr/bin/env bash
# Measures the parallel speed-up of `castaway sweep` or `castaway compare`:
# the same missions run with 1 job and with N jobs (the machine's cores),
# alternately, ROUNDS rounds each, each into a fresh folder. Per run it prints the
# missions, the elapsed wall time, the missions per second, the sum of the
# missions' thread CPU times (`cpu_s` of timing.csv) and the process CPU time
# (user + sys); then the speed-up, the ratio of the median missions per second
# with N jobs to that with 1 job.
#
#   scripts/measure-parallel.sh [ROUNDS [CASTAWAY ARGUMENTS...]]
#   default: 2 sweep experiments/paper.toml --seeds 0..15
#   e.g.:    scripts/measure-parallel.sh 2 compare --scenarios scenarios --solvers bnb,greedy --seeds 0..2
#
# The speed-up is only meaningful on a quiet machine: the script prints the
# load average before and after each run. CPU per mission is the check that
# the parallel run did the same work: it should agree between 1 and N jobs.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
rounds="${1:-2}"
shift || true
if [ "$#" -eq 0 ]; then
    set -- sweep experiments/paper.toml --seeds 0..15
fi
jobs="$(nproc 2>/dev/null || echo 2)"
cargo build --release --quiet
castaway=target/release/castaway
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

declare -A rates
for ((r = 1; r <= rounds; r++)); do
    for j in 1 "$jobs"; do
        out="$work/r$r-j$j"
        load_before="$(cut -d' ' -f1 /proc/loadavg 2>/dev/null || echo '?')"
        start="$(date +%s.%N)"
        /usr/bin/time -f "%U %S" -o "$work/time" "$castaway" "$@" --jobs "$j" --out "$out" >/dev/null
        end="$(date +%s.%N)"
        load_after="$(cut -d' ' -f1 /proc/loadavg 2>/dev/null || echo '?')"
        read -r user sys <"$work/time"
        line="$(awk -F, -v s="$start" -v e="$end" -v u="$user" -v y="$sys" '
            NR == 1 { for (i = 1; i <= NF; i++) if ($i == "cpu_s") c = i; next }
            { n++; cpu += $c }
            END { w = e - s; printf "%d %.3f %.3f %.3f %.3f", n, w, n / w, cpu, u + y }' "$out/timing.csv")"
        read -r missions wall rate cpu proc <<<"$line"
        rates[$j]+="$rate "
        printf 'round %d, %d job(s): %d missions in %.2f s = %.2f missions/s; mission CPU %.2f s (%.2f ms per mission), process CPU %.2f s; load %s -> %s\n' \
            "$r" "$j" "$missions" "$wall" "$rate" "$cpu" "$(awk -v c="$cpu" -v n="$missions" 'BEGIN { print 1000 * c / n }')" \
            "$proc" "$load_before" "$load_after"
    done
done
median() { tr ' ' '\n' | grep -v '^$' | sort -g | awk '{ a[NR] = $1 } END { print (NR % 2) ? a[(NR + 1) / 2] : (a[NR / 2] + a[NR / 2 + 1]) / 2 }'; }
one="$(median <<<"${rates[1]}")"
many="$(median <<<"${rates[$jobs]}")"
awk -v a="$one" -v b="$many" -v j="$jobs" 'BEGIN { printf "speed-up with %d jobs: %.2f / %.2f missions/s = %.2fx\n", j, b, a, b / a }'
