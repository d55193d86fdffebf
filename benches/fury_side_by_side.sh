#!/usr/bin/env bash
# FURY 0.12 (VTK, llvmpipe OpenGL) beside glyphmarch (lavapipe) on FURY's own scene, in one
# sitting, interleaved per cell. Not part of CI (FURY pulls VTK). Needs Xvfb, a release build,
# the peer scripts (../shared/peer: fury_bench.py, export_scene.py) and a Python with
# fury==0.12.0, dipy and scipy (PEER_PY, default ~/.cache/glyphmarch-peer-venv/bin/python).
#
#   bash benches/fury_side_by_side.sh [SECONDS] [OUT_DIR]
#
# Prints a Markdown table: FURY's sdf and poly724 FPS, and glyphmarch's sdf:proxy=box (the
# paper's proxies), sdf, analytic, splat, splat:march=sdf and poly724 on the exported scene (SDF glyph sizes for the ray methods, the
# polygon sizes for poly724), with each glyphmarch method's ratio to FURY's sdf (and poly724's
# to FURY's poly724).
set -euo pipefail
cd "$(dirname "$0")/.."
SECS=${1:-10}
OUT=${2:-target/fury-side-by-side}
PEER=${GLYPHMARCH_PEER:-../shared/peer}
PEER_PY=${PEER_PY:-${XDG_CACHE_HOME:-$HOME/.cache}/glyphmarch-peer-venv/bin/python}
GM=target/release/glyphmarch
"$PEER_PY" -c "import fury, dipy" || { echo "PEER_PY=$PEER_PY lacks fury/dipy" >&2; exit 1; }
[ -x "$GM" ] || cargo build --release --bin glyphmarch
mkdir -p "$OUT"
Xvfb :79 -screen 0 1024x768x24 -nolisten tcp >/dev/null 2>&1 & xp=$!
trap 'kill $xp' EXIT
sleep 1
rm -f "$OUT/fury.jsonl"
for N in 1000 10000; do
  DISPLAY=:79 "$PEER_PY" "$PEER/export_scene.py" --n $N --method sdf "$OUT/sdf$N.json" >/dev/null
  DISPLAY=:79 "$PEER_PY" "$PEER/export_scene.py" --n $N --method poly "$OUT/poly$N.json" >/dev/null
  for M in sdf poly724; do
    DISPLAY=:79 "$PEER_PY" "$PEER/fury_bench.py" --method $M --n $N --seconds "$SECS" --msaa 0 \
      --json "$OUT/fury.jsonl" >/dev/null 2>&1
    if [ $M = sdf ]; then
      "$GM" bench --scene "$OUT/sdf$N.json" \
        --methods sdf:proxy=box,sdf,analytic,splat,splat:march=sdf \
        --seconds "$SECS" --size 500x500 --quiet --out "$OUT/gm_sdf_$N" >/dev/null 2>&1
    else
      "$GM" bench --scene "$OUT/poly$N.json" --methods poly724 --seconds "$SECS" --size 500x500 \
        --quiet --out "$OUT/gm_poly724_$N" >/dev/null 2>&1
    fi
  done
done
"$PEER_PY" - "$OUT" <<'PY'
import json, sys
out = sys.argv[1]
fury = {(r["method"], r["n"]): r["fps"] for r in map(json.loads, open(out + "/fury.jsonl"))}
print("| N | FURY sdf | FURY poly724 | glyphmarch method | FPS (GPU ms p50) | × FURY |")
print("|---:|---:|---:|---|---:|---:|")
for n in (1000, 10000):
    for kind in ("sdf", "poly724"):
        cells = json.load(open(f"{out}/gm_{kind}_{n}/summary.json"))["cells"]
        for c in cells:
            ref = fury.get(("poly724" if c["method"] == "poly724" else "sdf", n))
            ratio = f"{c['fps'] / ref:.1f}" if ref else "–"
            print(f"| {n} | {fury.get(('sdf', n), '–')} | {fury.get(('poly724', n), '–')} | "
                  f"{c['method']} | {c['fps']:.1f} ({c['gpu_ms']['p50']:.1f}) | {ratio} |")
PY
