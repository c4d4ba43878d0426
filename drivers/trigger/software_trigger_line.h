// Triggers each camera by software (GigE Vision TriggerSoftware), one after the other from a
// worker thread: unsynchronised, for benches and stock fake cameras.
#pragma once

#include <readerwriterqueue/readerwriterqueue.h>

#include <atomic>
#include <thread>
#include <vector>

#include "drivers/camera/camera_device.h"
#include "drivers/trigger/trigger_line.h"

namespace handscan {

class SoftwareTriggerLine : public TriggerLine {
 public:
  explicit SoftwareTriggerLine(std::vector<CameraDevice*> cameras);
  ~SoftwareTriggerLine() override;
  void pulse(const TriggerPulse& p) override;
  std::string describe() const override { return "software (TriggerSoftware per camera)"; }

 private:
  std::vector<CameraDevice*> cameras_;
  moodycamel::BlockingReaderWriterQueue<TriggerPulse> queue_{1024};
  std::atomic<bool> quit_{false};
  std::thread thread_;
};

}  // namespace handscan
