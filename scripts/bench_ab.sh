#!/usr/bin/env bash
# Before/after benchmarks in one run: the criterion bench BENCH of the
# working tree and of git revision REV, built with the same flags and run
# in turn, ROUNDS times each (this machine's speed drifts by 15% or more
# over minutes, so only runs alternated like this compare). Prints every
# benchmark's median per round and build, and keeps criterion's full output
# in target/bench-ab/log.
#
#   scripts/bench_ab.sh REV ROUNDS BENCH [FILTER]
#   scripts/bench_ab.sh HEAD~1 3 poincare_step step_table2
#   scripts/bench_ab.sh 6733371 3 sweep sweep_fixed_points
#
# BENCH is one of poincare_step and walk (fmch-model), fixed_point (fmch-poincare),
# sweep and basin (fmch-sweep); FILTER is criterion's name filter. REV is
# checked out as a git worktree under target/bench-ab/ and built into its
# own target folder there (the first build of a revision takes minutes;
# later runs reuse it). The build flags are CI's (no LTO, 16 codegen units),
# as the README's Speed numbers are; set BENCH_AB_CI_FLAGS=0 for the
# workspace's own release profile. `git worktree remove --force
# target/bench-ab/wt-<rev>` (or `git worktree prune` after deleting target/)
# drops a revision's checkout.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)

usage() { echo "usage: scripts/bench_ab.sh REV ROUNDS BENCH [FILTER]" >&2; exit 2; }
[ $# -ge 3 ] || usage
rev=$1 rounds=$2 bench=$3 filter=${4:-}
case $rounds in ''|*[!0-9]*) echo "ROUNDS must be a whole number >= 1, got '$rounds'" >&2; exit 2 ;; esac
[ "$rounds" -ge 1 ] || { echo "ROUNDS must be >= 1, got $rounds" >&2; exit 2; }
case $bench in
  poincare_step|walk) pkg=fmch-model ;;
  fixed_point) pkg=fmch-poincare ;;
  sweep|basin) pkg=fmch-sweep ;;
  *) echo "BENCH must be one of poincare_step, walk, fixed_point, sweep, basin; got '$bench'" >&2; exit 2 ;;
esac
sha=$(git rev-parse --verify --quiet "$rev^{commit}") || { echo "REV '$rev' is not a commit here" >&2; exit 2; }
short=${sha:0:7}

if [ "${BENCH_AB_CI_FLAGS:-1}" != 0 ]; then
  export CARGO_PROFILE_RELEASE_LTO=off CARGO_PROFILE_RELEASE_CODEGEN_UNITS=16
fi
ab="$root/target/bench-ab"
mkdir -p "$ab"
wt="$ab/wt-$short"
if [ ! -d "$wt" ]; then
  git worktree add --detach "$wt" "$sha" >/dev/null
fi

# Builds the bench of the tree in $1 into the target folder $2 and prints
# the executable's path as cargo gives it (relative to $1 when $2 is inside
# it).
build() {
  (cd "$1" && CARGO_TARGET_DIR="$2" cargo bench -p "$pkg" --bench "$bench" --no-run 2>&1) | tee -a "$ab/build.log" |
    sed -n 's/^ *Executable .*(\(.*\))$/\1/p' | tail -n 1
}
: >"$ab/build.log"
echo "building $bench of $short ..." >&2
bin_rev=$(build "$wt" "$ab/target-$short") || true   # checked below, with the log
echo "building $bench of the working tree ..." >&2
bin_now=$(build "$root" "${CARGO_TARGET_DIR:-$root/target}") || true
case $bin_rev in ''|/*) ;; *) bin_rev="$wt/$bin_rev" ;; esac
case $bin_now in ''|/*) ;; *) bin_now="$root/$bin_now" ;; esac
[ -x "$bin_rev" ] && [ -x "$bin_now" ] || { tail -n 30 "$ab/build.log" >&2; echo "a build failed (cargo's output: $ab/build.log)" >&2; exit 1; }

log="$ab/log"
: >"$log"
# One criterion run; prints "name<TAB>median with unit" per benchmark.
run() {
  local side=$1 bin=$2
  # Separate criterion folders: no "change" against the other build.
  CRITERION_HOME="$ab/criterion-$side" "$bin" --bench ${filter:+"$filter"} >"$ab/run.out" 2>&1 || {
    cat "$ab/run.out" >&2; exit 1
  }
  cat "$ab/run.out" >>"$log"
  awk '
    # After a rerun criterion prints "change: [...]" on one line, or, for a
    # bench with a throughput, "change:" alone and then its own "time:"
    # and "thrpt:" lines, which are not medians.
    /change:/ { change = ($0 !~ /\[/); next }
    /time:/ && change { change = 0; next }
    /time:/ {
      line = $0
      name = prev
      if (index(line, "time:") > 1 && line !~ /^ +time:/) { name = substr(line, 1, index(line, "time:") - 1) }
      gsub(/^ +| +$/, "", name)
      sub(/.*\[/, "", line); split(line, v, " ")
      printf "%s\t%s %s\n", name, v[3], v[4]
    }
    { if ($0 !~ /^ *$/ && $0 !~ /time:|thrpt:|change:|Warning|Benchmarking|Found|outlier|mild|severe|Performance|No change|Change within|improved|regressed/) prev = $0 }
  ' "$ab/run.out"
}

echo "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), $(nproc) cpus; $(date -u '+%Y-%m-%d %H:%M UTC')"
echo "bench $bench${filter:+ (filter $filter)}: $short against the working tree ($(git rev-parse --short HEAD)$(git diff --quiet HEAD -- . ':!target' || echo ', with changes'))"
for r in $(seq 1 "$rounds"); do
  run "$short" "$bin_rev" | sed "s/^/round $r  $short  /"
  run now "$bin_now" | sed "s/^/round $r  now      /"
done
echo "criterion's full output: $log"
