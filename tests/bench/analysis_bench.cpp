// The analysis stages at the paper's scale (155,106 shape points, 2,298 poses).
//
// PPP carving (processing/analysis/ppp.h), against issue 13's goal of 15 minutes for the study:
// BM_PppCarvingPaperScale runs a ShapeCarver on the simulated rig (10 scanner cameras of 39,
// 1600 × 1200, f ≈ 2667 px, 520 mm from the volume centre) and the simulator's 18-segment hand
// (bench/carving_scene.h): observe() on kCarveSample poses, candidates() once, carve() on
// the same poses, each call timed, projected to 2,298 poses. The depth maps are a bank of
// kCarveBank poses rendered once before the timing and cycled (pose p is bank pose p % bank), as
// rendering is not what is measured. voxel_mm is the Arg (µm), chosen so that the survivors are
// of the paper's order. BM_PppCarvingFull2298 runs all 2,298 poses once (9 minutes here, with the
// rendering 12) to check the projection; it is registered only when --benchmark_filter names it
// (…=Full2298).
//
// The deformation stage (processing/analysis/deformation.h) at the paper's scale: per pose, the
// BVH over an observed mesh of ≈ 60k triangles and the 155,106 shape points measured with the
// 15 mm rule (bench/deformation_scene.h: a synthetic hand, a different mesh per pose),
// beside what a researcher would write today on the same input, timed in the same run:
//  * Open3D's RaycastingScene + compute_closest_points, the radius rule in numpy
//    (tests/bench/open3d_closest_points.py, run by /usr/bin/python3 on files this writes);
//  * CGAL's AABB_tree (closest_point_and_primitive, accelerate_distance_queries) on an evenly
//    spread sample of the queries, single-threaded as its documentation writes it, projected to
//    a pose from its build time and time per query.
// Counters give ms per pose, the projection to the study's 2,298 poses and the ratios to the two
// anchors; a table of all three closes the run. The machine may be shared (2 cores here): every
// figure is each pose's best of its runs, averaged over the poses. Either anchor is skipped (with
// the reason) when absent: CGAL at configure time, Open3D at run time.
#include <benchmark/benchmark.h>
#include <tbb/global_control.h>
#include <tbb/info.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <optional>

#include "bench/carving_scene.h"
#include "bench/deformation_scene.h"
#include "processing/analysis/deformation.h"
#include "processing/analysis/ppp.h"

#ifdef HANDSCAN_HAVE_CGAL
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Simple_cartesian.h>
#include <CGAL/version.h>
#endif

namespace handscan {
namespace {

constexpr int kPoses = 6;  // distinct poses cycled through (each iteration builds its BVH)
constexpr double kStudyPoses = 2298;
constexpr float kRadius = 15;          // mm, the paper's rule
constexpr size_t kCgalSample = 20000;  // queries per pose for CGAL
// The machine may be shared: every figure is each pose's best of several runs (Open3D's and
// CGAL's kRepeats, ours as many as the benchmark's iterations give), averaged over the poses.
constexpr int kRepeats = 3;

using Clock = std::chrono::steady_clock;
double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}
// CPU time of the whole process (every thread), ms: beside the wall time, how many cores a pass
// kept busy, and what it costs when the machine is shared.
double cpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) / 1e6;
}
double minutesForStudy(double ms_per_pose) {
  return ms_per_pose * kStudyPoses / 60000;
}

struct Scene {
  std::vector<bench::DeformationPose> poses;
  double triangles = 0;  // mean per pose
  Scene() {
    for (int p = 0; p < kPoses; ++p) {
      poses.push_back(bench::makeDeformationPose(p));
      triangles += static_cast<double>(poses.back().observed.triangles.size()) / kPoses;
    }
  }
};
Scene& scene() {
  static Scene s;
  return s;
}

// One pose, ours: BVH build + every point. Returns the number of values.
size_t oursPose(const bench::DeformationPose& pose, std::vector<float>& distance,
                std::vector<uint8_t>& feature) {
  const ObservedSurface surface(pose.observed);
  distance.resize(pose.points.size());
  feature.resize(pose.points.size());
  measureDeformation(surface, pose.points, kRadius, distance.data(), feature.data());
  size_t values = 0;
  for (float d : distance)
    values += !std::isnan(d);
  return values;
}

// What the run measured, for the closing table.
struct Figures {
  std::optional<double> ours_ms[2];  // 1 thread, all threads
  int threads = 0;
  std::optional<bench::Open3dBaseline> open3d;
  std::string cgal_skipped;
  std::optional<double> cgal_ms, cgal_build_ms, cgal_us_per_query, cgal_max_difference_mm;
};
Figures& figures() {
  static Figures f;
  return f;
}

// Open3D on the same poses, once per run.
const bench::Open3dBaseline& open3dAnchor() {
  Figures& f = figures();
  if (f.open3d) return *f.open3d;
  const std::filesystem::path dir = std::filesystem::temp_directory_path() /
                                    ("handscan-deformation-bench-" + std::to_string(getpid()));
  for (int p = 0; p < kPoses; ++p)
    bench::writeDeformationPose(dir, p, scene().poses[p]);
  std::vector<float> d;
  std::vector<uint8_t> code;
  oursPose(scene().poses[0], d, code);
  f.open3d = bench::runOpen3dBaseline(dir, kPoses, kRepeats, kRadius, d);
  std::filesystem::remove_all(dir);
  return *f.open3d;
}

#ifdef HANDSCAN_HAVE_CGAL
// Indices of `n` queries spread evenly over the pose's points (their order is the shape's).
std::vector<size_t> sample(size_t total, size_t n) {
  std::vector<size_t> idx(std::min(n, total));
  for (size_t t = 0; t < idx.size(); ++t)
    idx[t] = t * total / idx.size();
  return idx;
}

using Kernel = CGAL::Simple_cartesian<double>;
using CgalTriangles = std::vector<Kernel::Triangle_3>;
using CgalTree = CGAL::AABB_tree<CGAL::AABB_traits<
    Kernel, CGAL::AABB_triangle_primitive<Kernel, CgalTriangles::const_iterator>>>;

struct CgalPose {
  double build_ms = 0, query_ms = 0;
  size_t queries = 0;
  double max_difference_mm = 0;  // against ours on the same queries
};

// A researcher's CGAL version of one pose on `queries`: the tree (degenerate triangles left
// out, as CGAL's distance code requires) and the closest point of each, the 15 mm rule after.
CgalPose cgalPose(const bench::DeformationPose& pose, const std::vector<size_t>& queries,
                  const std::vector<float>* ours_distance) {
  CgalPose r;
  const auto t0 = Clock::now();
  CgalTriangles triangles;
  triangles.reserve(pose.observed.triangles.size());
  const auto& v = pose.observed.vertices;
  for (const auto& t : pose.observed.triangles) {
    const Kernel::Triangle_3 tri(Kernel::Point_3(v[t[0]].x(), v[t[0]].y(), v[t[0]].z()),
                                 Kernel::Point_3(v[t[1]].x(), v[t[1]].y(), v[t[1]].z()),
                                 Kernel::Point_3(v[t[2]].x(), v[t[2]].y(), v[t[2]].z()));
    if (!tri.is_degenerate()) triangles.push_back(tri);
  }
  CgalTree tree(triangles.begin(), triangles.end());
  tree.accelerate_distance_queries();
  r.build_ms = msSince(t0);
  std::vector<float> distance(queries.size());
  const auto t1 = Clock::now();
  for (size_t k = 0; k < queries.size(); ++k) {
    const Eigen::Vector3f& p = pose.points[queries[k]];
    const Kernel::Point_3 q(p.x(), p.y(), p.z());
    const auto nearest = tree.closest_point_and_primitive(q);
    const double d = std::sqrt(CGAL::squared_distance(q, nearest.first));
    distance[k] = d <= kRadius ? static_cast<float>(d) : std::nanf("");
  }
  r.query_ms = msSince(t1);
  r.queries = queries.size();
  if (ours_distance)
    for (size_t k = 0; k < queries.size(); ++k) {
      const float a = distance[k], b = (*ours_distance)[queries[k]];
      if (std::isnan(a) != std::isnan(b))
        r.max_difference_mm = std::numeric_limits<double>::infinity();
      else if (!std::isnan(a))
        r.max_difference_mm = std::max(r.max_difference_mm, double(std::abs(a - b)));
    }
  return r;
}

// CGAL over every pose once per run: mean build, time per query, projection to a pose.
void cgalAnchor() {
  Figures& f = figures();
  if (f.cgal_ms) return;
  double build = 0, query = 0, diff = 0;
  size_t queries = 0;
  std::vector<float> d;
  std::vector<uint8_t> code;
  for (const auto& pose : scene().poses) {
    oursPose(pose, d, code);
    CgalPose best;
    for (int r = 0; r < kRepeats; ++r) {
      const CgalPose run = cgalPose(pose, sample(pose.points.size(), kCgalSample), &d);
      if (r == 0 || run.build_ms + run.query_ms < best.build_ms + best.query_ms) best = run;
    }
    build += best.build_ms / kPoses;
    query += best.query_ms;
    queries += best.queries;
    diff = std::max(diff, best.max_difference_mm);
  }
  f.cgal_build_ms = build;
  f.cgal_us_per_query = 1e3 * query / static_cast<double>(queries);
  f.cgal_ms =
      build + *f.cgal_us_per_query * 1e-3 * static_cast<double>(scene().poses[0].points.size());
  f.cgal_max_difference_mm = diff;
}
#else
void cgalAnchor() {
  figures().cgal_skipped = "CGAL not found at configure time";
}
#endif

// Ours per pose: Arg = worker threads (oneTBB); the last Arg is every core of the machine.
void BM_DeformationPose(benchmark::State& state) {
  Scene& s = scene();
  const int threads = static_cast<int>(state.range(0));
  const bool all_cores = threads >= tbb::info::default_concurrency();
  // The anchors first, outside the timing: they run on every core.
  if (all_cores) open3dAnchor();
  cgalAnchor();
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism,
                            static_cast<size_t>(threads));
  std::vector<float> distance;
  std::vector<uint8_t> feature;
  std::vector<double> best(s.poses.size(), std::numeric_limits<double>::infinity());
  size_t pose = 0, wrong = 0;
  for (auto _ : state) {
    const size_t k = pose++ % s.poses.size();
    const bench::DeformationPose& p = s.poses[k];
    const auto t0 = Clock::now();
    const size_t values = oursPose(p, distance, feature);
    best[k] = std::min(best[k], msSince(t0));
    // Every near point has a value and no far one (the scene's construction).
    for (size_t i = 0; i < p.points.size(); ++i)
      wrong += std::isnan(distance[i]) != (i >= p.near_points);
    benchmark::DoNotOptimize(values);
  }
  if (wrong) {
    state.SkipWithError("points with a value where none belongs, or none where one does");
    return;
  }
  double per_pose = 0;
  for (double b : best)
    per_pose += b / static_cast<double>(best.size());
  Figures& f = figures();
  f.ours_ms[all_cores ? 1 : 0] = per_pose;
  if (all_cores) f.threads = threads;
  state.counters["ms_per_pose"] = per_pose;
  state.counters["min_2298_poses"] = minutesForStudy(per_pose);
  state.counters["points"] = static_cast<double>(s.poses[0].points.size());
  state.counters["triangles"] = s.triangles;
  if (f.cgal_ms) state.counters["x_faster_than_cgal_1thread"] = *f.cgal_ms / per_pose;
  if (all_cores && f.open3d && f.open3d->ran)
    state.counters["x_faster_than_open3d"] = f.open3d->ms_per_pose / per_pose;
}
BENCHMARK(BM_DeformationPose)
    ->Arg(1)
    ->Arg(tbb::info::default_concurrency())
    ->MinTime(3)  // every pose several times
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// Open3D's figure as a benchmark row (the script's median per pose as the iteration time).
void BM_Open3dRaycastingScene(benchmark::State& state) {
  const bench::Open3dBaseline& o = open3dAnchor();
  if (!o.ran) {
    state.SkipWithError(o.error.c_str());
    return;
  }
  for (auto _ : state)
    state.SetIterationTime(o.ms_per_pose / 1e3);
  state.counters["ms_per_pose"] = o.ms_per_pose;
  state.counters["build_ms"] = o.build_ms;
  state.counters["min_2298_poses"] = minutesForStudy(o.ms_per_pose);
  state.counters["value_mismatches"] = static_cast<double>(o.value_mismatches);
  state.counters["max_diff_mm"] = o.max_difference_mm;
  if (figures().ours_ms[1]) state.counters["x_of_ours"] = o.ms_per_pose / *figures().ours_ms[1];
}
BENCHMARK(BM_Open3dRaycastingScene)->Iterations(1)->UseManualTime()->Unit(benchmark::kMillisecond);

// CGAL per pose, one thread, on kCgalSample queries; beside it ours on one thread on the same
// queries (BVH build + the sample), timed in the same run. Counters: each pose's best.
void BM_CgalAabbClosestPoints(benchmark::State& state) {
#ifdef HANDSCAN_HAVE_CGAL
  Scene& s = scene();
  cgalAnchor();
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 1);
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<double> cgal(s.poses.size(), inf), ours(s.poses.size(), inf);
  size_t pose = 0;
  std::vector<float> d;
  std::vector<uint8_t> code;
  for (auto _ : state) {
    const size_t k = pose++ % s.poses.size();
    const bench::DeformationPose& p = s.poses[k];
    const std::vector<size_t> idx = sample(p.points.size(), kCgalSample);
    const CgalPose r = cgalPose(p, idx, nullptr);
    cgal[k] = std::min(cgal[k], r.build_ms + r.query_ms);
    state.PauseTiming();
    std::vector<Eigen::Vector3f> points;
    for (size_t i : idx)
      points.push_back(p.points[i]);
    const auto t0 = Clock::now();
    const ObservedSurface surface(p.observed);
    d.resize(points.size());
    code.resize(points.size());
    measureDeformation(surface, points, kRadius, d.data(), code.data());
    ours[k] = std::min(ours[k], msSince(t0));
    state.ResumeTiming();
  }
  double cgal_ms = 0, ours_ms = 0;
  for (size_t k = 0; k < s.poses.size(); ++k) {
    cgal_ms += cgal[k] / static_cast<double>(s.poses.size());
    ours_ms += ours[k] / static_cast<double>(s.poses.size());
  }
  const Figures& f = figures();
  state.counters["build_ms"] = *f.cgal_build_ms;
  state.counters["us_per_query"] = *f.cgal_us_per_query;
  state.counters["ms_per_pose_projected"] = *f.cgal_ms;
  state.counters["min_2298_poses"] = minutesForStudy(*f.cgal_ms);
  state.counters["sample_ms"] = cgal_ms;
  state.counters["ours_sample_ms_1thread"] = ours_ms;
  state.counters["x_slower_than_ours_on_sample"] = cgal_ms / ours_ms;
  state.counters["max_diff_vs_ours_mm"] = *f.cgal_max_difference_mm;
  state.SetLabel(CGAL_VERSION_STR);
#else
  for (auto _ : state) {
  }
  state.SkipWithError("CGAL not found at configure time (apt install libcgal-dev, reconfigure)");
#endif
}
BENCHMARK(BM_CgalAabbClosestPoints)
    ->Iterations(kPoses* kRepeats)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// ---- PPP carving --------------------------------------------------------------------------

constexpr int kCarveBank = 24;       // distinct poses rendered
constexpr int kCarveSample = 48;     // poses of each pass timed: the bank twice
constexpr int kCarveVoxelUm = 900;   // 150k survivors: the paper has 155,106
constexpr double kGoalMinutes = 15;  // issue 13, both passes of the 2,298 poses

const bench::CarvingScene& carvingScene() {
  static const bench::CarvingScene s = [] {
    bench::CarvingSceneOptions o;
    o.bank_poses = kCarveBank;
    return bench::CarvingScene(o);
  }();
  return s;
}

// The observed points of the bank's views (observedPoints, as observe() extracts them): mean per
// pose, for scale.
double observedPointsPerPose(const CarveOptions& options) {
  static std::optional<double> n;
  if (n) return *n;
  const bench::CarvingScene& scene = carvingScene();
  bench::CarvingViews views;
  double total = 0;
  for (int p = 0; p < scene.bankPoses(); ++p) {
    scene.load(p, views);
    for (const StudyView& v : views.views)
      total += static_cast<double>(
          observedPoints(scene.rig().cameras[v.camera], v.depth, options.step_px).size());
  }
  n = total / scene.bankPoses();
  return *n;
}

struct CarvingRun {
  int poses = 0;
  double voxel_mm = 0;
  std::vector<double> observe_ms, carve_ms;     // per pose
  double observe_cpu_ms = 0, carve_cpu_ms = 0;  // all poses
  double candidates_ms = 0, shapes_ms = 0;
  size_t candidates = 0, survivors = 0, observations = 0;

  static double mean(const std::vector<double>& v, size_t from = 0) {
    double s = 0;
    for (size_t i = from; i < v.size(); ++i)
      s += v[i];
    return v.size() > from ? s / static_cast<double>(v.size() - from) : 0;
  }
  double observeMs() const { return mean(observe_ms); }
  double carveMs() const { return mean(carve_ms); }
  double seconds() const {
    return (mean(observe_ms) + mean(carve_ms)) * poses / 1e3 + (candidates_ms + shapes_ms) / 1e3;
  }
  // Both passes of the study's poses, candidates() and shapes() once.
  double projectedMinutes() const {
    return minutesForStudy(observeMs() + carveMs()) + (candidates_ms + shapes_ms) / 60000;
  }
};

// Both passes over `poses` study poses of the scene; only the carver's calls are timed (loading
// a pose's depth maps into the views is not).
CarvingRun runCarving(int poses, double voxel_mm) {
  const bench::CarvingScene& scene = carvingScene();
  CarvingRun r;
  r.poses = poses;
  r.voxel_mm = voxel_mm;
  CarveOptions options;
  options.voxel_mm = voxel_mm;
  ShapeCarver carver(scene.rig(), scene.model(), segmentBones(scene.model(), scene.motions(0)),
                     options);
  bench::CarvingViews views;
  for (int p = 0; p < poses; ++p) {
    scene.load(p, views);
    const double c0 = cpuMs();
    const auto t0 = Clock::now();
    carver.observe(p, scene.motions(p), views.views);
    r.observe_ms.push_back(msSince(t0));
    r.observe_cpu_ms += cpuMs() - c0;
  }
  auto t0 = Clock::now();
  r.candidates = carver.candidates();
  r.candidates_ms = msSince(t0);
  for (int p = 0; p < poses; ++p) {
    scene.load(p, views);
    const double c0 = cpuMs();
    const auto t1 = Clock::now();
    carver.carve(scene.motions(p), views.views);
    r.carve_ms.push_back(msSince(t1));
    r.carve_cpu_ms += cpuMs() - c0;
  }
  t0 = Clock::now();
  const std::vector<SegmentShape> shapes = carver.shapes();
  r.shapes_ms = msSince(t0);
  for (const SegmentShape& s : shapes) {
    r.survivors += s.points.size();
    r.observations += s.observations;
  }
  return r;
}

struct CarvingFigures {
  std::optional<CarvingRun> sample, full;
  double observed_points = 0;
};
CarvingFigures& carvingFigures() {
  static CarvingFigures f;
  return f;
}

void carvingCounters(benchmark::State& state, const CarvingRun& r) {
  state.counters["observe_ms_per_pose"] = r.observeMs();
  state.counters["carve_ms_per_pose"] = r.carveMs();
  state.counters["observe_cores"] = r.observe_cpu_ms / (r.observeMs() * r.poses);
  state.counters["carve_cores"] = r.carve_cpu_ms / (r.carveMs() * r.poses);
  state.counters["candidates_ms"] = r.candidates_ms;
  state.counters["candidates"] = static_cast<double>(r.candidates);
  state.counters["survivors"] = static_cast<double>(r.survivors);
  state.counters["voxel_mm"] = r.voxel_mm;
  state.counters["observed_points_per_pose"] = carvingFigures().observed_points;
  state.counters["registered_per_pose"] = static_cast<double>(r.observations) / r.poses;
  state.counters["min_2298_poses"] = r.projectedMinutes();
  state.counters["ratio_to_goal"] = r.projectedMinutes() / kGoalMinutes;
  char label[160];
  std::snprintf(label, sizeof label,
                "%d poses of a bank of %d rendered once and cycled (rendering %.0f s, untimed)",
                r.poses, carvingScene().bankPoses(), carvingScene().renderSeconds());
  state.SetLabel(label);
}

// Arg: voxel_mm in µm. One iteration: a carver through the sample's poses, both passes.
void BM_PppCarvingPaperScale(benchmark::State& state) {
  const double voxel_mm = static_cast<double>(state.range(0)) / 1000;
  carvingScene();
  carvingFigures().observed_points = observedPointsPerPose(CarveOptions{});
  CarvingRun r;
  for (auto _ : state) {
    r = runCarving(kCarveSample, voxel_mm);
    state.SetIterationTime(r.seconds());
  }
  carvingCounters(state, r);
  carvingFigures().sample = r;
}
BENCHMARK(BM_PppCarvingPaperScale)
    ->ArgName("voxel_um")
    ->Arg(kCarveVoxelUm)
    ->Iterations(1)
    ->UseManualTime()
    ->Unit(benchmark::kSecond);

// The whole study once (9 minutes of carving here, 12 with the rendering): checks the projection.
// Registered from main() only when the filter names it.
void BM_PppCarvingFull2298(benchmark::State& state) {
  carvingScene();
  carvingFigures().observed_points = observedPointsPerPose(CarveOptions{});
  CarvingRun r;
  for (auto _ : state) {
    r = runCarving(static_cast<int>(kStudyPoses), kCarveVoxelUm / 1000.0);
    state.SetIterationTime(r.seconds());
  }
  carvingCounters(state, r);
  state.counters["min_measured"] = r.seconds() / 60;
  // The later poses alone: does a pass slow down as the carver's cells grow?
  state.counters["observe_ms_last_1000"] =
      CarvingRun::mean(r.observe_ms, r.observe_ms.size() - 1000);
  state.counters["carve_ms_last_1000"] = CarvingRun::mean(r.carve_ms, r.carve_ms.size() - 1000);
  if (const auto& s = carvingFigures().sample)
    state.counters["measured_over_projected"] = r.seconds() / 60 / s->projectedMinutes();
  carvingFigures().full = r;
}

void printCarvingTable() {
  const CarvingFigures& f = carvingFigures();
  if (!f.sample && !f.full) return;
  const bench::CarvingScene& scene = carvingScene();
  int scanners = 0;
  for (const auto& c : scene.rig().cameras)
    scanners += c.role == CameraRole::kScanner;
  const CameraCalibration* cam = nullptr;
  for (const auto& c : scene.rig().cameras)
    if (c.role == CameraRole::kScanner && !cam) cam = &c;
  std::printf(
      "\nPPP carving: %d scanner cameras of %zu, %dx%d px, f %.0f px; skin of %zu triangles, %zu "
      "segments; %.0f depth pixels per view, %.0f observed points per pose (step %d px)\n"
      "  depth maps: %d poses (%s motion) rendered once in %.0f s (not timed) and cycled; "
      "nothing else varies\n",
      scanners, scene.rig().cameras.size(), cam->width, cam->height, cam->K(0, 0),
      scene.skinTriangles(), scene.model().segments().size(), scene.depthPixelsPerView(),
      f.observed_points, CarveOptions{}.step_px, scene.bankPoses(), scene.options().motion.c_str(),
      scene.renderSeconds());
  auto row = [&](const char* name, const CarvingRun& r, const char* minutes_kind, double minutes) {
    std::printf(
        "  %-26s voxel %.2f mm: observe %7.1f ms/pose, candidates() %6.0f ms (%zu), carve %7.1f "
        "ms/pose, %zu survivors; 2298 poses: %6.2f min %s, goal %.0f min, ratio %.2f\n",
        name, r.voxel_mm, r.observeMs(), r.candidates_ms, r.candidates, r.carveMs(), r.survivors,
        minutes, minutes_kind, kGoalMinutes, minutes / kGoalMinutes);
  };
  if (f.sample) {
    char name[48];
    std::snprintf(name, sizeof name, "sample of %d poses", f.sample->poses);
    row(name, *f.sample, "projected", f.sample->projectedMinutes());
  }
  if (f.full) row("all 2298 poses", *f.full, "measured", f.full->seconds() / 60);
}

void printTable() {
  const Figures& f = figures();
  if (!f.ours_ms[0] && !f.ours_ms[1]) return;
  const Scene& s = scene();
  std::printf(
      "\nDeformation stage per pose: %zu shape points, observed meshes of %.0f triangles "
      "(mean of %d poses), radius %.0f mm; study of %.0f poses\n",
      s.poses[0].points.size(), s.triangles, kPoses, kRadius, kStudyPoses);
  std::printf("  %-58s %9s %12s %10s\n", "", "ms/pose", "2298 poses", "ours is");
  const double ref = f.ours_ms[1] ? *f.ours_ms[1] : *f.ours_ms[0];
  auto row = [&](const std::string& name, double ms, bool ratio) {
    char x[32] = "";
    if (ratio) std::snprintf(x, sizeof x, "%.1fx faster", ms / ref);
    std::printf("  %-58s %9.1f %8.2f min %14s\n", name.c_str(), ms, minutesForStudy(ms), x);
  };
  if (f.ours_ms[1])
    row("ours (Embree point query, " + std::to_string(f.threads) + " threads)", *f.ours_ms[1],
        false);
  if (f.ours_ms[0]) row("ours, 1 thread", *f.ours_ms[0], false);
  if (f.open3d && f.open3d->ran)
    row("Open3D " + f.open3d->version + " RaycastingScene (" + std::to_string(f.open3d->threads) +
            " threads)",
        f.open3d->ms_per_pose, true);
  else if (f.open3d)
    std::printf("  Open3D: skipped: %s\n", f.open3d->error.c_str());
  if (f.cgal_ms) {
    row("CGAL AABB_tree, 1 thread (projected from " + std::to_string(kCgalSample) + " queries)",
        *f.cgal_ms, true);
    if (f.ours_ms[0])
      std::printf("  %-58s %9s %12s %10.1fx\n", "  CGAL vs ours on 1 thread each", "", "",
                  *f.cgal_ms / *f.ours_ms[0]);
  } else if (!f.cgal_skipped.empty()) {
    std::printf("  CGAL: skipped: %s\n", f.cgal_skipped.c_str());
  }
  if (f.open3d && f.open3d->ran)
    std::printf("  Open3D vs ours on pose 0: %zu value mismatches, max difference %.2g mm\n",
                f.open3d->value_mismatches, f.open3d->max_difference_mm);
  if (f.cgal_max_difference_mm)
    std::printf("  CGAL vs ours on its samples: max difference %.2g mm\n",
                *f.cgal_max_difference_mm);
}

}  // namespace
}  // namespace handscan

int main(int argc, char** argv) {
  // The whole 2,298-pose carving takes over 10 minutes: only when the filter asks for it by name.
  for (int i = 1; i < argc; ++i)
    if (std::strstr(argv[i], "Full2298"))
      benchmark::RegisterBenchmark("BM_PppCarvingFull2298", handscan::BM_PppCarvingFull2298)
          ->Iterations(1)
          ->UseManualTime()
          ->Unit(benchmark::kSecond);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  handscan::printTable();
  handscan::printCarvingTable();
  return 0;
}
