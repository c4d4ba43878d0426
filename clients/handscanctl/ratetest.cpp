#include "clients/handscanctl/ratetest.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <stdexcept>

#include "clients/handscanctl/format.h"
#include "clients/handscanctl/interrupt.h"

namespace handscan::ctl {
namespace {

constexpr size_t kMaxSteps = 1000;

std::string hzName(double hz) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", hz);
  return b;
}

uint64_t underrunsOf(const v1::Status& st) {
  uint64_t n = 0;
  for (const auto& c : st.cameras())
    n += c.underruns();
  return n;
}

// What a counter grew by; a counter that went down was reset, and counts from 0.
uint64_t grew(uint64_t before, uint64_t after) {
  return after >= before ? after - before : after;
}

bool showsSession(const v1::Status& st, const std::string& name) {
  return st.has_session() && st.session().name() == name;
}

}  // namespace

std::vector<double> sweepRates(double from_hz, double to_hz, double step_hz) {
  if (!(from_hz > 0) || !std::isfinite(from_hz))
    throw std::invalid_argument("--from: expected a rate > 0 Hz (got " + hzName(from_hz) + ")");
  if (!(step_hz > 0) || !std::isfinite(step_hz))
    throw std::invalid_argument("--step: expected a rate > 0 Hz (got " + hzName(step_hz) + ")");
  if (!(to_hz >= from_hz) || !std::isfinite(to_hz))
    throw std::invalid_argument("--to: expected a rate >= --from " + hzName(from_hz) + " Hz (got " +
                                hzName(to_hz) + ")");
  const double n = std::floor((to_hz - from_hz) / step_hz + 1e-9) + 1;
  if (n > kMaxSteps)
    throw std::invalid_argument("--step: " + hzName(step_hz) + " Hz from " + hzName(from_hz) +
                                " to " + hzName(to_hz) + " Hz makes more than " +
                                std::to_string(kMaxSteps) + " steps");
  std::vector<double> rates;
  for (size_t i = 0; i < static_cast<size_t>(n); ++i)
    // Rounded to 1e-9 Hz: 0.1 + 2 * 0.1 is 0.3, not 0.30000000000000004.
    rates.push_back(std::round((from_hz + static_cast<double>(i) * step_hz) * 1e9) / 1e9);
  return rates;
}

RatetestStep makeStep(double rate_hz, bool stages_given, const v1::SessionInfo& done,
                      const v1::Status* before, const v1::Status* near_end,
                      const v1::Status* after) {
  RatetestStep s;
  s.rate_hz = rate_hz;
  s.stages_given = stages_given;
  s.session = done.name();
  s.state = done.state();
  s.error = done.error();
  s.triggers = done.triggers();
  s.complete = done.complete();
  s.partial = done.partial();
  s.processed = done.processed();
  s.skipped = done.skipped();
  s.store_dropped = done.store_dropped();
  if (near_end && !showsSession(*near_end, done.name())) near_end = nullptr;
  if (after && !showsSession(*after, done.name())) after = nullptr;
  // The latest status of this session: once finished, its counters are the last ones.
  const v1::Status* last = after ? after : near_end;
  if (const v1::Status* window = near_end ? near_end : after) {
    s.lateness = window->trigger_lateness();
    s.stages.assign(window->stages().begin(), window->stages().end());
  }
  s.drops.set_assembler(s.partial);
  s.drops.set_stage(s.skipped);
  s.drops.set_store(s.store_dropped);
  if (last) {
    s.have_status = true;
    const v1::Status none;
    const v1::Status& b = before ? *before : none;
    s.underruns = grew(underrunsOf(b), underrunsOf(*last));
    s.drops.set_camera(grew(b.drops().camera(), last->drops().camera()));
    s.drops.set_subscriber(grew(b.drops().subscriber(), last->drops().subscriber()));
  }
  return s;
}

bool zeroDrop(const RatetestStep& s) {
  return s.state == v1::SESSION_STATE_FINISHED && s.triggers > 0 && s.complete == s.triggers &&
         s.partial == 0 && s.underruns == 0 && s.store_dropped == 0 &&
         (!s.stages_given || (s.processed == s.triggers && s.skipped == 0));
}

double stageLatencyP99Ms(const RatetestStep& s) {
  double p99 = 0;
  for (const auto& st : s.stages)
    p99 = std::max(p99, st.p99_ms());
  return p99;
}

double highestZeroDropHz(const std::vector<RatetestStep>& steps) {
  double best = 0;
  for (const auto& s : steps) {
    if (!zeroDrop(s)) break;
    best = s.rate_hz;
  }
  return best;
}

std::string stepHeader() {
  char b[256];
  std::snprintf(b, sizeof b, "%8s %9s %9s %8s %8s %9s %-22s %9s %9s  %s\n", "rate Hz", "triggers",
                "complete", "partial", "skipped", "underrun", " drops cam/asm/stg/st", "late p99",
                "stage p99", "result");
  return b;
}

std::string stepLine(const RatetestStep& s) {
  char drops[96];
  std::snprintf(drops, sizeof drops, " %llu/%llu/%llu/%llu",
                static_cast<unsigned long long>(s.drops.camera()),
                static_cast<unsigned long long>(s.drops.assembler()),
                static_cast<unsigned long long>(s.drops.stage()),
                static_cast<unsigned long long>(s.drops.store()));
  std::string result = zeroDrop(s) ? "zero-drop" : "DROPS";
  if (s.state != v1::SESSION_STATE_FINISHED)
    result = "session " + sessionStateName(s.state) + (s.error.empty() ? "" : ": " + s.error);
  char b[512];
  std::snprintf(
      b, sizeof b, "%8.1f %9llu %9llu %8llu %8llu %9llu %-22s %6.0f us %6.1f ms  %s\n", s.rate_hz,
      static_cast<unsigned long long>(s.triggers), static_cast<unsigned long long>(s.complete),
      static_cast<unsigned long long>(s.partial), static_cast<unsigned long long>(s.skipped),
      static_cast<unsigned long long>(s.underruns), drops, s.lateness.p99_us(),
      stageLatencyP99Ms(s), result.c_str());
  return b;
}

std::string answerLine(double highest_hz) {
  char b[96];
  std::snprintf(b, sizeof b, "ratetest: highest zero-drop rate: %.1f Hz%s\n", highest_hz,
                highest_hz > 0 ? "" : " (no rate was zero-drop)");
  return b;
}

nlohmann::ordered_json stepJson(const RatetestStep& s) {
  nlohmann::ordered_json stages = nlohmann::ordered_json::array();
  for (const auto& st : s.stages)
    stages.push_back({{"stage", st.stage()},
                      {"count", st.count()},
                      {"p50_ms", st.p50_ms()},
                      {"p99_ms", st.p99_ms()}});
  return {
      {"rate_hz", s.rate_hz},
      {"session", s.session},
      {"state", v1::SessionState_Name(s.state)},
      {"error", s.error},
      {"zero_drop", zeroDrop(s)},
      {"triggers", s.triggers},
      {"complete", s.complete},
      {"partial", s.partial},
      {"processed", s.processed},
      {"skipped", s.skipped},
      {"store_dropped", s.store_dropped},
      {"underruns", s.underruns},
      {"drops",
       {{"camera", s.drops.camera()},
        {"assembler", s.drops.assembler()},
        {"stage", s.drops.stage()},
        {"store", s.drops.store()},
        {"subscriber", s.drops.subscriber()}}},
      {"trigger_lateness_us",
       {{"p50", s.lateness.p50_us()}, {"p99", s.lateness.p99_us()}, {"max", s.lateness.max_us()}}},
      {"stages", stages},
      {"stage_latency_p99_ms", stageLatencyP99Ms(s)},
  };
}

nlohmann::ordered_json ratetestJson(const std::vector<RatetestStep>& steps) {
  nlohmann::ordered_json arr = nlohmann::ordered_json::array();
  for (const auto& s : steps)
    arr.push_back(stepJson(s));
  return {{"steps", arr}, {"highest_zero_drop_hz", highestZeroDropHz(steps)}};
}

int runRatetest(Connection& conn, Io& io, const RatetestOptions& o) {
  const std::vector<double> rates = sweepRates(o.from_hz, o.to_hz, o.step_hz);
  if (!(o.hold_s > 0)) throw std::invalid_argument("--hold: expected a number of seconds > 0");
  const bool json = conn.options().json;
  // With --json the steps go to stderr on a terminal, so that stdout holds the one document.
  std::ostream* lines = json ? (io.err_tty ? &io.err : nullptr) : &io.out;
  InterruptGuard guard;
  const std::string stamp = std::to_string(static_cast<long long>(std::time(nullptr)));
  std::vector<RatetestStep> steps;
  if (lines) *lines << stepHeader() << std::flush;
  for (size_t i = 0; i < rates.size(); ++i) {
    if (i > 0 && o.settle_s > 0 && !sleepUnlessInterrupted(o.settle_s)) break;
    if (InterruptGuard::interrupted()) break;
    const v1::Status before =
        conn.call(conn.monitor(), &v1::Monitor::Stub::GetStatus, v1::GetStatusRequest{});
    v1::StartSessionRequest req;
    req.set_name("ratetest-" + stamp + "-" + hzName(rates[i]));
    req.set_rate_hz(rates[i]);
    req.set_duration_s(o.hold_s);
    req.set_transient(true);
    // The daemon groups the sweep's steps by it (its web page plots the last sweep).
    (*req.mutable_metadata())["ratetest"] = stamp;
    for (const auto& st : o.stages)
      req.add_stages(st);
    conn.call(conn.control(), &v1::Control::Stub::StartSession, req);
    const auto start = std::chrono::steady_clock::now();
    auto elapsed = [&] {
      return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    };
    // GetStatus from this long before the planned end: the lateness and latency windows then
    // cover the hold at its rate.
    const double near_end_s = std::max(0.0, o.hold_s - std::max(1.0, 2 * o.poll_s));
    const double give_up_s = o.hold_s + std::max(60.0, 3 * conn.timeout());
    v1::GetSessionRequest get;
    get.set_name(req.name());
    v1::SessionInfo info;
    v1::Status near_end;
    bool have_near_end = false;
    for (;;) {
      if (!sleepUnlessInterrupted(o.poll_s) || elapsed() > give_up_s) {
        const bool interrupted = InterruptGuard::interrupted();
        conn.call(conn.control(), &v1::Control::Stub::StopSession, v1::StopSessionRequest{},
                  conn.longTimeout());
        throw std::runtime_error(interrupted ? "interrupted; session " + req.name() + " stopped"
                                             : "session " + req.name() + " did not finish " +
                                                   fixed(give_up_s - o.hold_s, 0) +
                                                   " s after its hold; stopped");
      }
      info = conn.call(conn.control(), &v1::Control::Stub::GetSession, get);
      if (sessionEnded(info.state())) break;
      if (elapsed() >= near_end_s) {
        v1::Status st =
            conn.call(conn.monitor(), &v1::Monitor::Stub::GetStatus, v1::GetStatusRequest{});
        if (st.session_running() && showsSession(st, req.name())) {
          near_end = std::move(st);
          have_near_end = true;
        }
      }
    }
    const v1::Status after =
        conn.call(conn.monitor(), &v1::Monitor::Stub::GetStatus, v1::GetStatusRequest{});
    steps.push_back(makeStep(rates[i], !o.stages.empty(), info, &before,
                             have_near_end ? &near_end : nullptr, &after));
    if (lines) *lines << stepLine(steps.back()) << std::flush;
    if (!zeroDrop(steps.back()) && !o.all) break;
  }
  if (InterruptGuard::interrupted()) throw std::runtime_error("interrupted");
  const double best = highestZeroDropHz(steps);
  if (json)
    io.out << ratetestJson(steps).dump() << "\n";
  else
    io.out << answerLine(best);
  return best > 0 ? 0 : 1;
}

}  // namespace handscan::ctl
