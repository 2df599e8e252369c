#!/usr/bin/env bash
# GPU benchmark of issue 24: particle-steps/s of packed beds of N spheres, and of the rod and
# canister scenes, on one backend, in under 8 minutes. Installs nothing: run it where taichi-dem is
# installed (the project's .venv is used when it exists).
#
#   benchmarks/gpu.sh [cuda|vulkan|cpu] [OUT_DIR]
#
# Environment: SIZES (default cuda: "10000 100000 1000000 4000000", else "10000 100000"),
# BUDGET_S (default 470: no new case starts after it), STEPS_SCALE (multiplies the timed steps).
# Writes OUT_DIR/gpu-ARCH.jsonl (one `taichi-dem bench --json` object per case, with "case" and
# "exit") and OUT_DIR/gpu-ARCH.md (a table), and prints the table.
set -uo pipefail
cd "$(dirname "$0")/.."
arch=${1:-cuda}
out=${2:-benchmarks/results}
case "$arch" in cuda|vulkan|cpu) ;; *) echo "gpu.sh: arch must be cuda, vulkan or cpu, got '$arch'" >&2; exit 2;; esac
[ -x .venv/bin/python ] && py=.venv/bin/python || py=python3
if ! "$py" -c "import taichi_dem" 2>/dev/null; then
    echo "gpu.sh: taichi-dem is not importable by $py (pip install -e . first)" >&2; exit 2
fi
# beds 22 layers deep, wider as N grows (bench --layers): every size has landed after 2000 steps, where
# a cube of 1e6 spheres (100 layers) is still landing after hundreds (benchmarks/size_series.py)
if [ "$arch" = cuda ]; then sizes=${SIZES:-"10000 100000 1000000 4000000"}; warm=2000; work=200000000
elif [ "$arch" = cpu ]; then sizes=${SIZES:-"10000 100000"}; warm=2000; work=20000000
else sizes=${SIZES:-"10000"}; warm=2000; work=3000000; fi   # lavapipe: the GPU path on the CPU, slowly
budget=${BUDGET_S:-470}
scale=${STEPS_SCALE:-1}
mkdir -p "$out"
jsonl="$out/gpu-$arch.jsonl"; : > "$jsonl"
start=$(date +%s)

bench() {   # bench CASE TIMEOUT_S ARGS...
    local name=$1 limit=$2; shift 2
    local now=$(( $(date +%s) - start ))
    if [ "$now" -ge "$budget" ]; then
        echo "{\"case\": \"$name\", \"exit\": \"skipped\", \"reason\": \"budget of ${budget} s spent\"}" >> "$jsonl"
        return
    fi
    local left=$(( budget - now + 30 )); [ "$left" -lt "$limit" ] && limit=$left
    echo "gpu.sh: $name ($arch, at most ${limit} s)" >&2
    local line rc
    line=$(timeout "$limit" "$py" -m taichi_dem bench --arch "$arch" --json "$@" 2>>"$out/gpu-$arch.log" | tail -n 1)
    rc=$?
    if [ $rc -eq 0 ] && [ -n "$line" ]; then
        "$py" -c 'import json,sys; d=json.loads(sys.argv[1]); d.update(case=sys.argv[2], exit=0); print(json.dumps(d))' \
            "$line" "$name" >> "$jsonl"
    else
        echo "{\"case\": \"$name\", \"exit\": $rc}" >> "$jsonl"
    fi
}

for n in $sizes; do
    # timed steps: about 2e8 particle-steps on a GPU, 2e7 on the CPU, 3e6 on lavapipe; 50 at least
    steps=$(( work / n * scale )); [ "$steps" -lt 50 ] && steps=50; [ "$steps" -gt 5000 ] && steps=5000
    bench "bed-n$n" 240 --n "$n" --layers 22 --steps "$steps" --warmup "$warm"
done
[ "$arch" != vulkan ] && bench "peers-bed" 240 --settle 4000 --shake 2000
bench "rods_box-quick" 180 --scene rods_box --steps $(( 2000 * scale )) --warmup 100
bench "rods_periodic-quick" 180 --scene rods_periodic --steps $(( 2000 * scale )) --warmup 100
bench "canister-quick" 240 --scene canister --steps $(( 1000 * scale )) --warmup 100
[ "$arch" = cuda ] && bench "canister-DosG11" 300 --scene canister --preset DosG11 --steps $(( 500 * scale ))

"$py" - "$jsonl" "$arch" > "$out/gpu-$arch.md" <<'PY'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
print(f"| case ({sys.argv[2]}) | particles | steps | particle-steps/s | compile s | contacts/particle | device |")
print("|---|---|---|---|---|---|---|")
for r in rows:
    if r.get("exit") != 0:
        print(f"| {r['case']} | | | {r.get('reason', 'exit ' + str(r['exit']))} | | | |")
        continue
    c = r.get("mean_contacts")
    print(f"| {r['case']} | {r['n_particles']} | {r['steps']} | {r['particle_steps_per_s']:.3g} | "
          f"{r['compile_time']:.1f} | {'' if c is None else format(c, '.2f')} | {r.get('device', r['arch'])} |")
PY
cat "$out/gpu-$arch.md"
echo "gpu.sh: $(( $(date +%s) - start )) s; $jsonl" >&2
