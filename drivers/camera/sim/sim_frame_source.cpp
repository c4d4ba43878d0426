#include "drivers/camera/sim/sim_frame_source.h"

#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

namespace handscan {
namespace fs = std::filesystem;

cv::Mat SimFrameSource::load(const fs::path& f, bool first) {
  cv::Mat img = cv::imread(f.string(), cv::IMREAD_UNCHANGED);
  if (img.empty()) throw std::runtime_error(f.string() + ": missing or unreadable frame");
  // The cameras serve 8-bit frames of one format: a 16-bit or a colour frame among Bayer ones
  // would be recorded at the wrong size, unreadable afterwards.
  auto kind = [](const cv::Mat& m) {
    return std::to_string(m.channels()) + " channel" + (m.channels() == 1 ? "" : "s") + ", " +
           (m.depth() == CV_8U    ? "8"
            : m.depth() == CV_16U ? "16"
                                  : "other ") +
           "-bit";
  };
  if (img.depth() != CV_8U || (img.channels() != 1 && img.channels() != 3))
    throw std::runtime_error(f.string() + ": " + kind(img) +
                             "; the sim cameras serve 8-bit frames (1 channel: BayerRG8, 3: RGB8)");
  if (first) {
    width_ = img.cols;
    height_ = img.rows;
    format_ = img.channels() == 3 ? PixelFormat::kRGB8 : PixelFormat::kBayerRG8;
  }
  if (img.cols != width_ || img.rows != height_)
    throw std::runtime_error(f.string() + ": " + std::to_string(img.cols) + "x" +
                             std::to_string(img.rows) + " where the clip's other frames are " +
                             std::to_string(width_) + "x" + std::to_string(height_));
  if ((img.channels() == 3) != (format_ == PixelFormat::kRGB8))
    throw std::runtime_error(f.string() + ": " + kind(img) + " where the clip's other frames are " +
                             toString(format_));
  if (img.channels() == 3) cv::cvtColor(img, img, cv::COLOR_BGR2RGB);  // RGB8 byte order
  return img;
}

SimFrameSource::SimFrameSource(const fs::path& clip, const std::vector<std::string>& cameras,
                               int max_poses) {
  if (!fs::is_directory(clip / "frames"))
    throw std::runtime_error(clip.string() +
                             ": not a clip (no frames/ folder); make one with "
                             "'handscan sim generate --out " +
                             clip.string() + "'");
  for (int k = 0; k < max_poses; ++k) {
    char pose[32];
    std::snprintf(pose, sizeof pose, "pose_%04d", k);
    const fs::path dir = clip / "frames" / pose;
    if (!fs::is_directory(dir)) break;
    // Unlit frames are all there or not at all: pose 0's first camera decides.
    const bool unlit =
        frames_.empty() ? fs::exists(dir / (cameras.at(0) + "_unlit.png")) : !unlit_.empty();
    std::vector<cv::Mat> row, unlit_row;
    for (const auto& name : cameras) {
      row.push_back(load(dir / (name + ".png"), row.empty() && frames_.empty()));
      if (unlit) unlit_row.push_back(load(dir / (name + "_unlit.png"), false));
    }
    frames_.push_back(std::move(row));
    if (unlit) unlit_.push_back(std::move(unlit_row));
  }
  if (frames_.empty()) throw std::runtime_error(clip.string() + ": clip has no poses");
}

SimFrameSource::SimFrameSource(int cameras, int width, int height, PixelFormat format)
    : width_(width), height_(height), format_(format) {
  std::vector<cv::Mat> row;
  for (int c = 0; c < cameras; ++c) {
    cv::Mat img(height, width, format == PixelFormat::kRGB8 ? CV_8UC3 : CV_8UC1);
    for (int y = 0; y < height; ++y)
      for (int x = 0; x < img.cols * img.channels(); ++x)
        img.ptr<uint8_t>(y)[x] = static_cast<uint8_t>(8 + (x + y + 13 * c) % 24);
    for (int d = 0; d < 8; ++d)
      cv::circle(img, {(d * 97 + c * 31) % width, (d * 61 + c * 17) % height}, 6,
                 cv::Scalar::all(220), cv::FILLED);
    row.push_back(img);
  }
  frames_.push_back(std::move(row));
}

}  // namespace handscan
