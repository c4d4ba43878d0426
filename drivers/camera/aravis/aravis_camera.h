// GigE Vision cameras through Aravis. Frames land zero-copy in our buffer pool (each pool
// buffer is wrapped in an ArvBuffer and queued to the stream; it goes back to the stream when
// the pipeline lets go of it). When the camera's control is lost the camera goes Lost, the
// session carries on with partial frame sets, and a reconnect thread brings it back.
#pragma once

#include <atomic>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "drivers/camera/camera_device.h"

typedef struct _ArvCamera ArvCamera;
typedef struct _ArvStream ArvStream;
typedef struct _ArvBuffer ArvBuffer;

namespace handscan {

// \context As CameraDevice; the stream callback runs on Aravis's stream thread, the control-lost
// handler on its heartbeat thread, reconnection on a thread of this object.
class AravisCamera : public CameraDevice {
 public:
  // `id`: serial, user id, "<vendor>-<serial>" or IP address, as arv_camera_new accepts.
  explicit AravisCamera(std::string id);
  ~AravisCamera() override;

  void open() override;
  void configure(const CameraConfig& config) override;
  void start(FrameSink* sink, int index) override;
  void stop() override;
  void close() override;
  void softwareTrigger() override;

  CameraState state() const override { return state_.load(); }
  const CameraCounters& counters() const override { return counters_; }
  std::string serial() const override { return serial_; }
  const CameraConfig& config() const override { return config_; }

 private:
  static void streamCallback(void* self, int type, ArvBuffer* buffer);
  static void controlLost(void* device, void* self);
  void connect();  // open + apply config_ (throws)
  static void warnSocketBuffers(const std::string& name, size_t payload);
  void startStream();  // create the stream, queue the buffers, start acquisition (throws)
  void stopStream();
  void reconnectLoop();

  std::string id_;
  std::string serial_;
  CameraConfig config_;
  std::atomic<CameraState> state_{CameraState::kClosed};
  CameraCounters counters_;
  ArvCamera* camera_ = nullptr;
  std::mutex stream_mutex_;  // guards stream_ against the buffer-release hook
  ArvStream* stream_ = nullptr;
  std::unique_ptr<BufferPool> pool_;
  size_t payload_ = 0;
  FrameSink* sink_ = nullptr;
  int index_ = -1;
  std::atomic<bool> discontinuity_{false};
  std::atomic<bool> reconnecting_{false};
  std::atomic<bool> quit_{false};
  std::thread reconnect_;
  // Aravis's stream statistics: those of the streams before this one (a reconnection starts a
  // stream whose statistics start at 0; written only while no stream thread runs), and the
  // packets a frame takes on the current one.
  struct StreamStats {
    uint64_t closed = 0;     // frames closed: completed, failed or aborted
    uint64_t in_frames = 0;  // packets that landed in a frame
    uint64_t received = 0, resend_requests = 0, resent = 0, underruns = 0;
    StreamStats& operator+=(const StreamStats& o) {
      closed += o.closed, in_frames += o.in_frames, received += o.received;
      resend_requests += o.resend_requests, resent += o.resent, underruns += o.underruns;
      return *this;
    }
  };
  static StreamStats readStream(ArvStream* stream);
  void publish(const StreamStats& current);
  StreamStats earlier_;
  uint64_t packets_per_frame_ = 0;
  std::atomic<uint64_t> own_underruns_{0};  // buffers the pool could not lend
  uint64_t frames_since_stats_ = 0;         // stream thread
};

}  // namespace handscan
