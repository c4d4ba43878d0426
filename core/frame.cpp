#include "core/frame.h"

#include <time.h>

#include <algorithm>
#include <cassert>

#include "core/enum_names.h"

namespace handscan {

constexpr EnumName<PixelFormat> kPixelFormatNames[] = {{PixelFormat::kMono8, "Mono8"},
                                                       {PixelFormat::kBayerRG8, "BayerRG8"},
                                                       {PixelFormat::kRGB8, "RGB8"}};

const char* toString(PixelFormat f) {
  return nameIn(kPixelFormatNames, f);
}

int bytesPerPixel(PixelFormat f) {
  return f == PixelFormat::kRGB8 ? 3 : 1;
}

bool parsePixelFormat(const std::string& name, PixelFormat* f) {
  return parseByName(name, kPixelFormatNames, f);
}

constexpr EnumName<FrameStatus> kFrameStatusNames[] = {
    {FrameStatus::kOk, "ok"},           {FrameStatus::kMissingPackets, "missing_packets"},
    {FrameStatus::kTimeout, "timeout"}, {FrameStatus::kCorrupt, "corrupt"},
    {FrameStatus::kLate, "late"},       {FrameStatus::kDropped, "dropped"}};

const char* toString(FrameStatus s) {
  return nameIn(kFrameStatusNames, s);
}

BufferRef::BufferRef(PooledBuffer* b) : b_(b) {
  if (b_) b_->refs.store(1, std::memory_order_relaxed);
}

BufferRef::BufferRef(const BufferRef& o) : b_(o.b_) {
  if (b_) b_->refs.fetch_add(1, std::memory_order_relaxed);
}

BufferRef::~BufferRef() {
  if (b_ && b_->refs.fetch_sub(1, std::memory_order_acq_rel) == 1) b_->pool->giveBack(b_);
}

BufferPool::BufferPool(size_t count, size_t bytes)
    : count_(count), buffers_(new PooledBuffer[count]), busy_(new std::atomic<bool>[count]) {
  if (bytes > 0) memory_.reset(new uint8_t[count * bytes]);
  for (size_t i = 0; i < count; ++i) {
    busy_[i].store(false, std::memory_order_relaxed);
    buffers_[i].pool = this;
    buffers_[i].capacity = bytes;
    buffers_[i].data = bytes > 0 ? memory_.get() + i * bytes : nullptr;
  }
}

BufferPool::~BufferPool() {
  assert(inUse() == 0 && "a BufferRef outlived its pool");
}

BufferRef BufferPool::acquire() {
  for (size_t k = 0; k < count_; ++k) {
    const size_t i = (next_ + k) % count_;
    bool expected = false;
    if (!busy_[i].load(std::memory_order_relaxed) &&
        busy_[i].compare_exchange_strong(expected, true, std::memory_order_acquire)) {
      next_ = i + 1;
      in_use_.fetch_add(1, std::memory_order_relaxed);
      return BufferRef(&buffers_[i]);
    }
  }
  return {};
}

BufferRef BufferPool::adopt(size_t i) {
  bool expected = false;
  if (i >= count_ || !busy_[i].compare_exchange_strong(expected, true, std::memory_order_acquire))
    return {};
  in_use_.fetch_add(1, std::memory_order_relaxed);
  return BufferRef(&buffers_[i]);
}

void BufferPool::giveBack(PooledBuffer* b) {
  if (hook_) hook_(*b);
  in_use_.fetch_sub(1, std::memory_order_relaxed);
  busy_[static_cast<size_t>(b - buffers_.get())].store(false, std::memory_order_release);
}

size_t FrameSet::missingCount() const {
  return static_cast<size_t>(std::count(missing.begin(), missing.end(), true));
}

int64_t monotonicNowNs() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

}  // namespace handscan
