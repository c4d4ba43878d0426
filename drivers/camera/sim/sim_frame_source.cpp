#include "drivers/camera/sim/sim_frame_source.h"

#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

namespace handscan {
namespace fs = std::filesystem;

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
    std::vector<cv::Mat> row;
    for (const auto& name : cameras) {
      const fs::path f = dir / (name + ".png");
      cv::Mat img = cv::imread(f.string(), cv::IMREAD_UNCHANGED);
      if (img.empty()) throw std::runtime_error(f.string() + ": missing or unreadable frame");
      if (row.empty() && frames_.empty()) {
        width_ = img.cols;
        height_ = img.rows;
        format_ = img.channels() == 3 ? PixelFormat::kRGB8 : PixelFormat::kBayerRG8;
      }
      if (img.cols != width_ || img.rows != height_)
        throw std::runtime_error(f.string() + ": size differs from the clip's other frames");
      if (img.channels() == 3) cv::cvtColor(img, img, cv::COLOR_BGR2RGB);  // RGB8 byte order
      row.push_back(img);
    }
    frames_.push_back(std::move(row));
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
