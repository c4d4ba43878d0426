#!/usr/bin/env bash
# `make demo`: renders a small clip on the built-in simulated rig and says what is in it; starts
# handscand on that rig and runs a session through handscanctl (status, start, a few seconds of
# live results, stop), every frame recorded; stops the daemon; then runs the marker pipeline
# and the one-shot scan over the recorded session, against the truth of the clip it served; and
# finally the analysis of a small survey clip, ending with its report.html.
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
echo "== the daemon on the simulated rig (deploy/sim-rig.yaml), driven by handscanctl over its Unix socket =="
rm -rf "$out/data/sessions/demo"
socket="$out/handscand.sock"
"$build/daemon/handscand" --config deploy/sim-rig.yaml --clip "$out/clip" --data "$out/data" \
  --listen "unix:$socket" --web "127.0.0.1:${DEMO_WEB_PORT:-0}" 2>"$out/handscand.log" &
daemon=$!
trap 'kill "$daemon" 2>/dev/null || true' EXIT
ctl() { "$build/clients/handscanctl/handscanctl" --target "unix:$socket" "$@"; }
for _ in $(seq 100); do
  if ctl status --json >/dev/null 2>&1; then break; fi
  kill -0 "$daemon" 2>/dev/null || { cat "$out/handscand.log" >&2; exit 1; }
  sleep 0.1
done
echo "\$ handscanctl status"
ctl status | head -12
echo "  ..."
echo "\$ handscanctl session start --name demo --rate 30 --raw --stages frame-stats,markers"
ctl session start --name demo --rate 30 --raw --stages frame-stats,markers --subject demo-hand
page=$(grep -o 'web page on [^ ]*' "$out/handscand.log" | head -1 | cut -d' ' -f4)
echo "The rig's web page while the session runs: $page (DEMO_WATCH=SECONDS keeps it running that long)"
echo "\$ handscanctl results watch --every 15 --duration 2.5"
ctl results watch --every 15 --duration 2.5
if [[ -n "${DEMO_WATCH:-}" ]]; then sleep "$DEMO_WATCH"; fi
echo "\$ handscanctl session stop"
# Exit 1: the session is incomplete (this disk could not keep every set; it says why). The
# demo goes on with what was recorded.
ctl session stop || [[ $? -eq 1 ]]
kill -TERM "$daemon"
wait "$daemon" || { echo "handscand did not stop cleanly:" >&2; cat "$out/handscand.log" >&2; exit 1; }
trap - EXIT
echo "Daemon stopped (its log: $out/handscand.log)"
session="$out/data/sessions/demo"
echo "Session files: $(ls "$session" | tr '\n' ' ')"
"$handscan" session show "$session"
echo
echo "== marker pipeline and one-shot scan on the recorded session: labelled 3-D markers, segment motions, range images and meshes, against the truth of the clip its cameras served =="
# A recording this disk could not keep whole (sets the store dropped, said above) is processed
# all the same; process then exits 1 and says why. Any other failure ends the demo.
rm -rf "$out/processed"
status=0
"$handscan" process "$session" --out "$out/processed" || status=$?
if [[ $status -ne 0 ]]; then
  [[ $status -eq 1 && -f "$out/processed/accuracy.json" ]] || exit "$status"
  echo "(the recorded session is incomplete, as said above: its sets with frames were processed)"
fi
echo "Output files:  $out/processed/ ($(ls "$out/processed" | tr '\n' ' '))"
echo "Meshes:        $out/processed/meshes/set_000000/ ($(ls "$out/processed/meshes/set_000000" | tr '\n' ' '))"
echo
echo "== the analysis (docs/analysis.md): a 12-pose survey clip (the hand turns palm up and back), processed, then segment shapes by PPP intersection, non-rigid deformation, pose parameters and the report =="
"$handscan" sim generate --out "$out/survey" --poses 12 --motion survey --width 800 --height 600 --force
"$handscan" process "$out/survey" --out "$out/survey-processed" --force >/dev/null
"$handscan" analyze "$out/survey-processed" --out "$out/analysis" --force
echo
echo "Open the report in a browser: xdg-open $out/analysis/report.html (or copy $out/analysis/ to a machine with one)"
