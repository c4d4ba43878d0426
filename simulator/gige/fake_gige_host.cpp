#include "simulator/gige/fake_gige_host.h"

#include <arpa/inet.h>
#include <arv.h>
#include <ifaddrs.h>
#include <netinet/in.h>
#include <poll.h>
#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <mutex>
#include <opencv2/core.hpp>
#include <stdexcept>

#include "core/calibration.h"
#include "drivers/camera/sim/sim_frame_source.h"
#include "drivers/trigger/wire_trigger_line.h"

namespace handscan::sim {

std::vector<std::string> loopbackAddresses(const std::string& base, int count) {
  in_addr a{};
  if (inet_pton(AF_INET, base.c_str(), &a) != 1)
    throw std::invalid_argument("--base-address: not an IPv4 address: '" + base + "'");
  const uint32_t h = ntohl(a.s_addr);
  if ((h >> 24) != 127 || (h & 0xff) == 0 || (h & 0xff) + static_cast<uint32_t>(count) - 1 > 254)
    throw std::invalid_argument("--base-address: " + base + " + " + std::to_string(count) +
                                " cameras must stay inside 127.0.0.0/8 (last octet 1..254)");
  std::vector<std::string> out;
  for (int i = 0; i < count; ++i) {
    in_addr x{htonl(h + static_cast<uint32_t>(i))};
    char buf[INET_ADDRSTRLEN];
    inet_ntop(AF_INET, &x, buf, sizeof buf);
    out.emplace_back(buf);
  }
  return out;
}

bool addressOnInterface(const std::string& address) {
  ifaddrs* list = nullptr;
  if (getifaddrs(&list) != 0) return false;
  bool found = false;
  for (ifaddrs* i = list; i && !found; i = i->ifa_next) {
    if (!i->ifa_addr || i->ifa_addr->sa_family != AF_INET) continue;
    char buf[INET_ADDRSTRLEN];
    inet_ntop(AF_INET, &reinterpret_cast<sockaddr_in*>(i->ifa_addr)->sin_addr, buf, sizeof buf);
    found = address == buf;
  }
  freeifaddrs(list);
  return found;
}

LoopbackAddresses::LoopbackAddresses(const std::vector<std::string>& addresses) {
  for (const auto& a : addresses) {
    if (addressOnInterface(a)) continue;
    const std::string cmd = "ip addr add " + a + "/8 dev lo";
    if (geteuid() == 0 && std::system((cmd + " 2>/dev/null").c_str()) == 0 && addressOnInterface(a))
      added_.push_back(a);
    else
      missing_.push_back(cmd);
  }
}

LoopbackAddresses::~LoopbackAddresses() {
  for (const auto& a : added_)
    if (std::system(("ip addr del " + a + "/8 dev lo 2>/dev/null").c_str()) != 0)
      std::fprintf(stderr, "could not remove loopback address %s: ip addr del %s/8 dev lo\n",
                   a.c_str(), a.c_str());
}

namespace {
void softwareTrigger(ArvFakeCamera* fake) {
  arv_fake_camera_write_register(
      fake, ARV_FAKE_CAMERA_REGISTER_FRAME_START_OFFSET + ARV_FAKE_CAMERA_REGISTER_TRIGGER_SOFTWARE,
      1);
}
}  // namespace

struct FakeGigeHost::Camera {
  ArvGvFakeCamera* gv = nullptr;
  ArvFakeCamera* fake = nullptr;
  std::vector<cv::Mat> frames, unlit;  // per pose: projector lit, projector off
  struct Pulse {
    uint64_t seq;
    int64_t real_us;  // g_get_real_time() when the wire pulsed
    bool lit;
  };
  std::mutex mutex;
  std::deque<Pulse> pending;  // pulses not answered yet, oldest first
  uint64_t last = 0;
  uint64_t late = 0;     // pulses answered after the next one had come (the thread was late)
  uint64_t dropped = 0;  // pulses dropped because more than kMaxLatched were waiting
  bool primed = false;   // sent its priming frame since acquisition started
  // A real camera latches its trigger input and stamps the exposure with the time it began;
  // the fake camera's trigger register holds one bit and is read once per slot. So that a
  // camera thread that stalls for a slot or two (it shares the host's cores) answers every
  // pulse, each frame answers the oldest waiting pulse, carries that pulse's time, and sets the
  // register again while pulses are waiting. Beyond a few waiting pulses the camera is
  // overrun, as a real one would be: the oldest are dropped.
  static constexpr size_t kMaxLatched = 4;

  static void fill(ArvBuffer* buffer, void* data, guint32, guint32, ArvPixelFormat) {
    auto* self = static_cast<Camera*>(data);
    uint64_t seq;
    bool lit = true;
    int64_t stamp_us = -1;
    bool more = false;
    {
      const int64_t now = g_get_real_time();
      std::lock_guard<std::mutex> lock(self->mutex);
      while (self->pending.size() > kMaxLatched) {
        self->pending.pop_front();
        self->dropped++;
      }
      if (self->pending.empty()) {  // the priming frame
        seq = self->last + 1;
      } else {
        const Pulse p = self->pending.front();
        self->pending.pop_front();
        seq = p.seq;
        lit = p.lit;
        stamp_us = p.real_us;
        // The next pulse is waiting too: without the latch the two would have made one frame.
        if (!self->pending.empty() && self->pending.front().real_us + 1000 < now) self->late++;
        more = !self->pending.empty();
      }
      self->last = seq;
    }
    if (stamp_us >= 0) {
      arv_buffer_set_timestamp(buffer, static_cast<guint64>(stamp_us) * 1000);
      arv_buffer_set_system_timestamp(buffer, static_cast<guint64>(stamp_us) * 1000);
    }
    // The register was cleared before this frame; a waiting pulse needs the next slot.
    if (more) softwareTrigger(self->fake);
    // The size the buffer reports is 0 before anything was received: use the image size.
    size_t size = 0;
    auto* dst = static_cast<uint8_t*>(const_cast<void*>(arv_buffer_get_data(buffer, &size)));
    const size_t w = arv_buffer_get_image_width(buffer), h = arv_buffer_get_image_height(buffer);
    const auto& set = lit ? self->frames : self->unlit;
    const cv::Mat& src = set[seq % set.size()];
    const size_t bytes = std::min(w * h * src.elemSize(), src.total() * src.elemSize());
    if (dst) std::memcpy(dst, src.data, bytes);
  }
};

FakeGigeHost::FakeGigeHost(const FakeGigeOptions& o) : options_(o) {
  addresses_ = loopbackAddresses(o.base_address, o.cameras);
  const RigCalibration rig = loadRig(o.clip / "rig.yaml");
  if (static_cast<int>(rig.cameras.size()) < o.cameras)
    throw std::invalid_argument("--cameras: the clip has only " +
                                std::to_string(rig.cameras.size()) + " cameras");
  std::vector<std::string> names;
  for (int i = 0; i < o.cameras; ++i)
    names.push_back(rig.cameras[static_cast<size_t>(i)].name);
  const SimFrameSource source(o.clip, names, o.poses);
  if (o.realtime) {
    // Real cameras have their own hardware; these share the host's cores with the daemon. The
    // camera threads Aravis starts inherit this thread's SCHED_FIFO, so a busy daemon does not
    // make them miss (and merge) triggers.
    sched_param sp{};
    sp.sched_priority = 70;
    const int rc = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
    realtime_ = rc == 0;
    if (rc != 0)
      std::fprintf(stderr, "simrig: SCHED_FIFO not permitted (%s); cameras run SCHED_OTHER\n",
                   std::strerror(rc));
    // Paged-out code or frames stall a camera thread for tens of ms (pulses merge).
    if (mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT) != 0)
      std::fprintf(stderr, "simrig: mlockall not permitted (%s)\n", std::strerror(errno));
  }
  for (int i = 0; i < o.cameras; ++i) {
    auto cam = std::make_unique<Camera>();
    for (int k = 0; k < source.poses(); ++k) {
      cam->frames.push_back(source.frame(i, static_cast<uint64_t>(k), true));
      cam->unlit.push_back(source.frame(i, static_cast<uint64_t>(k), false));
    }
    const std::string serial = "SIMRIG" + std::to_string(i);
    cam->gv = arv_gv_fake_camera_new(addresses_[static_cast<size_t>(i)].c_str(), serial.c_str());
    if (!cam->gv || !arv_gv_fake_camera_is_running(cam->gv))
      throw std::runtime_error("fake camera at " + addresses_[static_cast<size_t>(i)] +
                               ": cannot start (is the address on an interface, port 3956 free?)");
    cam->fake = arv_gv_fake_camera_get_fake_camera(cam->gv);
    // The fake camera looks for a software trigger once per slot of this frequency (25 Hz by
    // default) and spins through the last millisecond of each slot: fast slots cost a core
    // per camera, slow ones delay (and merge) triggers.
    arv_fake_camera_set_trigger_frequency(cam->fake, o.poll_hz);
    arv_fake_camera_set_fill_pattern(cam->fake, &Camera::fill, cam.get());
    serials_.push_back(serial);
    cameras_.push_back(std::move(cam));
  }
  socket_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  if (o.socket_path.size() >= sizeof addr.sun_path)
    throw std::invalid_argument("--socket: path too long");
  std::memcpy(addr.sun_path, o.socket_path.c_str(), o.socket_path.size() + 1);
  ::unlink(o.socket_path.c_str());
  if (::bind(socket_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0)
    throw std::runtime_error("--socket: cannot bind " + o.socket_path + ": " +
                             std::strerror(errno));
  int big = 1 << 20;
  setsockopt(socket_, SOL_SOCKET, SO_RCVBUF, &big, sizeof big);
}

FakeGigeHost::~FakeGigeHost() {
  if (socket_ >= 0) {
    ::close(socket_);
    ::unlink(options_.socket_path.c_str());
  }
  for (auto& c : cameras_)
    if (c->gv) g_object_unref(c->gv);
}

uint64_t FakeGigeHost::sum(uint64_t Camera::*counter) const {
  uint64_t n = 0;
  for (const auto& c : cameras_) {
    std::lock_guard<std::mutex> lock(c->mutex);
    n += (*c).*counter;
  }
  return n;
}

uint64_t FakeGigeHost::latePulses() const {
  return sum(&Camera::late);
}

uint64_t FakeGigeHost::droppedPulses() const {
  return sum(&Camera::dropped);
}

void FakeGigeHost::run(const std::atomic<bool>& quit) {
  while (!quit.load()) {
    prime();
    pollfd p{socket_, POLLIN, 0};
    if (::poll(&p, 1, 10) <= 0) continue;
    WirePulse w;
    if (::recv(socket_, &w, sizeof w, 0) != static_cast<ssize_t>(sizeof w) ||
        w.magic != WirePulse{}.magic)
      continue;
    ++pulses_;
    for (auto& c : cameras_) {
      {
        std::lock_guard<std::mutex> lock(c->mutex);
        c->pending.push_back({w.seq, g_get_real_time(), w.projector != 0});
      }
      softwareTrigger(c->fake);
    }
  }
}

void FakeGigeHost::prime() {
  // Until an ArvGvFakeCamera has sent its first frame it looks at its registers only every
  // 100 ms, so the first pulses of a session would merge. One trigger as soon as acquisition
  // starts puts it on its trigger slots; the daemon drops that frame (it precedes the first
  // pulse), as it drops anything a camera sends while armed.
  for (auto& c : cameras_) {
    const bool acquiring = arv_fake_camera_get_acquisition_status(c->fake) != 0;
    if (acquiring && !c->primed) softwareTrigger(c->fake);
    c->primed = acquiring;
  }
}

}  // namespace handscan::sim
