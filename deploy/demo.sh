#!/usr/bin/env bash
# `make demo`: renders a small clip on the built-in simulated rig, says what is in it, records a
# headless capture session on it with every frame, and runs the marker pipeline and the one-shot
# scan over the recorded session, against the truth of the clip it served.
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
echo "== headless capture session on the simulated rig (deploy/sim-rig.yaml): 60 triggers at 30 Hz, every frame recorded =="
rm -rf "$out/data/sessions/demo"
"$build/daemon/handscand" --config deploy/sim-rig.yaml --clip "$out/clip" --data "$out/data" \
  --session demo --frames 60 --rate 30 --raw
session="$out/data/sessions/demo"
echo "Session files: $(ls "$session" | tr '\n' ' ')"
"$handscan" session show "$session"
echo
echo "== marker pipeline and one-shot scan on the recorded session: labelled 3-D markers, segment motions, range images and meshes, against the truth of the clip its cameras served =="
"$handscan" process "$session" --out "$out/processed" --force
echo "Output files:  $out/processed/ ($(ls "$out/processed" | tr '\n' ' '))"
echo "Meshes:        $out/processed/meshes/set_000000/ ($(ls "$out/processed/meshes/set_000000" | tr '\n' ' '))"
