// A recording read offline, whether a simulated clip or a recorded session, through one
// interface: what `handscan process`, `handscan export` and the analysis read.
//
//   clip     <clip>/clip.yaml, rig.yaml, hand.yaml, frames/pose_NNNN/<camera>.png
//            (docs/sim.md). One set per pose; the pose index is the set's seq; no trigger times.
//   session  <session>/manifest.json, calibration.yaml, hand.yaml, triggers.csv, framesets.csv
//            and the store (store.json, sets.jsonl, segments; docs/session-format.md), read
//            through store::SessionReader. Sessions recorded before the store, with
//            frames/set_NNNNNN/<camera>.png, are read too.
//
// Every trigger the recording knows of is a set, in seq order, whether or not it has frames:
// a set without frames says why (`cause`), so a reader lists the gaps instead of quietly
// processing fewer sets. Causes: the store's drops (kDropBacklog, kDropFailed, kDropWrite in
// store/layout.h) and those below.
//
// Images come as OpenCV gives a PNG of them: BayerRG8 and Mono8 as CV_8UC1 (the mosaic as
// captured), RGB8 as CV_8UC3 in OpenCV's BGR order (a clip's PNG read with cv::imread; a
// stored record's RGB bytes swapped), so the same frame reads the same from a clip and from a
// session recorded from it.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "store/reader.h"

namespace handscan::store {

// Causes of a set without frames, beside the store's own.
inline constexpr const char* kNotRecorded = "not_recorded";      // a frame set (framesets.csv) the
                                                                 // store has no line for
inline constexpr const char* kNoFrameSet = "no_frame_set";       // a trigger (triggers.csv) no
                                                                 // frame set was emitted for
inline constexpr const char* kNoCameras = "no_cameras";          // recorded, no camera had a frame
inline constexpr const char* kMissingFolder = "missing_folder";  // a clip's pose folder is absent

enum class RecordingKind { kClip, kSession };

struct RecordingSet;
// What keeps `sets` of `recording` from being whole, one sentence per cause: sets without
// frames (by cause), partial sets (a camera's frame missing), `unreadable` frames that could not
// be read, and the recording's contradictions. Empty when every set is whole. Offline tools
// exit 1 when it is not (the rule of the recording itself: every set recorded, or counted with
// its cause, and the exit status says so).
class Recording;
std::vector<std::string> incompleteness(const Recording& recording,
                                        const std::vector<RecordingSet>& sets, size_t unreadable);
const char* toString(RecordingKind kind);

struct RecordingSet {
  uint64_t seq = 0;
  int64_t trigger_ns = 0;      // CLOCK_MONOTONIC of the pulse, ns; 0 when unknown (a clip)
  std::string outcome;         // complete | partial | dropped, as the assembler made it
  bool has_frames = false;     // at least one camera's frame can be read
  std::string cause;           // no frames: why (one of the causes above)
  int cameras = 0;             // cameras with a frame
  bool projector_lit = false;  // the projector was lit: a session's triggers.csv `projector`;
                               // a clip's `projector_lit` poses, else its effects.projector
};

// \context Const functions are thread-safe.
class Recording {
 public:
  // Throws std::invalid_argument naming the folder when it is neither a clip nor a session,
  // std::runtime_error / StoreError naming the file and field when one is malformed.
  explicit Recording(const std::filesystem::path& folder);
  ~Recording();
  Recording(Recording&&) noexcept;

  RecordingKind kind() const { return kind_; }
  const std::filesystem::path& folder() const { return folder_; }
  // Where the calibration and the hand model are (they may be absent; callers say so).
  std::filesystem::path calibrationPath() const;
  std::filesystem::path handModelPath() const;
  // The trigger rate, Hz: a session's `spec.rate_hz`; 0 for a clip (poses carry no time).
  double rateHz() const { return rate_hz_; }
  // A session recorded on the simulated rig: the clip its cameras served and how many poses of
  // it (trigger seq showed pose seq % simPoses()); empty / 0 otherwise, and for a clip.
  const std::filesystem::path& simClip() const { return sim_clip_; }
  int simPoses() const { return sim_poses_; }
  // Camera names in rig order; images() follows it.
  const std::vector<std::string>& cameras() const { return cameras_; }
  // Every set known, by seq.
  const std::vector<RecordingSet>& sets() const { return sets_; }
  std::vector<RecordingSet> setsWithoutFrames() const;
  // The first `n` sets in seq order (all when n is 0), and how many of them have frames.
  std::vector<RecordingSet> firstSets(size_t n, size_t* with_frames = nullptr) const;
  size_t setsWithFrames() const;
  // What could not be read while opening (a torn log line, a bad CSV row), each naming the file.
  const std::vector<std::string>& problems() const { return problems_; }
  // Where the session's own files disagree on what was recorded: sets framesets.csv says the
  // store recorded that its commit log does not hold (a log cut short, deleted or replaced),
  // cameras the manifest names that store.json does not. Each names the files and ends with
  // what recovers it (`handscan session repair`). A session with any is not to be trusted as
  // complete: `session show --verify`, `export` and `process` exit 1.
  const std::vector<std::string>& contradictions() const { return contradictions_; }
  // The store's reader, for a session with a store (nullptr otherwise).
  const SessionReader* reader() const { return reader_.get(); }

  // One image per camera of cameras(), read in parallel; an empty Mat for a camera without a
  // frame in this set. A record that cannot be read (bad CRC, torn) gives an empty Mat and a
  // line in `problems` naming the file and offset; without `problems` it throws StoreError.
  std::vector<cv::Mat> images(const RecordingSet& set,
                              std::vector<std::string>* problems = nullptr) const;

 private:
  cv::Mat image(const RecordingSet& set, size_t camera) const;
  void openClip();
  void openSession();

  RecordingKind kind_ = RecordingKind::kClip;
  std::filesystem::path folder_;
  double rate_hz_ = 0;
  std::filesystem::path sim_clip_;
  int sim_poses_ = 0;
  std::vector<std::string> cameras_;
  std::vector<RecordingSet> sets_;
  std::vector<std::string> problems_;
  std::vector<std::string> contradictions_;
  std::vector<cv::Size> clip_sizes_;  // a clip's cameras' sizes, from rig.yaml
  std::unique_ptr<SessionReader> reader_;
  std::map<uint64_t, size_t> store_line_;  // seq → index in reader_->sets()
  std::string calibration_file_;           // relative to the folder
};

// `set_NNNNNN`, the folder name of a set in every output (the seq, six digits or more).
std::string setDirName(uint64_t seq);

}  // namespace handscan::store
