#!/usr/bin/env bash
# The membrane peer benchmark (issue 15, item 7): engine/membrane against MDAnalysis and
# LiPyphilic on one FS bilayer trajectory of this engine. Steps:
#   1. setup.sh: MDAnalysis 2.x and LiPyphilic for $PYTHON (default python3);
#   2. the trajectory, when bench/membrane/data/fs_run/trajectory.dcd is missing: md.run of the
#      FS bilayer for 0.4 ps, every atom every 0.02 ps (21 frames), with target/debug/cpdmd
#      (or $CPDMD; built with `cargo build --bin cpdmd` only when neither exists);
#   3. the Rust pass (cargo bench -p membrane --bench peer_frames), every observable at once,
#      again on one thread, and its peak RSS (/usr/bin/time -v) at 10, 21, 105, 210 and 1050
#      frames of the trajectory repeated $MEMORY_REPEAT (default 50) times (repeat_dcd.py),
#      without the bench's own per-frame log (--no-frame-log);
#   4. compare_mdanalysis.py: the peers, per-frame / per-bin agreement and frames/s.
# Timings are medians of $REPEAT (default 3) runs of the Rust pass and of each peer.
# Results: bench/membrane/results/compare_<date>.txt (the Rust JSON stays in data/).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
here="$root/bench/membrane"
py="${PYTHON:-python3}"
data="$here/data"
results="$here/results"
pdb="$root/engine/md/data/structures/fs_bilayer.pdb"
dcd="$data/fs_run/trajectory.dcd"
day="$(date +%F)"
mkdir -p "$data" "$results"

PYTHON="$py" bash "$here/setup.sh"

if [ ! -s "$dcd" ]; then
  cpdmd="${CPDMD:-$root/target/debug/cpdmd}"
  if [ ! -x "$cpdmd" ]; then
    (cd "$root" && cargo build --bin cpdmd)
  fi
  echo "run.sh: producing the trajectory with $cpdmd (about a minute on 2 cores)" >&2
  rm -rf "$data/fs_run"
  /usr/bin/time -f "md.run: %e s wall" "$cpdmd" run "$here/md_run.json" --out "$data/fs_run" \
    >"$data/fs_run.summary.json"
fi

# The bench binary, built once; then run directly so /usr/bin/time sees it alone.
(cd "$root" && cargo bench -p membrane --bench peer_frames --no-run)
bench="$(cd "$root" && cargo bench -p membrane --bench peer_frames --no-run \
  --message-format=json 2>/dev/null | "$py" -c '
import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["target"]["name"] == "peer_frames":
        print(m["executable"])')"
rust_json="$data/rust_$day.json"
memory="$data/memory_$day.txt"
uptime | sed 's/^/load before the Rust pass: /' >"$memory"
"$bench" "$pdb" "$dcd" "$rust_json" --per-observable --repeat "${REPEAT:-3}"
frames="$("$py" -c 'import json,sys; print(json.load(open(sys.argv[1]))["timing"]["frames"])' "$rust_json")"
RAYON_NUM_THREADS=1 "$bench" "$pdb" "$dcd" "$data/rust_1thread.json" --repeat "${REPEAT:-3}" 2>"$data/one_thread.txt"
echo "Rust pass on 1 thread (RAYON_NUM_THREADS=1), $frames frames: $(grep -o '[0-9.]* frames/s' "$data/one_thread.txt" | tr '\n' ' ')(${REPEAT:-3} runs)" >>"$memory"
# Peak RSS as frames grow: the trajectory's frames repeated $MEMORY_REPEAT times (default 50;
# repeat_dcd.py, 0.44 MB per frame on disk) and cut.
repeat="${MEMORY_REPEAT:-50}"
repeated="$data/repeated_$repeat.dcd"
[ -s "$repeated" ] || "$py" "$here/repeat_dcd.py" "$dcd" "$repeated" "$repeat" >/dev/null
for k in 10 "$frames" $((5 * frames)) $((10 * frames)) $((repeat * frames)); do
  /usr/bin/time -v "$bench" "$pdb" "$repeated" "$data/rust_${k}frames.json" --frames "$k" \
    --no-frame-log 2>"$data/time_$k.txt"
  rss="$(sed -n 's/.*Maximum resident set size (kbytes): //p' "$data/time_$k.txt")"
  echo "Rust pass, $k frames: peak RSS $rss kB ($(grep -o '[0-9.]* frames/s' "$data/time_$k.txt"))" >>"$memory"
done

out="$results/compare_$day.txt"
/usr/bin/time -v "$py" "$here/compare_mdanalysis.py" --pdb "$pdb" --dcd "$dcd" --rust "$rust_json" \
  --repeat "${REPEAT:-3}" --notes "$memory" --out "$out" 2>"$data/time_python.txt"
echo "MDAnalysis comparison script: peak RSS $(sed -n 's/.*Maximum resident set size (kbytes): //p' "$data/time_python.txt") kB" >>"$out"
cat "$memory"
echo "run.sh: results in $out; the Rust JSON in $rust_json" >&2
