// 2-D marker detection: green-dominant blobs straight from the BayerRG8 mosaic (or RGB8), with
// sub-pixel intensity-weighted centroids.
//
// On the mosaic each 2×2 RGGB cell gives one "greenness" sample, mean(G) − max(R, B): the green
// fluorescent dots score high, skin under the red or blue stripes and under ambient light scores
// low or negative. One streaming SIMD pass finds the cells above the image's threshold (the
// background level plus a multiple of its spread, measured on sampled rows, so it follows the
// exposure); runs of such cells are joined into blobs, which are measured and filtered.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "core/frame.h"

namespace handscan {

struct DetectOptions {
  int min_contrast = 10;    // greenness floor (grey levels) whatever the background
  double noise_sigmas = 8;  // threshold = background median + this × its robust spread
  int min_cells = 3;        // area bounds, in cells (2×2 pixels on the mosaic)
  int max_cells = 4000;
  double min_roundness = 0.5;  // minor / major axis: two dots merged into one blob fail it
  double max_saturated = 0.5;  // fraction of a blob's cells with a clipped green site
  size_t max_blobs = 1000;     // more candidates than this: the image is not a marker image
};

enum class BlobReject : uint8_t { kNone, kSmall, kLarge, kElongated, kSaturated, kFaint };
const char* toString(BlobReject r);

struct Blob2D {
  double u = 0, v = 0;  // centroid, pixels (pixel centres at integers, OpenCV style)
  int cells = 0;        // area above threshold, cells (pixels on RGB8)
  float peak = 0;       // highest greenness
  float roundness = 0;  // minor / major axis of the weighted second moments
  BlobReject reject = BlobReject::kNone;
};

struct Detections {
  std::vector<Blob2D> blobs;     // accepted, by image row
  std::vector<Blob2D> rejected;  // with the reason
  float threshold = 0;           // greenness threshold used for this image
  bool overflow = false;         // more than max_blobs candidates: gave up
};

// \context Pure function of its inputs; call from any thread. `scratch` may be reused between
// calls on one thread to avoid allocations.
struct DetectScratch {
  std::vector<uint32_t> runs;  // packed (row, x0, x1) candidate runs
  std::vector<int> parent;
  std::vector<int16_t> sample;
};
Detections detectMarkers(const uint8_t* data, int width, int height, PixelFormat format,
                         const DetectOptions& options, DetectScratch* scratch = nullptr);

}  // namespace handscan
