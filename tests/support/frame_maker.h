// Frame sets for the store's tests, whose pixels are a function of (seq, camera): smooth
// gradients, a few dots and noise, like the simulator's Bayer frames, so that lz4 has something
// to gain and errors show; and the check that a stored frame is the one made for its set.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <memory>
#include <set>
#include <vector>

#include "core/frame.h"
#include "store/reader.h"

namespace handscan::testing {

class FrameMaker {
 public:
  FrameMaker(int cameras, int width, int height, int per_camera_buffers = 64)
      : w_(width), h_(height) {
    for (int c = 0; c < cameras; ++c)
      pools_.push_back(
          std::make_unique<BufferPool>(per_camera_buffers, static_cast<size_t>(width) * height));
  }
  static uint8_t pixel(uint64_t seq, int camera, int x, int y) {
    const uint32_t n = static_cast<uint32_t>(x * 7919 + y * 104729 + camera * 31 + seq * 131);
    return static_cast<uint8_t>((x + y) / 8 + camera * 3 + seq + ((n * 2654435761u) >> 29));
  }
  // A set with the cameras in `missing` absent. Camera 1's frame of every fifth set says it
  // missed packets (a status the store keeps).
  FrameSet make(uint64_t seq, const std::set<int>& missing = {}) {
    FrameSet s;
    s.seq = seq;
    s.trigger_ns = 1000000000 + static_cast<int64_t>(seq) * 33333333;
    s.frames.resize(pools_.size());
    s.missing.assign(pools_.size(), false);
    for (size_t c = 0; c < pools_.size(); ++c) {
      if (missing.count(static_cast<int>(c))) {
        s.missing[c] = true;
        continue;
      }
      BufferRef b = pools_[c]->acquire();
      EXPECT_TRUE(b) << "test pool too small";
      if (!b) continue;
      PooledBuffer* p = b.get();
      p->width = w_;
      p->height = h_;
      p->size = static_cast<size_t>(w_) * h_;
      p->format = PixelFormat::kBayerRG8;
      for (int y = 0; y < h_; ++y)
        for (int x = 0; x < w_; ++x)
          p->data[static_cast<size_t>(y) * w_ + x] = pixel(seq, static_cast<int>(c), x, y);
      FrameRef& f = s.frames[c];
      f.camera = static_cast<int>(c);
      f.frame_id = (65530 + seq) % 65536;
      f.camera_timestamp_ns = 5000 + static_cast<int64_t>(seq) * 1000 + static_cast<int64_t>(c);
      f.host_timestamp_ns = s.trigger_ns + 2000000 + static_cast<int64_t>(c);
      f.status = c == 1 && seq % 5 == 0 ? FrameStatus::kMissingPackets : FrameStatus::kOk;
      f.buffer = std::move(b);
    }
    return s;
  }
  // `f` is the frame made for (seq, camera): its header's size, seq and camera, and every pixel.
  bool matches(const store::StoredFrame& f, uint64_t seq, int camera) const {
    if (f.header.width != static_cast<uint32_t>(w_) ||
        f.header.height != static_cast<uint32_t>(h_) || f.header.seq != seq ||
        f.header.camera != static_cast<uint32_t>(camera) ||
        f.pixels.size() != static_cast<size_t>(w_) * h_)
      return false;
    for (int y = 0; y < h_; ++y)
      for (int x = 0; x < w_; ++x)
        if (f.pixels[static_cast<size_t>(y) * w_ + x] != pixel(seq, camera, x, y)) return false;
    return true;
  }

 private:
  int w_, h_;
  std::vector<std::unique_ptr<BufferPool>> pools_;
};

}  // namespace handscan::testing
