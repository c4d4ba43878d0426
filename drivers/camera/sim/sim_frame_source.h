// Frames for the simulated cameras: a clip's rendered images, held in memory so that the
// sim cameras can serve them zero-copy, or a synthetic image when there is no clip.
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "core/frame.h"

namespace handscan {

// Immutable after construction; frames stay valid for the source's lifetime.
class SimFrameSource {
 public:
  // Loads up to `max_poses` poses of `clip` for the named cameras (names as in rig.yaml).
  // Throws std::runtime_error naming the file that is missing or of the wrong size.
  SimFrameSource(const std::filesystem::path& clip, const std::vector<std::string>& cameras,
                 int max_poses);
  // Synthetic frames: a dim gradient with a few bright dots, different per camera.
  SimFrameSource(int cameras, int width, int height, PixelFormat format);

  int poses() const { return static_cast<int>(frames_.size()); }
  int width() const { return width_; }
  int height() const { return height_; }
  PixelFormat format() const { return format_; }
  // Whether the clip has frames rendered with the projector off (sim generate --unlit).
  bool hasUnlit() const { return !unlit_.empty(); }
  // The image camera `camera` records for trigger `seq` (poses cycle), with the projector lit
  // or not; a clip without unlit frames serves its lit ones.
  const cv::Mat& frame(int camera, uint64_t seq, bool lit = true) const {
    const auto& set = lit || unlit_.empty() ? frames_ : unlit_;
    return set[seq % set.size()][camera];
  }

 private:
  cv::Mat load(const std::filesystem::path& f, bool first);

  std::vector<std::vector<cv::Mat>> frames_;  // [pose][camera]
  std::vector<std::vector<cv::Mat>> unlit_;   // [pose][camera], or empty
  int width_ = 0, height_ = 0;
  PixelFormat format_ = PixelFormat::kBayerRG8;
};

}  // namespace handscan
