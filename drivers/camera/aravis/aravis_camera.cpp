#include "drivers/camera/aravis/aravis_camera.h"

#include <arv.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <fstream>
#include <stdexcept>

namespace handscan {
namespace {

std::string takeError(GError* e) {
  std::string s = e && e->message ? e->message : "unknown error";
  if (e) g_error_free(e);
  return s;
}

// Runs an Aravis setter; throws std::invalid_argument naming the setting on error.
template <typename F>
void set(const std::string& what, F&& f) {
  GError* e = nullptr;
  f(&e);
  if (e) throw std::invalid_argument(what + ": " + takeError(e));
}

}  // namespace

AravisCamera::AravisCamera(std::string id) : id_(std::move(id)) {}

AravisCamera::~AravisCamera() {
  close();
}

void AravisCamera::open() {
  if (state_ != CameraState::kClosed) throw std::logic_error("AravisCamera::open: not closed");
  GError* e = nullptr;
  camera_ = arv_camera_new(id_.c_str(), &e);
  if (!camera_) throw std::runtime_error("cannot open camera '" + id_ + "': " + takeError(e));
  const char* serial = arv_camera_get_device_serial_number(camera_, nullptr);
  serial_ = serial ? serial : id_;
  g_signal_connect(arv_camera_get_device(camera_), "control-lost",
                   G_CALLBACK(+[](ArvDevice* d, gpointer self) { controlLost(d, self); }), this);
  state_ = CameraState::kOpen;
}

void AravisCamera::configure(const CameraConfig& c) {
  if (state_ != CameraState::kOpen) throw std::logic_error("AravisCamera::configure: not open");
  const std::string p = "cameras." + c.name + ".";
  set(p + "width/height/offset", [&](GError** e) {
    arv_camera_set_region(camera_, c.offset_x, c.offset_y, c.width, c.height, e);
  });
  {
    // Frames of another size are refused one by one (malformed): a camera that rounds the
    // region is said here, once.
    gint x = 0, y = 0, w = 0, h = 0;
    GError* e = nullptr;
    arv_camera_get_region(camera_, &x, &y, &w, &h, &e);
    if (e) throw std::invalid_argument(p + "width/height: " + takeError(e));
    if (w != c.width || h != c.height)
      throw std::invalid_argument(p + "width/height: the camera took " + std::to_string(w) + "x" +
                                  std::to_string(h) + " (asked " + std::to_string(c.width) + "x" +
                                  std::to_string(c.height) + ")");
  }
  set(p + "pixel_format", [&](GError** e) {
    arv_camera_set_pixel_format_from_string(camera_, toString(c.pixel_format), e);
  });
  set(p + "exposure_us",
      [&](GError** e) { arv_camera_set_exposure_time(camera_, c.exposure_us, e); });
  GError* gain_error = nullptr;
  arv_camera_set_gain(camera_, c.gain_db, &gain_error);
  if (gain_error) spdlog::warn("camera {}: gain not set: {}", c.name, takeError(gain_error));
  // White balance (SFNC BalanceRatioSelector/BalanceRatio), where the camera has it: a colour
  // camera without it is told so once, a ratio of 1 asks for nothing.
  if (c.white_balance_red != 1 || c.white_balance_blue != 1) {
    if (!arv_camera_is_feature_available(camera_, "BalanceRatio", nullptr))
      throw std::invalid_argument(p + "white_balance: the camera has no BalanceRatio feature");
    for (const auto& channel :
         {std::pair{"Red", c.white_balance_red}, std::pair{"Blue", c.white_balance_blue}}) {
      const char* name = channel.first;  // (clang 14 lambdas cannot capture structured bindings)
      const double ratio = channel.second;
      set(p + "white_balance_" + (name[0] == 'R' ? "red" : "blue"), [&](GError** e) {
        arv_camera_set_string(camera_, "BalanceRatioSelector", name, e);
        if (!*e) arv_camera_set_float(camera_, "BalanceRatio", ratio, e);
      });
    }
  }
  set(p + "trigger", [&](GError** e) {
    arv_camera_set_acquisition_mode(camera_, ARV_ACQUISITION_MODE_CONTINUOUS, e);
  });
  if (c.trigger == TriggerSource::kLine)
    set(p + "trigger_line",
        [&](GError** e) { arv_camera_set_trigger(camera_, c.trigger_line.c_str(), e); });
  else if (c.trigger == TriggerSource::kSoftware)
    set(p + "trigger", [&](GError** e) { arv_camera_set_trigger(camera_, "Software", e); });
  if (arv_camera_is_gv_device(camera_)) {
    if (c.packet_size > 0)
      set(p + "packet_size",
          [&](GError** e) { arv_camera_gv_set_packet_size(camera_, c.packet_size, e); });
    else
      arv_camera_gv_auto_packet_size(camera_, nullptr);
    if (c.packet_delay > 0)
      set(p + "packet_delay",
          [&](GError** e) { arv_camera_gv_set_packet_delay(camera_, c.packet_delay, e); });
    if (!c.packet_socket)
      arv_camera_gv_set_stream_options(camera_, ARV_GV_STREAM_OPTION_PACKET_SOCKET_DISABLED);
  }
  GError* e = nullptr;
  payload_ = arv_camera_get_payload(camera_, &e);
  if (e) throw std::invalid_argument(p + "payload: " + takeError(e));
  if (!c.packet_socket) warnSocketBuffers(c.name, payload_);
  if (!pool_ || pool_->size() != static_cast<size_t>(c.buffers) ||
      pool_->buffer(0).capacity != payload_)
    pool_ = std::make_unique<BufferPool>(static_cast<size_t>(c.buffers), payload_);
  config_ = c;
  pool_->setReleaseHook([this](PooledBuffer& b) {
    // Back to the stream (any thread: arv_stream_push_buffer is thread-safe). Popping it took
    // the stream's reference; with no stream (between a loss and the reconnection) that
    // reference is dropped here, and startStream() gives the buffer a new ArvBuffer.
    std::lock_guard<std::mutex> lock(stream_mutex_);
    if (!b.driver_cookie) return;
    if (stream_)
      arv_stream_push_buffer(stream_, static_cast<ArvBuffer*>(b.driver_cookie));
    else
      g_object_unref(static_cast<ArvBuffer*>(b.driver_cookie));
  });
}

void AravisCamera::warnSocketBuffers(const std::string& name, size_t payload) {
  // Aravis sizes a stream's socket buffer (up to rmem_max) when a frame's first packet arrives;
  // until then the socket has rmem_default, and a first frame larger than that loses packets.
  auto read = [](const char* path) {
    std::ifstream in(path);
    long v = -1;
    in >> v;
    return v;
  };
  const long max = read("/proc/sys/net/core/rmem_max");
  const long def = read("/proc/sys/net/core/rmem_default");
  const auto want = static_cast<long>(2 * payload);
  if (max >= 0 && max < want)
    spdlog::warn(
        "camera {}: net.core.rmem_max is {} bytes, below two frames ({}); frames will "
        "lose packets. Run: sysctl -w net.core.rmem_max={}",
        name, max, want, std::max(want, 33554432L));
  if (def >= 0 && def < static_cast<long>(payload))
    spdlog::warn(
        "camera {}: net.core.rmem_default is {} bytes, below one frame ({}); the first "
        "frame of a session may lose packets. Run: sysctl -w net.core.rmem_default={}",
        name, def, payload, want);
}

void AravisCamera::startStream() {
  GError* e = nullptr;
  // The packets a frame takes: its data in blocks of the packet size less the IP (20), UDP (8)
  // and GVSP (8) headers, plus the leader and the trailer (GigE Vision 2.0, as Aravis counts).
  // Set before the stream thread starts, which reads it.
  packets_per_frame_ = 0;
  if (arv_camera_is_gv_device(camera_)) {
    const gint packet = arv_camera_gv_get_packet_size(camera_, nullptr);
    if (packet > 36) {
      const uint64_t block = static_cast<uint64_t>(packet) - 36;
      packets_per_frame_ = (payload_ + block - 1) / block + 2;
    }
  }
  ArvStream* s = arv_camera_create_stream(
      camera_, reinterpret_cast<ArvStreamCallback>(&AravisCamera::streamCallback), this, &e);
  if (!s)
    throw std::runtime_error("camera " + config_.name + ": cannot create stream: " + takeError(e));
  if (ARV_IS_GV_STREAM(s))
    g_object_set(s, "socket-buffer", ARV_GV_STREAM_SOCKET_BUFFER_AUTO, "packet-resend",
                 config_.packet_resend ? ARV_GV_STREAM_PACKET_RESEND_ALWAYS
                                       : ARV_GV_STREAM_PACKET_RESEND_NEVER,
                 nullptr);
  {
    std::lock_guard<std::mutex> lock(stream_mutex_);
    stream_ = s;
    for (size_t i = 0; i < pool_->size(); ++i) {
      PooledBuffer& b = pool_->buffer(i);
      if (b.driver_cookie) {
        auto* old = static_cast<ArvBuffer*>(b.driver_cookie);
        // A buffer the pipeline still reads was popped from the old stream, which handed us
        // its reference: drop that one too, it will never go back to that stream.
        if (pool_->lent(i)) g_object_unref(old);
        g_object_unref(old);
      }
      // user data: the pool index, so the callback can lend exactly this buffer.
      ArvBuffer* ab = arv_buffer_new_full(payload_, b.data, reinterpret_cast<void*>(i), nullptr);
      b.driver_cookie = ab;
      g_object_ref(ab);  // one reference stays ours, the stream takes the other
      // A buffer the pipeline still reads (after a reconnect) joins when it is let go.
      if (!pool_->lent(i)) arv_stream_push_buffer(s, ab);
    }
  }
  arv_camera_start_acquisition(camera_, &e);
  if (e)
    throw std::runtime_error("camera " + config_.name +
                             ": cannot start acquisition: " + takeError(e));
}

void AravisCamera::start(FrameSink* sink, int index) {
  if (state_ != CameraState::kOpen || !pool_)
    throw std::logic_error("AravisCamera::start: not configured");
  sink_ = sink;
  index_ = index;
  startStream();
  state_ = CameraState::kStreaming;
}

void AravisCamera::streamCallback(void* self_ptr, int type, ArvBuffer* buffer) {
  if (type != ARV_STREAM_CALLBACK_TYPE_BUFFER_DONE) return;
  auto* self = static_cast<AravisCamera*>(self_ptr);
  // Capture edge: stamp, wrap, enqueue; nothing else on Aravis's stream thread.
  const int64_t host = monotonicNowNs();
  ArvBuffer* b = arv_stream_pop_buffer(self->stream_);
  if (!b) return;
  (void)buffer;
  const size_t index = reinterpret_cast<size_t>(arv_buffer_get_user_data(b));
  const ArvBufferStatus status = arv_buffer_get_status(b);
  // Aravis's statistics, by name, at every lost frame and every 16th completed one (and at
  // stop): not ten lookups on the capture edge for every frame.
  if (status != ARV_BUFFER_STATUS_SUCCESS || ++self->frames_since_stats_ % 16 == 0)
    self->publish(readStream(self->stream_));
  if (status != ARV_BUFFER_STATUS_SUCCESS) {
    // Each frame lost under exactly one cause. A frame cut short by stopping the stream
    // (aborted) belongs to no session any more and is not counted.
    switch (status) {
      case ARV_BUFFER_STATUS_MISSING_PACKETS:
      case ARV_BUFFER_STATUS_WRONG_PACKET_ID:
        self->counters_.incomplete++;
        break;
      case ARV_BUFFER_STATUS_TIMEOUT:
        self->counters_.timeouts++;
        break;
      case ARV_BUFFER_STATUS_SIZE_MISMATCH:
        self->counters_.malformed++;
        break;
      case ARV_BUFFER_STATUS_ABORTED:
        break;
      default:
        self->counters_.dropped++;
    }
    arv_stream_push_buffer(self->stream_, b);
    return;
  }
  // A frame of another size than configured (a camera reconfigured behind our back, a
  // payload cut short) would be read past its pixels or recorded unreadable: refused, counted.
  size_t received = 0;
  arv_buffer_get_data(b, &received);
  const size_t w = arv_buffer_get_image_width(b), h = arv_buffer_get_image_height(b);
  const size_t want = w * h * static_cast<size_t>(bytesPerPixel(self->config_.pixel_format));
  if (static_cast<int>(w) != self->config_.width || static_cast<int>(h) != self->config_.height ||
      received < want) {
    self->counters_.malformed++;
    arv_stream_push_buffer(self->stream_, b);
    return;
  }
  BufferRef ref = self->pool_->adopt(index);
  if (!ref) {  // cannot happen: the stream only holds buffers nobody borrows
    arv_stream_push_buffer(self->stream_, b);
    self->own_underruns_++;
    self->counters_.underruns++;
    return;
  }
  PooledBuffer* pb = ref.get();
  pb->width = static_cast<int>(arv_buffer_get_image_width(b));
  pb->height = static_cast<int>(arv_buffer_get_image_height(b));
  pb->format = self->config_.pixel_format;
  pb->size = static_cast<size_t>(pb->width) * pb->height * bytesPerPixel(pb->format);
  FrameRef f;
  f.camera = self->index_;
  f.frame_id = arv_buffer_get_frame_id(b);
  f.camera_timestamp_ns = static_cast<int64_t>(arv_buffer_get_timestamp(b));
  f.host_timestamp_ns = host;
  f.discontinuity = self->discontinuity_.exchange(false);
  f.buffer = std::move(ref);
  self->counters_.completed++;
  self->sink_->onFrame(std::move(f));
}

AravisCamera::StreamStats AravisCamera::readStream(ArvStream* stream) {
  StreamStats t;
  if (!stream) return t;
  auto info = [stream](const char* name) {
    return arv_stream_get_info_uint64_by_name(stream, name);
  };
  t.underruns = info("n_underruns");
  if (!ARV_IS_GV_STREAM(stream)) return t;
  t.closed = info("n_completed_buffers") + info("n_failures") + info("n_aborted");
  t.received = info("n_received_packets");
  // Duplicates, error packets and packets of no frame (late, or no buffer) land in none.
  const uint64_t outside =
      info("n_duplicated_packets") + info("n_error_packets") + info("n_ignored_packets");
  t.in_frames = t.received > outside ? t.received - outside : 0;
  t.resend_requests = info("n_resend_requests");
  t.resent = info("n_resent_packets");
  return t;
}

void AravisCamera::publish(const StreamStats& now) {
  const StreamStats& e = earlier_;
  counters_.underruns = e.underruns + now.underruns + own_underruns_.load();
  counters_.packets_received = e.received + now.received;
  counters_.resend_requests = e.resend_requests + now.resend_requests;
  counters_.packets_resent = e.resent + now.resent;
  // What the closed frames needed less what landed in frames: exact once the stream is
  // stopped; while it runs, the open frame's packets make it short by at most one frame's.
  const uint64_t needed = (e.closed + now.closed) * packets_per_frame_,
                 got = e.in_frames + now.in_frames;
  counters_.packets_missing = needed > got ? needed - got : 0;
}

void AravisCamera::controlLost(void*, void* self_ptr) {
  auto* self = static_cast<AravisCamera*>(self_ptr);
  if (self->state_ != CameraState::kStreaming || self->reconnecting_.exchange(true)) return;
  spdlog::warn("camera {}: control lost; the session goes on without it", self->config_.name);
  self->state_ = CameraState::kLost;
  if (self->sink_) self->sink_->onStateChange(self->index_, CameraState::kLost);
  if (self->reconnect_.joinable()) self->reconnect_.detach();
  self->reconnect_ = std::thread([self] { self->reconnectLoop(); });
}

void AravisCamera::stopStream() {
  if (camera_) arv_camera_stop_acquisition(camera_, nullptr);
  ArvStream* s;
  StreamStats last;
  {
    std::lock_guard<std::mutex> lock(stream_mutex_);
    s = stream_;
    last = readStream(s);
    publish(last);
    stream_ = nullptr;
  }
  if (!s) return;
  g_object_unref(s);  // joins the stream thread
  // The next stream's statistics start at 0: what this one counted carries on.
  earlier_ += last;
  publish(StreamStats{});
}

void AravisCamera::reconnectLoop() {
  while (!quit_ && state_ == CameraState::kLost) {
    std::this_thread::sleep_for(std::chrono::seconds(1));
    try {
      stopStream();
      if (camera_) g_object_unref(camera_);
      camera_ = nullptr;
      GError* e = nullptr;
      camera_ = arv_camera_new(id_.c_str(), &e);
      if (!camera_) {
        takeError(e);
        continue;
      }
      g_signal_connect(arv_camera_get_device(camera_), "control-lost",
                       G_CALLBACK(+[](ArvDevice* d, gpointer self) { controlLost(d, self); }),
                       this);
      state_ = CameraState::kOpen;
      configure(config_);
      discontinuity_ = true;
      startStream();
      state_ = CameraState::kStreaming;
      counters_.reconnects++;
      if (sink_) sink_->onStateChange(index_, CameraState::kStreaming);
      spdlog::info("camera {}: reconnected", config_.name);
    } catch (const std::exception& ex) {
      spdlog::warn("camera {}: reconnect failed: {}", config_.name, ex.what());
      state_ = CameraState::kLost;
    }
  }
  reconnecting_ = false;
}

void AravisCamera::softwareTrigger() {
  if (camera_ && state_ == CameraState::kStreaming) arv_camera_software_trigger(camera_, nullptr);
}

void AravisCamera::stop() {
  quit_ = true;
  if (reconnect_.joinable()) reconnect_.join();
  quit_ = false;
  if (state_ == CameraState::kStreaming || state_ == CameraState::kLost) {
    stopStream();  // publishes the stream's last statistics
    state_ = CameraState::kOpen;
  }
}

void AravisCamera::close() {
  stop();
  if (camera_) {
    g_object_unref(camera_);
    camera_ = nullptr;
  }
  if (pool_) {
    for (size_t i = 0; i < pool_->size(); ++i)
      if (pool_->buffer(i).driver_cookie) {
        g_object_unref(static_cast<ArvBuffer*>(pool_->buffer(i).driver_cookie));
        pool_->buffer(i).driver_cookie = nullptr;
      }
  }
  state_ = CameraState::kClosed;
}

}  // namespace handscan
