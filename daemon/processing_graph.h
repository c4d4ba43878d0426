// The processing of frame sets as a oneTBB flow graph: a worker node (concurrency-limited,
// the stages run inside it, themselves parallel over cameras), a sequencer so that results
// leave in trigger order, and a serial output node. At most `max_in_flight` sets are being
// processed; when full, the newest set is skipped (not processed) and counted: the capture
// edge never waits. Skipping costs no recording: the session store has every set already.
#pragma once

#include <tbb/flow_graph.h>
#include <tbb/task_scheduler_observer.h>

#include <atomic>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "daemon/frame_set_result.h"

namespace handscan {

// A pluggable stage. \context process() runs on oneTBB workers, several sets at a time.
class FrameSetStage {
 public:
  virtual ~FrameSetStage() = default;
  virtual std::string name() const = 0;
  virtual void process(const FrameSet& set, FrameSetResult& result) = 0;
};

// Mean level and bright-dot count per image (sampled every 4th row), parallel over cameras:
// proves the plumbing until the marker and one-shot stages land.
class FrameStatsStage : public FrameSetStage {
 public:
  std::string name() const override { return "frame-stats"; }
  void process(const FrameSet& set, FrameSetResult& result) override;
};
FrameStats computeFrameStats(const PooledBuffer& image);

struct GraphCounters {
  std::atomic<uint64_t> submitted{0};
  std::atomic<uint64_t> processed{0};
  std::atomic<uint64_t> skipped_full{0};  // sets the stages did not take (max_in_flight)
};

// While it lives, oneTBB's worker threads run at a higher nice value as they join the pool: the
// live stages take the cores that are left over, after the capture threads and the session
// store's writers. A worker gets its old value back when it leaves the pool (raising nice needs
// no privilege; lowering it back may, and is skipped where refused).
class BackgroundWorkers : public tbb::task_scheduler_observer {
 public:
  explicit BackgroundWorkers(int nice);
  ~BackgroundWorkers() override { observe(false); }
  void on_scheduler_entry(bool is_worker) override;
  void on_scheduler_exit(bool is_worker) override;

 private:
  int nice_;
};

// \context submit() from the assembler thread only; `sink` runs serially on a oneTBB worker.
class ProcessingGraph {
 public:
  using Sink = std::function<void(FrameSetResult&&)>;
  ProcessingGraph(std::vector<std::unique_ptr<FrameSetStage>> stages, size_t max_in_flight,
                  size_t concurrency, Sink sink);
  ~ProcessingGraph();

  void submit(FrameSet&& set);
  void drain();  // waits until every submitted set has left the sink
  const GraphCounters& counters() const { return counters_; }
  std::vector<std::string> stageNames() const;
  size_t inFlight() const { return in_flight_.load(); }

 private:
  struct Job {
    size_t index = 0;  // sequencer order: every set, dropped or not
    FrameSet set;
    bool skipped = false;
    FrameSetResult result;
  };
  using JobPtr = std::shared_ptr<Job>;

  std::vector<std::unique_ptr<FrameSetStage>> stages_;
  size_t max_in_flight_;
  Sink sink_;
  tbb::flow::graph graph_;
  std::unique_ptr<tbb::flow::function_node<JobPtr, JobPtr>> work_;
  std::unique_ptr<tbb::flow::sequencer_node<JobPtr>> order_;
  std::unique_ptr<tbb::flow::function_node<JobPtr>> out_;
  std::atomic<size_t> in_flight_{0};
  size_t next_index_ = 0;
  GraphCounters counters_;
};

}  // namespace handscan
