// Frames as they flow through the capture pipeline: pooled buffers, borrows of them, frames
// and frame sets. Nothing here allocates after construction, so driver threads may use it.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace handscan {

enum class PixelFormat : uint8_t { kMono8, kBayerRG8, kRGB8 };
const char* toString(PixelFormat format);
int bytesPerPixel(PixelFormat format);
// Parses "Mono8", "BayerRG8", "RGB8"; returns false for anything else.
bool parsePixelFormat(const std::string& name, PixelFormat* format);

// Status of one frame, as Aravis reports buffers (plus what the pipeline decides).
enum class FrameStatus : uint8_t { kOk, kMissingPackets, kTimeout, kCorrupt, kLate, kDropped };
const char* toString(FrameStatus status);

class BufferPool;

// One preallocated image buffer of a pool. `data` is owned by the pool, or (for zero-copy
// sources such as the simulator) points at memory the source keeps alive.
struct PooledBuffer {
  uint8_t* data = nullptr;
  size_t capacity = 0;  // bytes
  size_t size = 0;      // bytes of the current image
  int width = 0;
  int height = 0;
  PixelFormat format = PixelFormat::kBayerRG8;
  void* driver_cookie = nullptr;  // e.g. the ArvBuffer wrapping `data`

  std::atomic<int> refs{0};
  BufferPool* pool = nullptr;
};

// A borrow of a pooled buffer. Copies share it; when the last copy goes, the buffer returns
// to its pool. \context Thread-safe: copies may live and die on any thread.
class BufferRef {
 public:
  BufferRef() = default;
  explicit BufferRef(PooledBuffer* b);  // takes the first reference
  BufferRef(const BufferRef& o);
  BufferRef(BufferRef&& o) noexcept : b_(o.b_) { o.b_ = nullptr; }
  BufferRef& operator=(BufferRef o) noexcept {
    std::swap(b_, o.b_);
    return *this;
  }
  ~BufferRef();

  explicit operator bool() const { return b_ != nullptr; }
  const PooledBuffer* operator->() const { return b_; }
  PooledBuffer* get() const { return b_; }
  const uint8_t* data() const { return b_->data; }
  void reset() { *this = BufferRef(); }

 private:
  PooledBuffer* b_ = nullptr;
};

// A fixed set of buffers. acquire() is lock-free and never allocates; when every buffer is
// borrowed it returns an empty BufferRef (the caller counts an underrun).
// \context acquire() is called by one producer thread (the driver's); buffers come back on
// any thread.
class BufferPool {
 public:
  // Called on the releasing thread when a buffer comes back (e.g. to requeue it to a driver).
  using ReleaseHook = std::function<void(PooledBuffer&)>;

  // `bytes` > 0: the pool owns count buffers of that size; 0: buffers are views set by the
  // producer (zero-copy).
  BufferPool(size_t count, size_t bytes);
  ~BufferPool();
  BufferPool(const BufferPool&) = delete;
  BufferPool& operator=(const BufferPool&) = delete;

  BufferRef acquire();
  // Lends buffer `index` specifically (a driver that knows which buffer was filled); empty
  // when that buffer is already lent.
  BufferRef adopt(size_t index);
  size_t size() const { return count_; }
  bool lent(size_t index) const { return busy_[index].load(std::memory_order_acquire); }
  size_t inUse() const { return in_use_.load(std::memory_order_relaxed); }
  PooledBuffer& buffer(size_t i) { return buffers_[i]; }
  void setReleaseHook(ReleaseHook hook) { hook_ = std::move(hook); }

 private:
  friend class BufferRef;
  void giveBack(PooledBuffer* b);

  size_t count_;
  std::unique_ptr<PooledBuffer[]> buffers_;
  std::unique_ptr<uint8_t[]> memory_;
  std::unique_ptr<std::atomic<bool>[]> busy_;
  std::atomic<size_t> in_use_{0};
  size_t next_ = 0;  // producer-side scan hint
  ReleaseHook hook_;
};

// Which clock a timestamp is on.
enum class ClockDomain : uint8_t { kHostMonotonic, kCamera };

struct FrameRef {
  int camera = -1;                  // index of the camera in the rig
  uint64_t trigger_seq = 0;         // set by the FrameSetAssembler
  uint64_t frame_id = 0;            // the camera's own frame (GigE block) id; may wrap
  int64_t camera_timestamp_ns = 0;  // the camera's clock, converted to ns
  int64_t host_timestamp_ns = 0;    // CLOCK_MONOTONIC when the frame was complete on the host
  FrameStatus status = FrameStatus::kOk;
  bool discontinuity = false;  // first frame after the camera (re)started streaming
  BufferRef buffer;
};

// All frames of one trigger. `frames[i]` belongs to camera i; a missing camera's entry has an
// empty buffer and its bit set in `missing`.
struct FrameSet {
  uint64_t seq = 0;
  int64_t planned_ns = 0;  // CLOCK_MONOTONIC when the pulse was due
  int64_t trigger_ns = 0;  // CLOCK_MONOTONIC of the pulse
  bool projector_lit = false;
  std::vector<FrameRef> frames;
  std::vector<bool> missing;
  int64_t emitted_ns = 0;  // when the assembler let it go

  size_t missingCount() const;
  bool complete() const { return missingCount() == 0; }
};

int64_t monotonicNowNs();

}  // namespace handscan
