// A load for the session store: one FrameSet per trigger at a fixed rate, submitted from one
// thread as the assembler would, each frame a zero-copy view of an image the caller keeps
// (borrowed from a per-camera pool of view buffers, as the sim cameras do). For
// `handscan bench record` and load tests; it needs no cameras, no assembler and no session.
//
// Triggers follow absolute deadlines (clock_nanosleep(TIMER_ABSTIME), CLOCK_MONOTONIC); a late
// trigger is not skipped, its lateness is kept. A camera whose pool has no free buffer (the
// store still holds them all) is missing from that set and counted as an underrun: size the
// pools to hold the sets the store's budget can hold.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <vector>

#include "core/frame.h"
#include "store/writer.h"

namespace handscan::bench {

// One camera's image for one trigger; must stay valid until the feed returns.
struct FeedImage {
  const uint8_t* data = nullptr;
  size_t bytes = 0;
  int width = 0, height = 0;
  PixelFormat format = PixelFormat::kBayerRG8;
};
// Called on the feeding thread.
using FeedSource = std::function<FeedImage(size_t camera, uint64_t seq)>;

struct PacedFeedOptions {
  size_t cameras = 39;
  double rate_hz = 30;
  double seconds = 5;
  size_t buffers_per_camera = 64;  // view buffers of each camera's pool
};

struct PacedFeedResult {
  uint64_t triggers = 0;
  uint64_t taken = 0, refused = 0;  // what submit() returned
  uint64_t underruns = 0;           // frames missing for want of a free pool buffer
  double feed_seconds = 0;          // first trigger to the last submit() returning
  double total_seconds = 0;         // first trigger to finish() returning: every set has its fate
  double feed_cpu_s = 0;            // the feeding thread's CPU (building sets and submit())
  double submit_us_p50 = 0, submit_us_p99 = 0, submit_us_max = 0;
  double lateness_us_p50 = 0, lateness_us_p99 = 0, lateness_us_max = 0;
  store::StoreStats stats;  // after finish()
};

// Feeds `store` for options.seconds, then calls store.finish() and returns its figures.
// \context Call from one thread; it is the store's submitting thread for the duration.
PacedFeedResult runPacedFeed(store::SessionStore& store, const PacedFeedOptions& options,
                             const FeedSource& source);

}  // namespace handscan::bench
