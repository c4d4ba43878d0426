#include "drivers/trigger/software_trigger_line.h"

namespace handscan {

SoftwareTriggerLine::SoftwareTriggerLine(std::vector<CameraDevice*> cameras)
    : cameras_(std::move(cameras)) {
  thread_ = std::thread([this] {
    TriggerPulse p;
    while (!quit_) {
      if (!queue_.wait_dequeue_timed(p, std::chrono::milliseconds(100))) continue;
      if (quit_) break;
      for (CameraDevice* c : cameras_)
        if (c->state() == CameraState::kStreaming) c->softwareTrigger();
    }
  });
}

SoftwareTriggerLine::~SoftwareTriggerLine() {
  quit_ = true;
  queue_.enqueue({});
  thread_.join();
}

void SoftwareTriggerLine::pulse(const TriggerPulse& p) {
  queue_.try_enqueue(p);
}

}  // namespace handscan
