// The marker pipeline's offline outputs for a stream of frame sets, written set by set:
//   markers.csv   seq,segment,marker,x,y,z,residual_px,n_views: every model marker of every set
//                 (empty cells when it was not found), then the set's unlabelled points
//                 (segment and marker "-"); world mm
//   segments.csv  seq,segment,qw,qx,qy,qz,tx,ty,tz,rms_mm,valid: as the daemon's
//                 results/segments.csv
//   markers.c3d   one C3D frame per seq from the first set to the last, at the recording's
//                 trigger rate: frame n (from 1) is seq first + n - 1, and a seq without a set
//                 (not recorded, dropped) is a frame of invalid points, so times stay true
// `seq` is the trigger's sequence number (a clip's pose index).
#pragma once

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <optional>

#include "core/hand_model.h"
#include "processing/markers/c3d.h"
#include "processing/markers/marker_pipeline.h"

namespace handscan {

// \context Not thread-safe: one writer, sets in increasing seq.
class MarkerTables {
 public:
  // Creates the CSV files in `dir`; throws std::invalid_argument for rate_hz <= 0 and
  // std::runtime_error naming the file when it cannot be written.
  MarkerTables(const std::filesystem::path& dir, const HandModel& model, double rate_hz);

  // One set; seq greater than the previous set's (throws std::invalid_argument otherwise).
  void add(uint64_t seq, const MarkerFrame& frame);
  // Closes the CSV files and writes markers.c3d; throws std::runtime_error naming the file.
  void finish();

  // C3D frames so far (last seq - first seq + 1) and the seq of the first.
  size_t c3dFrames() const { return c3d_.frames.size(); }
  std::optional<uint64_t> firstSeq() const { return first_; }
  size_t gapFrames() const { return gaps_; }

 private:
  std::filesystem::path dir_;
  const HandModel& model_;
  std::ofstream markers_, segments_;
  C3dTrajectories c3d_;
  std::optional<uint64_t> first_, last_;
  size_t gaps_ = 0;
};

}  // namespace handscan
