// `handscan bench deformation`: the deformation stage (processing/analysis/deformation.h) at the
// paper's scale on synthetic poses (bench/deformation_scene.h): per pose the BVH over an
// observed mesh of ≈ 60k triangles and the 155,106 shape points under the 15 mm rule. In the same
// invocation, what a researcher would write today on the same poses: Open3D's RaycastingScene
// (tests/bench/open3d_closest_points.py, through /usr/bin/python3, on files written here). Prints
// ms per pose (each pose's best of --repeats runs, for the machine may be shared, averaged over
// the poses), the projection to the study's poses and the ratio; fails when a point gets a
// value it should not (or none where it should). CGAL's figure is handscan_analysis_bench's.
#include "clients/handscan/deformation_bench.h"

#include <tbb/global_control.h>
#include <tbb/info.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "bench/deformation_scene.h"
#include "cli/checks.h"
#include "processing/analysis/deformation.h"

namespace handscan::cli {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

struct DeformationArgs {
  int poses = 8;    // distinct synthetic poses
  int repeats = 3;  // runs of each
  int open3d_poses = 4;
  int threads = 0;  // 0: every core
  int study_poses = 2298;
  int points = 155106;
  double radius = 15;
  std::string python = "/usr/bin/python3";
  std::string script = bench::defaultOpen3dScript().string();
  bool json = false;
};

double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

double mean(const std::vector<double>& v) {
  double sum = 0;
  for (double x : v)
    sum += x;
  return v.empty() ? 0 : sum / static_cast<double>(v.size());
}

json run(const DeformationArgs& a) {
  const int threads = a.threads > 0 ? a.threads : tbb::info::default_concurrency();
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism,
                            static_cast<size_t>(threads));
  bench::DeformationSceneOptions scene;
  scene.points = static_cast<size_t>(a.points);
  const auto radius = static_cast<float>(a.radius);

  std::vector<bench::DeformationPose> poses;
  double triangles = 0;
  for (int p = 0; p < a.poses; ++p) {
    poses.push_back(bench::makeDeformationPose(p, scene));
    triangles += static_cast<double>(poses.back().observed.triangles.size()) / a.poses;
  }

  // Each pose's best of its runs (the machine may be shared), averaged over the poses.
  std::vector<double> total_ms(poses.size(), 1e300), build_ms(poses.size(), 1e300);
  std::vector<float> distance(scene.points), pose0;
  std::vector<uint8_t> feature(scene.points);
  size_t wrong = 0, values = 0, boundary = 0;
  {  // Untimed: Embree's device and oneTBB's workers start on first use.
    const ObservedSurface warm(poses[0].observed);
    measureDeformation(warm, poses[0].points, radius, distance.data(), feature.data());
  }
  for (int r = 0; r < a.repeats; ++r)
    for (size_t p = 0; p < poses.size(); ++p) {
      const auto t0 = Clock::now();
      const ObservedSurface surface(poses[p].observed);
      const double built = msSince(t0);
      measureDeformation(surface, poses[p].points, radius, distance.data(), feature.data());
      total_ms[p] = std::min(total_ms[p], msSince(t0));
      build_ms[p] = std::min(build_ms[p], built);
      if (r > 0) continue;
      for (size_t i = 0; i < distance.size(); ++i) {
        wrong += std::isnan(distance[i]) != (i >= poses[p].near_points);
        values += !std::isnan(distance[i]);
        boundary += (feature[i] & kBoundaryBit) != 0;
      }
      if (p == 0) pose0 = distance;
    }
  if (wrong)
    throw std::runtime_error("deformation: " + std::to_string(wrong) +
                             " points with a value where none belongs or none where one does");
  const double ours = mean(total_ms);
  auto minutes = [&](double ms) { return ms * a.study_poses / 60000; };
  json j = {
      {"points", scene.points},
      {"triangles_mean", triangles},
      {"poses", a.poses},
      {"radius_mm", a.radius},
      {"study_poses", a.study_poses},
      {"repeats", a.repeats},
      {"ours",
       {{"threads", threads},
        {"ms_per_pose", ours},
        {"build_ms", mean(build_ms)},
        {"study_minutes", minutes(ours)},
        {"values_per_pose", static_cast<double>(values) / a.poses},
        {"boundary_values_per_pose", static_cast<double>(boundary) / a.poses}}},
  };

  if (a.open3d_poses > 0) {
    const int n = std::min(a.open3d_poses, a.poses);
    const fs::path dir =
        fs::temp_directory_path() / ("handscan-deformation-" + std::to_string(getpid()));
    for (int p = 0; p < n; ++p)
      bench::writeDeformationPose(dir, p, poses[p]);
    const bench::Open3dBaseline o =
        bench::runOpen3dBaseline(dir, n, a.repeats, radius, pose0, a.python, a.script);
    fs::remove_all(dir);
    if (o.ran)
      j["open3d"] = {{"version", o.version},
                     {"threads", o.threads},
                     {"poses", o.poses},
                     {"ms_per_pose", o.ms_per_pose},
                     {"build_ms", o.build_ms},
                     {"study_minutes", minutes(o.ms_per_pose)},
                     {"x_ours_faster", o.ms_per_pose / ours},
                     {"pose0_value_mismatches", o.value_mismatches},
                     {"pose0_max_difference_mm", o.max_difference_mm}};
    else
      j["open3d"] = {{"skipped", o.error}};
  }
  return j;
}

void print(const json& j) {
  const json& o = j["ours"];
  std::printf(
      "deformation stage: %s shape points, %.0f observed triangles per pose (mean of %s "
      "poses), radius %.0f mm\n",
      j["points"].dump().c_str(), j["triangles_mean"].get<double>(), j["poses"].dump().c_str(),
      j["radius_mm"].get<double>());
  std::printf(
      "  ours (%d threads):  %7.1f ms/pose (BVH %.1f ms)  %6.2f min for %d poses; "
      "%.0f values per pose, %.0f nearest on the boundary\n",
      o["threads"].get<int>(), o["ms_per_pose"].get<double>(), o["build_ms"].get<double>(),
      o["study_minutes"].get<double>(), j["study_poses"].get<int>(),
      o["values_per_pose"].get<double>(), o["boundary_values_per_pose"].get<double>());
  if (!j.contains("open3d")) return;
  const json& d = j["open3d"];
  if (d.contains("skipped")) {
    std::printf("  Open3D: skipped: %s\n", d["skipped"].get<std::string>().c_str());
    return;
  }
  std::printf(
      "  Open3D %s RaycastingScene (%d threads): %7.1f ms/pose (BVH %.1f ms)  %6.2f min "
      "for %d poses\n",
      d["version"].get<std::string>().c_str(), d["threads"].get<int>(),
      d["ms_per_pose"].get<double>(), d["build_ms"].get<double>(), d["study_minutes"].get<double>(),
      j["study_poses"].get<int>());
  std::printf(
      "  ours is %.1fx faster than Open3D; pose 0: %s value mismatches, max difference "
      "%.2g mm\n",
      d["x_ours_faster"].get<double>(), d["pose0_value_mismatches"].dump().c_str(),
      d["pose0_max_difference_mm"].get<double>());
}

}  // namespace

void addDeformationBench(CLI::App* bench) {
  auto a = std::make_shared<DeformationArgs>();
  CLI::App* cmd = bench->add_subcommand(
      "deformation", "Deformation stage at the paper's scale on synthetic poses, beside Open3D");
  cmd->add_option("--poses", a->poses, "Distinct synthetic poses measured")
      ->capture_default_str()
      ->check(CLI::Range(1, 500));
  cmd->add_option("--repeats", a->repeats,
                  "Runs of each pose, ours and Open3D's (each pose's best counts)")
      ->capture_default_str()
      ->check(CLI::Range(1, 100));
  cmd->add_option("--open3d-poses", a->open3d_poses, "Poses run through Open3D (0: skip it)")
      ->capture_default_str()
      ->check(count());
  cmd->add_option("--threads", a->threads, "Worker threads (0: every core)")
      ->capture_default_str()
      ->check(count());
  cmd->add_option("--points", a->points, "Shape points per pose")
      ->capture_default_str()
      ->check(CLI::Range(1000, 10000000));
  cmd->add_option("--radius", a->radius, "The rule's radius (mm)")
      ->capture_default_str()
      ->check(positive());
  cmd->add_option("--study-poses", a->study_poses, "Poses of the study, for the projection")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000000));
  cmd->add_option("--python", a->python, "Python with open3d")->capture_default_str();
  cmd->add_option("--script", a->script, "The Open3D baseline")->capture_default_str();
  cmd->add_flag("--json", a->json, "Machine-readable output");
  cmd->callback([a] {
    const json j = run(*a);
    if (a->json)
      std::printf("%s\n", j.dump(2).c_str());
    else
      print(j);
  });
}

}  // namespace handscan::cli
