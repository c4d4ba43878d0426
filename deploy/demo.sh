#!/usr/bin/env bash
# `make demo`: renders a small clip on the built-in simulated rig, says what is in it, records a
# headless capture session on it and runs the marker pipeline and the one-shot scan over it.
set -euo pipefail
build=${1:-build}
out=${2:-/tmp/handscan-demo}
handscan="$build/clients/handscan/handscan"
mkdir -p "$out"
echo "== handscan demo: simulated 39-camera rig, 4 poses at 800x600 =="
"$handscan" sim generate --out "$out/clip" --poses 4 --width 800 --height 600 --force
"$handscan" sim contact-sheet "$out/clip" --pose 0 --out "$out/contact-sheet-pose0.png"
echo
echo "Clip:          $out/clip"
echo "  frames:      $(find "$out/clip/frames" -name '*.png' | wc -l) camera images (BayerRG8 PNG)"
echo "  truth:       $(($(wc -l < "$out/clip/truth/markers.csv") - 1)) marker positions," \
     "$(($(wc -l < "$out/clip/truth/segments.csv") - 1)) segment poses," \
     "$(find "$out/clip/truth/depth" -name '*.npy' | wc -l) depth maps," \
     "$(find "$out/clip/truth/surface" -name '*.ply' | wc -l) deformed skin meshes"
echo "Contact sheet: $out/contact-sheet-pose0.png (all 39 views of the reference pose)"
echo
echo "== headless capture session on the simulated rig (deploy/sim-rig.yaml): 120 triggers at 30 Hz =="
rm -rf "$out/data/sessions/demo"
"$build/daemon/handscand" --config deploy/sim-rig.yaml --clip "$out/clip" --data "$out/data" \
  --session demo --frames 120 --rate 30
echo "Session files: $(ls "$out/data/sessions/demo" | tr '\n' ' ')"
echo
echo "== marker pipeline and one-shot scan on the clip: labelled 3-D markers, segment motions, range images and meshes against the truth =="
"$handscan" process "$out/clip" --out "$out/markers"
echo "Output files:  $out/markers/ ($(ls "$out/markers" | tr '\n' ' '))"
echo "Meshes:        $out/markers/meshes/pose_0000/ ($(ls "$out/markers/meshes/pose_0000" | tr '\n' ' '))"
