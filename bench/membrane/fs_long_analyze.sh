#!/usr/bin/env bash
# membrane.analyze of the long FS run (bench/membrane/fs_long.json) through a server on a scratch
# data directory: the run's DCD uploaded with the preset's PDB as its topology, every observable
# from frame FIRST_FRAME on. Run from the repository root:
#   target/release/cpdmd run bench/membrane/fs_long.json --out RUN --max-job-size 1e12
#   RUN=RUN OUT=bench/membrane/results/fs_long bash bench/membrane/fs_long_analyze.sh 20
set -euo pipefail
RUN=${RUN:?the md.run output directory}
OUT=${OUT:?where the analysis artifacts go}
BIN=${BIN:-target/debug/cpdmd}
DATA=${DATA:-bench/membrane/data/fs_long_server}
PORT=18931
FIRST=${1:-20}
rm -rf "$DATA"; mkdir -p "$DATA" "$OUT"
"$BIN" serve --addr 127.0.0.1:$PORT --data "$DATA" --workers 1 > $DATA.log 2>&1 &
SERVER=$!
trap 'kill $SERVER' EXIT
sleep 3
U=http://127.0.0.1:$PORT
PDB=$(curl -sf --data-binary @engine/md/data/structures/fs_bilayer.pdb "$U/api/structures?format=pdb" | python3 -c 'import sys,json;print(json.load(sys.stdin)["id"])')
TRAJ=$(curl -sf --data-binary @$RUN/trajectory.dcd "$U/api/trajectories?structure=$PDB&format=dcd&name=FS-long" | tee $OUT/traj_upload.json | python3 -c 'import sys,json;print(json.load(sys.stdin)["id"])')
cat $OUT/traj_upload.json; echo
SPEC=$(cat <<JSON
{"kind": "membrane.analyze", "sources": [{"trajectory": "$TRAJ", "label": "FS (cpdmd)"}],
 "first_frame": $FIRST, "msd_fit_windows_ps": [[2, 10], [10, 20]],
 "water_layers": {"max_lag_frames": 40, "fit_windows_ps": [[0, 10], [0, 20]]},
 "water_diffusion": {"fit_windows_ps": [[2, 10]]}}
JSON
)
JOB=$(curl -sf -H 'content-type: application/json' -d "$SPEC" "$U/api/jobs" | python3 -c 'import sys,json;print(json.load(sys.stdin)["id"])')
echo "job $JOB"
while true; do
  S=$(curl -sf "$U/api/jobs/$JOB" | python3 -c 'import sys,json;j=json.load(sys.stdin);print(j["status"], j.get("progress"))')
  echo "$S"; case "$S" in succeeded*|failed*|cancelled*) break;; esac; sleep 10
done
mkdir -p "$OUT"
for f in results.json thesis_comparison.csv density.svg thickness.svg order.svg fluctuations.svg rdf.svg msd.svg dipole.svg pn_angle.svg water_residency.svg water_layer_msd.svg water_diffusion.svg; do
  curl -sf "$U/api/jobs/$JOB/artifacts/$f" -o "$OUT/$f" || echo "no $f"
done
curl -sf "$U/api/jobs/$JOB" > "$OUT/job.json"
