#!/usr/bin/env bash
# Runs every benchmark and writes BENCHMARKS.md: each figure, how it was
# measured, and the target it is judged by. Usage: scripts/benchmarks.sh
# (about seven minutes on a 2-core machine: the realtime lateness runs 60 s,
# the serve lateness six grasp-and-lifts).
set -euo pipefail
cd "$(dirname "$0")/.."
out=BENCHMARKS.md
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

cargo build --release --workspace --features eima-runtime/zenoh --quiet
# (With the feature the release build has, so that the benches do not
# rebuild `eima` without it: `scripts/serve_lateness.py` needs its Zenoh node.)
bench() { cargo bench -p eima-runtime --features zenoh --bench "$1" -- "${@:2}" 2>/dev/null | tee "$tmp/$1.txt" >/dev/null; }
bench plugin_call
bench action_parse
bench exec_tick
bench platform_speed
bench realtime_lateness

eima=./target/release/eima
# The Python clients of scripts/serve_lateness.py (Foxglove's protocol over
# websockets, Zenoh's binding): the tests' pinned packages, in target/.
py=target/bench-python
if ! cmp -s runtime/tests/python-requirements.txt "$py/.requirements"; then
    rm -rf "$py"
    python3 -m pip install --quiet --disable-pip-version-check --no-input --no-deps --only-binary :all: \
        --target "$py" -r runtime/tests/python-requirements.txt
    cp runtime/tests/python-requirements.txt "$py/.requirements"
fi
median() { sort -n | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
load_ms() {
    for _ in 1 2 3 4 5 6 7; do
        s=$(date +%s%N); "$eima" plugins --manifest "$1" >/dev/null; e=$(date +%s%N)
        echo $(( (e - s) / 1000 ))
    done | median
}
# The run loop's instructions per simulated second: a whole `eima run`
# minus an identical `eima translate` (the start-up: loading the bundles,
# parsing and translating the action), over the run's simulated time.
loop_instructions() {
    command -v valgrind >/dev/null || { echo "valgrind not installed"; return; }
    count() { valgrind --tool=callgrind --callgrind-out-file=/dev/null "$@" 2>&1 >/dev/null | sed -n 's/.*Collected : \([0-9]*\).*/\1/p'; }
    local run tr sim
    run=$(count "$eima" run --manifest "$1" actions/pick_and_place.xml --scenario scenarios/bottle.toml)
    tr=$(count "$eima" translate --manifest "$1" actions/pick_and_place.xml)
    sim=$("$eima" run --manifest "$1" actions/pick_and_place.xml --scenario scenarios/bottle.toml --json \
        | python3 -c 'import json, sys; print(json.load(sys.stdin)["sim_time_s"])')
    awk -v r="$run" -v t="$tr" -v s="$sim" 'BEGIN { printf "%.4f", (r - t) / s / 1e6 }' > "$tmp/ips-$(basename "$1" .toml)"
    awk -v r="$run" -v t="$tr" -v s="$sim" 'BEGIN {
        printf "%.1f M instructions in all; the run loop **%.2f M per simulated second** ((%.1f M − %.1f M of an identical `eima translate`) / %.3f s)", r / 1e6, (r - t) / s / 1e6, r / 1e6, t / 1e6, s }'
}
# This run's figure of a platform against round 1's ($2, M per simulated second).
against_round_1() {
    [ -f "$tmp/ips-$1" ] || { echo "not measured"; return; }
    awk -v now="$(cat "$tmp/ips-$1")" -v r1="$2" 'BEGIN { printf "%.2f M against %.2f M: %.2f of round 1 (goal 0.50)", now, r1, now / r1 }'
}
# `eima sweep`'s runs per second, over a fixed 3-platform grid (96
# runs), median of 3 sweeps: $1 jobs, $2 workers.
sweep_rate() {
    for _ in 1 2 3; do
        "$eima" sweep --manifest manifests/melfa_rv3sb_pg70.toml --manifest manifests/pa10_barrett_jr3.toml \
            --manifest manifests/franka_panda.toml actions/pick_and_place.xml --scenario scenarios/bottle.toml \
            --vary mass=0.25..4:8 --vary friction=0.3..1.2:4 --jobs "$1" --workers "$2" -o "$tmp/sweep" \
            | sed -n 's/.*(\([0-9.]*\) runs\/s).*/\1/p'
    done | median
}
peak_kb() {
    /usr/bin/time -f %M "$eima" run --manifest "$1" actions/pick_and_place.xml --scenario scenarios/bottle.toml 2>&1 >/dev/null | tail -1
}

{
    echo "# Benchmarks"
    echo
    echo "Produced by \`scripts/benchmarks.sh\` on $(date -u +%Y-%m-%d), $(nproc) cores ($(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ *//')), $(uname -sr); rustc $(rustc --version | cut -d' ' -f2)."
    echo "Every figure is a median of repeated runs in one session; ratios are against a baseline measured in the same run."
    echo "On a shared VM the figures move between sessions (the plugin-call ratio has measured 1.07 and 2.1 minutes apart): compare runs of this script, not single numbers."
    echo
    echo "## Plugin call vs static call"
    echo "One controller step called statically, through its ABI shim in-process, and through the dlopen'ed bundle (\`cargo bench -p eima-runtime --bench plugin_call\`, criterion)."
    echo '```'; grep -A3 "plugin_call summary" "$tmp/plugin_call.txt" || true; echo '```'
    echo
    echo "## Runtime overhead per tick, sensor channel latency"
    echo "A lockstep tick of pick-and-place on the test platform (light physics), and the lock-free channel's publish → read (\`--bench exec_tick\`)."
    echo '```'; grep -E "lockstep tick|channel" "$tmp/exec_tick.txt" || true; echo '```'
    echo
    echo "## Parse + validate + translate"
    echo "Generated actions of 1,000 and 10,000 states (\`--bench action_parse\`, criterion)."
    echo '```'; sed -n '/action_parse summary/,$p' "$tmp/action_parse.txt" || true; echo '```'
    echo
    echo "## Lockstep simulation speed"
    echo "The ~14 s pick-and-place with the bottle: simulated time over the run loop's wall time, and over the whole \`eima run\` process (\`--bench platform_speed\`). Target: the run loop ≥ 500× real time."
    echo '```'; grep -E "real time" "$tmp/platform_speed.txt" || true; echo '```'
    echo "Both figures come from the same \`eima -v run\` process: the run loop as the process times it (its log line), and the process from exec to exit. The speed in × real time is the machine's as much as the code's: on this VM it has moved by more than 2× between sessions for the same code. The two platforms' ratio in one run is the figure to compare across runs."
    echo
    echo "The figure of record, in instructions (\`valgrind --tool=callgrind\`), which repeat exactly on any x86-64 machine for the same build: the whole \`eima run\`, and its run loop per simulated second (the whole run minus an identical \`eima translate\`, over the simulated time):"
    echo
    for m in manifests/melfa_rv3sb_pg70.toml manifests/pa10_barrett_jr3.toml manifests/franka_panda.toml; do
        echo "- \`$m\`: $(loop_instructions "$m")"
    done
    echo
    echo "Round 1 (ed57b17, measured the same way; the Panda did not exist), and the goal of issue 20, half of it:"
    echo
    echo "- Melfa: $(against_round_1 melfa_rv3sb_pg70 11.57)"
    echo "- PA-10: $(against_round_1 pa10_barrett_jr3 14.70)"
    echo
    echo "What runs at which rate (each sim's module docs): the arms every tick, their twists resolved through the damped least squares of their servo cycles (Melfa 7.1 ms, PA-10 2 ms, Panda 1 ms); the Melfa's gripper and world, and the PA-10's hand and world, every 4 ticks; the JR3 and the Panda's external wrench every tick."
    echo
    echo "## \`eima sweep\` on every core"
    echo "A 96-run sweep (three platforms × 8 masses × 4 frictions, pick-and-place), median of 3, all in this run of the script. Goal: at least 90 % parallel efficiency on $(nproc) cores."
    echo
    one=$(sweep_rate 1 threads); all=$(sweep_rate "$(nproc)" threads); procs=$(sweep_rate "$(nproc)" processes)
    awk -v one="$one" -v all="$all" -v procs="$procs" -v n="$(nproc)" 'BEGIN {
        printf "- threads, 1 job: %.2f runs/s\n- threads, %d jobs: %.2f runs/s: **%.0f %% parallel efficiency** (%.2f× one job)\n- processes (`eima run` each), %d jobs: %.2f runs/s (%.2f× threads)\n",
            one, n, all, 100 * all / (n * one), all / one, n, procs, procs / all }'
    echo
    echo "## Realtime lateness at 1 kHz over 60 s"
    echo "Pick-and-place looped on the test platform at 1 kHz wall-clock (\`--bench realtime_lateness\`). Target: p99 ≤ 50 µs."
    echo '```'; grep -vE "^\s*$|Running|Finished|Compiling" "$tmp/realtime_lateness.txt" | tail -8 || true; echo '```'
    echo
    PYTHONPATH="$py" python3 -s scripts/serve_lateness.py "$eima" 3
    echo
    echo "On a 2-core machine the two Python clients, the encoder, Zenoh's threads, the driver thread and the control loop (at normal priority) share the cores, so B's p99 is as much the scheduler's as the server's: B − A measured +15, +121, +74, +4 and +169 µs in five runs on 2026-12-18, +25 µs on 2026-12-17. Read one run with that spread."
    echo
    echo "## Bundle load time"
    echo "\`eima plugins --manifest M\` from exec to exit (process start, manifest, dlopen, probe, layout check, listing), median of 7:"
    echo
    for m in manifests/melfa_rv3sb_pg70.toml manifests/pa10_barrett_jr3.toml manifests/franka_panda.toml; do
        echo "- \`$m\`: $(load_ms "$m") µs"
    done
    echo
    echo "## Peak memory of \`eima run\`"
    echo "Maximum resident set (GNU time \`%M\`) of a pick-and-place run with the bottle:"
    echo
    for m in manifests/melfa_rv3sb_pg70.toml manifests/pa10_barrett_jr3.toml manifests/franka_panda.toml; do
        echo "- \`$m\`: $(peak_kb "$m") KiB"
    done
} > "$out"
echo "wrote $out"
