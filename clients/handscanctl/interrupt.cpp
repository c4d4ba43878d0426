#include "clients/handscanctl/interrupt.h"

#include <signal.h>

#include <chrono>

namespace handscan::ctl {
namespace {

std::atomic<bool> g_interrupted{false};
struct sigaction g_old_int {
}, g_old_term{};

// A second signal ends the process the default way (a wait that does not return).
void onSignal(int sig) {
  if (g_interrupted.exchange(true)) {
    signal(sig, SIG_DFL);
    raise(sig);
  }
}

constexpr auto kPoll = std::chrono::milliseconds(20);

}  // namespace

InterruptGuard::InterruptGuard() {
  g_interrupted = false;
  struct sigaction sa {};
  sa.sa_handler = onSignal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, &g_old_int);
  sigaction(SIGTERM, &sa, &g_old_term);
}

InterruptGuard::~InterruptGuard() {
  sigaction(SIGINT, &g_old_int, nullptr);
  sigaction(SIGTERM, &g_old_term, nullptr);
}

bool InterruptGuard::interrupted() {
  return g_interrupted.load();
}

bool sleepUnlessInterrupted(double seconds) {
  const auto end = std::chrono::steady_clock::now() +
                   std::chrono::microseconds(static_cast<int64_t>(seconds * 1e6));
  while (std::chrono::steady_clock::now() < end) {
    if (g_interrupted) return false;
    std::this_thread::sleep_for(std::min<std::chrono::steady_clock::duration>(
        kPoll, end - std::chrono::steady_clock::now()));
  }
  return !g_interrupted;
}

StreamCanceller::StreamCanceller(grpc::ClientContext* ctx, double duration_s) {
  const auto start = std::chrono::steady_clock::now();
  const auto limit = std::chrono::microseconds(static_cast<int64_t>(duration_s * 1e6));
  watcher_ = std::jthread([this, ctx, start, limit, duration_s](std::stop_token stop) {
    while (!stop.stop_requested()) {
      if (g_interrupted) {
        by_interrupt_ = true;
        ctx->TryCancel();
        return;
      }
      if (duration_s > 0 && std::chrono::steady_clock::now() - start >= limit) {
        by_duration_ = true;
        ctx->TryCancel();
        return;
      }
      std::this_thread::sleep_for(kPoll);
    }
  });
}

StreamCanceller::~StreamCanceller() {
  watcher_.request_stop();
  if (watcher_.joinable()) watcher_.join();
}

}  // namespace handscan::ctl
