#include "simulator/calibration_clip.h"

#include <tbb/parallel_for.h>
#include <yaml-cpp/yaml.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <stdexcept>

#include "core/partial_folder.h"
#include "core/rigid.h"
#include "simulator/draws.h"
#include "simulator/rig_layout.h"

namespace handscan::sim {
namespace fs = std::filesystem;
namespace {

// The table's height below the volume centre (rig_layout.h).
constexpr double kTableZ = -30;
constexpr double kTexturePxPerMm = 20;   // ≈ 4 texels per camera pixel at the dome's distance
constexpr double kDimRoom = 0.08;        // the room's light while the projector casts
constexpr double kProjectorPower = 0.9;  // irradiance of a white projector pixel, face on, at the
                                         // board's distance

double bilinear(const cv::Mat& tex, double x, double y) {
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  const double fx = x - x0, fy = y - y0;
  auto at = [&](int xx, int yy) {
    xx = std::clamp(xx, 0, tex.cols - 1);
    yy = std::clamp(yy, 0, tex.rows - 1);
    return static_cast<double>(tex.at<uint8_t>(yy, xx));
  };
  return (1 - fy) * ((1 - fx) * at(x0, y0) + fx * at(x0 + 1, y0)) +
         fy * ((1 - fx) * at(x0, y0 + 1) + fx * at(x0 + 1, y0 + 1));
}

void validate(const CalibrationClipOptions& o) {
  auto bad = [](const std::string& what) { throw std::invalid_argument(what); };
  if (o.out.empty()) bad("--out: an output folder is required");
  if (o.poses < 2 || o.poses > 10000)
    bad("--poses: a calibration clip needs 2..10000 poses, got " + std::to_string(o.poses));
  if (o.projector_poses < 0 || o.projector_poses > 1000)
    bad("--projector-poses: must be 0..1000, got " + std::to_string(o.projector_poses));
  checkCameraOptions(o.width, o.height, o.cameras);
  calib::CharucoBoard check(o.board);  // throws BoardSpecError naming the field
}

Eigen::Isometry3d boardFrame(const Eigen::Vector3d& center, const Eigen::Vector3d& x_axis,
                             const Eigen::Vector3d& z_axis, const calib::BoardSpec& b) {
  const Eigen::Vector3d z = z_axis.normalized();
  const Eigen::Vector3d x = (x_axis - z * z.dot(x_axis)).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear().col(0) = x;
  T.linear().col(1) = y;
  T.linear().col(2) = z;
  T.translation() = center - 0.5 * b.widthMm() * x - 0.5 * b.heightMm() * y;
  return T;
}

}  // namespace

Eigen::Isometry3d tableBoardPose(const calib::BoardSpec& board) {
  // Printed side up: the board's z (into the board) points down, its x along world x.
  return boardFrame(kVolumeCenter + Eigen::Vector3d(0, 0, kTableZ), Eigen::Vector3d::UnitX(),
                    -Eigen::Vector3d::UnitZ(), board);
}

Eigen::Isometry3d calibrationBoardPose(const RigCalibration& rig, const calib::BoardSpec& board,
                                       int k, uint64_t seed) {
  if (k == 0) return tableBoardPose(board);
  std::mt19937_64 rng(seed * 7919 + static_cast<uint64_t>(k));
  std::uniform_real_distribution<double> uni(-1, 1);
  // Face the camera whose turn it is, tilted by 20–65° in a seeded direction (the perspective that
  // separates the principal point from the camera's orientation), somewhere in its view so that the
  // corners reach the edges of its image; the other cameras see the board obliquely, or its back.
  const auto& cam = rig.cameras[static_cast<size_t>(k - 1) % rig.cameras.size()];
  const Eigen::Vector3d ax = cam.R.row(0).transpose(), ay = cam.R.row(1).transpose(),
                        az = cam.R.row(2).transpose();
  const Eigen::Vector3d r = drawZyx([&] { return uni(rng); });
  const Eigen::Vector3d center =
      kVolumeCenter + 75 * r.x() * ax + 60 * r.y() * ay + (-45 + 105 * r.z()) * az;
  const Eigen::Vector3d towards = (cam.center() - center).normalized();
  const double tilt = (20 + 45 * std::abs(uni(rng))) * M_PI / 180;
  const double around = M_PI * uni(rng);
  Eigen::Vector3d perp = towards.cross(Eigen::Vector3d::UnitZ());
  if (perp.norm() < 0.1) perp = towards.cross(Eigen::Vector3d::UnitX());
  perp = Eigen::AngleAxisd(around, towards) * perp.normalized();
  const Eigen::Vector3d facing = (std::cos(tilt) * towards + std::sin(tilt) * perp).normalized();
  Eigen::Vector3d any = facing.cross(Eigen::Vector3d::UnitZ());
  if (any.norm() < 0.1) any = facing.cross(Eigen::Vector3d::UnitX());
  const Eigen::AngleAxisd spin(M_PI * uni(rng), facing);
  return boardFrame(center, spin * any.normalized(), -facing, board);
}

PinholeModel nominalProjector(PinholeModel p, uint64_t seed) {
  std::mt19937_64 rng(seed * 31 + 7);
  std::uniform_real_distribution<double> uni(-1, 1);
  const Eigen::Vector3d c = p.center() + 3 * drawZyx([&] { return uni(rng); });
  const Eigen::Vector3d axis = drawZyx([&] { return uni(rng); }).normalized();
  p.R = Eigen::AngleAxisd(0.5 * M_PI / 180 * uni(rng), axis).toRotationMatrix() * p.R;
  p.t = -p.R * c;
  p.K(0, 0) *= 1 + 0.015 * uni(rng);
  p.K(1, 1) = p.K(0, 0);
  p.K(0, 2) += 8 * uni(rng);
  p.K(1, 2) += 8 * uni(rng);
  p.dist.setZero();
  return p;
}

Eigen::Isometry3d projectorBoardPose(const RigCalibration& rig, const calib::BoardSpec& board,
                                     int j, uint64_t seed) {
  std::mt19937_64 rng(seed * 104729 + static_cast<uint64_t>(j));
  std::uniform_real_distribution<double> uni(-1, 1);
  const PinholeModel& p = rig.projector;
  const Eigen::Vector3d px = p.R.row(0).transpose(), py = p.R.row(1).transpose(),
                        pz = p.R.row(2).transpose();
  // Across the light and through the depth of the volume, so that the light surfaces are seen
  // over the depth they are used in.
  const Eigen::Vector3d r = drawZyx([&] { return uni(rng); });
  const Eigen::Vector3d center =
      kVolumeCenter + 50 * r.x() * px + 35 * r.y() * py + 80 * r.z() * pz;
  const Eigen::Vector3d towards = (p.center() - center).normalized();
  const double tilt = (8 + 27 * std::abs(uni(rng))) * M_PI / 180;
  Eigen::Vector3d perp = towards.cross(px).normalized();
  perp = Eigen::AngleAxisd(M_PI * uni(rng), towards) * perp;
  const Eigen::Vector3d facing = (std::cos(tilt) * towards + std::sin(tilt) * perp).normalized();
  const Eigen::AngleAxisd spin(M_PI * uni(rng), facing);
  return boardFrame(center, spin * facing.cross(py).normalized(), -facing, board);
}

cv::Mat renderBoardView(const PinholeModel& cam, const calib::CharucoBoard& board,
                        const cv::Mat& texture, double ppm,
                        const Eigen::Isometry3d& world_from_board, const RenderOptions& options,
                        const BoardLighting& light) {
  const int W = cam.width, H = cam.height;
  const Eigen::Matrix3d Rcb = cam.R * world_from_board.linear();
  const Eigen::Vector3d oc = cam.R * world_from_board.translation() + cam.t;
  const Eigen::Vector3d bx = Rcb.col(0), by = Rcb.col(1), bz = Rcb.col(2);
  const double bw = board.spec().widthMm(), bh = board.spec().heightMm();
  const double m = board.spec().margin_mm;  // white paper around the squares
  const bool front = oc.dot(bz) > 0;        // the camera is on the printed side
  constexpr float kBackground = 0.08f, kBack = 0.35f, kWhite = 0.86f;
  const double room = light.room ? 1.0 : kDimRoom;
  cv::Mat radiance(H, W, CV_32FC3, cv::Scalar::all(kBackground * room));
  // Each pixel's depth along the optical axis (the lens model's defocus; NaN off the board).
  const bool lens = options.lens && options.effects.defocus;
  const bool prism = options.lens && options.lens->thin_prism != 0;
  cv::Mat depth;
  if (lens) depth = cv::Mat(H, W, CV_32F, cv::Scalar(std::numeric_limits<float>::quiet_NaN()));

  // The projector, in the board's frame: its light reaches the printed side only.
  const PinholeModel* proj =
      light.projector != nullptr && light.pattern != nullptr ? light.projector : nullptr;
  Eigen::Matrix3d Rpb = Eigen::Matrix3d::Identity();
  Eigen::Vector3d opb = Eigen::Vector3d::Zero();
  if (proj != nullptr) {
    Rpb = proj->R * world_from_board.linear();
    opb = proj->R * world_from_board.translation() + proj->t;
    if (opb.dot(Rpb.col(2)) <= 0) proj = nullptr;
  }

  // The paper's outline in the image bounds the pixels worth sampling.
  int x0 = W, y0 = H, x1 = -1, y1 = -1;
  bool behind = false;
  for (const Eigen::Vector2d& ab : calib::rectangleOutline(Eigen::Vector2d::Constant(-m),
                                                           Eigen::Vector2d(bw + m, bh + m), 24)) {
    const Eigen::Vector3d p = oc + ab.x() * bx + ab.y() * by;
    const auto px = cam.projectCamera(p);
    if (!px) {
      behind = true;
      continue;
    }
    x0 = std::min(x0, static_cast<int>(std::floor(px->x())) - 4);
    y0 = std::min(y0, static_cast<int>(std::floor(px->y())) - 4);
    x1 = std::max(x1, static_cast<int>(std::ceil(px->x())) + 4);
    y1 = std::max(y1, static_cast<int>(std::ceil(px->y())) + 4);
  }
  if (behind) x0 = 0, y0 = 0, x1 = W - 1, y1 = H - 1;
  x0 = std::max(x0, 0);
  y0 = std::max(y0, 0);
  x1 = std::min(x1, W - 1);
  y1 = std::min(y1, H - 1);
  if (x0 <= x1 && y0 <= y1) {
    // Undistorted rays on a 4-pixel grid, interpolated below: the map is smooth enough that
    // the interpolation moves a corner by < 1e-3 px (docs/calibration.md).
    constexpr int kStep = 4;
    const int gx0 = x0 / kStep, gy0 = y0 / kStep;
    const int gnx = x1 / kStep - gx0 + 2, gny = y1 / kStep - gy0 + 2;
    std::vector<Eigen::Vector2d> grid(static_cast<size_t>(gnx * gny));
    tbb::parallel_for(0, gny, [&](int j) {
      for (int i = 0; i < gnx; ++i)
        grid[static_cast<size_t>(j * gnx + i)] =
            cam.normalised((gx0 + i) * kStep, (gy0 + j) * kStep);
    });
    constexpr int kSub = 3;
    const double plane = bz.dot(oc);
    const double proj_distance = proj != nullptr ? opb.norm() : 1;
    tbb::parallel_for(y0, y1 + 1, [&](int y) {
      auto* row = radiance.ptr<cv::Vec3f>(y);
      for (int x = x0; x <= x1; ++x) {
        Eigen::Vector3d sum = Eigen::Vector3d::Zero();
        for (int sj = 0; sj < kSub; ++sj)
          for (int si = 0; si < kSub; ++si) {
            double u = x + (si + 0.5) / kSub - 0.5, v = y + (sj + 0.5) / kSub - 0.5;
            if (prism) {  // the ray of the five-coefficient model's pixel the prism moves here
              const Eigen::Vector2d src = thinPrismSource(*options.lens, cam, u, v);
              u = src.x(), v = src.y();
            }
            const double gu = u / kStep - gx0, gv = v / kStep - gy0;
            const int iu = std::clamp(static_cast<int>(std::floor(gu)), 0, gnx - 2);
            const int iv = std::clamp(static_cast<int>(std::floor(gv)), 0, gny - 2);
            const double fu = gu - iu, fv = gv - iv;
            const auto& g00 = grid[static_cast<size_t>(iv * gnx + iu)];
            const auto& g10 = grid[static_cast<size_t>(iv * gnx + iu + 1)];
            const auto& g01 = grid[static_cast<size_t>((iv + 1) * gnx + iu)];
            const auto& g11 = grid[static_cast<size_t>((iv + 1) * gnx + iu + 1)];
            const Eigen::Vector2d n =
                (1 - fv) * ((1 - fu) * g00 + fu * g10) + fv * ((1 - fu) * g01 + fu * g11);
            const Eigen::Vector3d d(n.x(), n.y(), 1);
            const double denom = bz.dot(d);
            Eigen::Vector3d value = Eigen::Vector3d::Constant(kBackground * room);
            if (std::abs(denom) > 1e-9) {
              const double s = plane / denom;
              if (s > 0) {
                if (lens && si == kSub / 2 && sj == kSub / 2)
                  depth.at<float>(y, x) = static_cast<float>(s);
                const Eigen::Vector3d q = s * d - oc;
                const double a = bx.dot(q), b = by.dot(q);
                if (a >= -m && a < bw + m && b >= -m && b < bh + m) {
                  const bool squares = a >= 0 && a < bw && b >= 0 && b < bh;
                  // Matte paper lit from around the cameras: brighter when seen face on.
                  const double shade = 0.55 + 0.45 * std::abs(denom) / d.norm();
                  const double refl =
                      !front ? kBack
                      : squares
                          ? 0.06 + 0.8 * bilinear(texture, a * ppm - 0.5, b * ppm - 0.5) / 255.0
                          : kWhite;
                  value.setConstant(refl * shade * room);
                  if (proj != nullptr && front) {
                    // The pattern where the projector's pixel lands, inverse-square and
                    // Lambert falloff.
                    const Eigen::Vector3d pc = opb + a * Rpb.col(0) + b * Rpb.col(1);
                    const auto up = proj->projectCamera(pc);
                    if (up && up->x() >= -0.5 && up->y() >= -0.5 && up->x() <= proj->width - 0.5 &&
                        up->y() <= proj->height - 0.5) {
                      const double dist = pc.norm();
                      const double cos_i = std::abs(Rpb.col(2).dot(pc)) / dist;
                      const double e = kProjectorPower * std::pow(proj_distance / dist, 2) * cos_i;
                      const auto rgb =
                          light.projected != nullptr
                              ? light.projected->rgb(up->x(), light.projected->sigmaPx(pc.z()))
                              : light.pattern->rgb(up->x());
                      value += refl * e * Eigen::Vector3d(rgb[2], rgb[1], rgb[0]);  // BGR
                    }
                  }
                }
              }
            }
            sum += value;
          }
        sum /= kSub * kSub;
        row[x] = cv::Vec3f(static_cast<float>(sum.x()), static_cast<float>(sum.y()),
                           static_cast<float>(sum.z()));
      }
    });
  }
  if (lens) radiance = applyLens(radiance, depth, cam, *options.lens);
  return exposeSensor(radiance, options);
}

ClipSummary generateCalibrationClip(const CalibrationClipOptions& o,
                                    const std::function<void(const ClipProgress&)>& progress) {
  validate(o);
  const auto t0 = std::chrono::steady_clock::now();
  auto elapsed = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  PartialFolder folder(o.out, o.force);
  const fs::path& tmp = folder.path();
  fs::create_directories(tmp / "frames");
  fs::create_directories(tmp / "truth");

  RigOptions ro;
  ro.cameras = o.cameras;
  ro.width = o.width;
  ro.height = o.height;
  ro.seed = o.seed;
  const RigCalibration rig = makeRig(ro);
  saveRig(rig, tmp / "truth" / "rig.yaml");
  {
    // What the lab knows before calibrating: the cameras' names, roles and sizes, on a design
    // geometry that differs from the true one (another seed's jitter, no distortion).
    RigOptions nominal = ro;
    nominal.seed = o.seed + 1000;
    nominal.distortion = false;
    RigCalibration design = makeRig(nominal);
    design.projector = nominalProjector(design.projector, o.seed);
    saveRig(design, tmp / "rig.yaml");
  }

  // The cameras' poses, then the projector's: each twice, in the room's light, then lit by the
  // projector in a dim room.
  const int total = o.poses + 2 * o.projector_poses;
  auto lit = [&](int k) { return k >= o.poses && (k - o.poses) % 2 == 1; };

  const calib::CharucoBoard board(o.board);
  const cv::Mat texture = board.draw(kTexturePxPerMm);
  const Eigen::Isometry3d table = tableBoardPose(o.board);
  {
    YAML::Emitter y;
    y << YAML::BeginMap;
    y << YAML::Key << "target" << YAML::Value << "charuco";
    y << YAML::Key << "board" << YAML::Value;
    calib::emitBoard(y, o.board);
    y << YAML::Key << "table" << YAML::Value << YAML::BeginMap;
    y << YAML::Key << "frame_set" << YAML::Value << 0;
    y << YAML::Key << "origin_mm" << YAML::Value << YAML::Flow << YAML::BeginSeq
      << table.translation().x() << table.translation().y() << table.translation().z()
      << YAML::EndSeq;
    y << YAML::EndMap << YAML::EndMap;
    std::ofstream f(tmp / "target.yaml");
    f << "# The calibration target and where the table board lies in the rig's world frame\n"
         "# (docs/calibration.md).\n"
      << y.c_str() << "\n";
  }
  {
    YAML::Emitter y;
    y << YAML::BeginMap;
    y << YAML::Key << "format" << YAML::Value << "handscan-clip/1";
    y << YAML::Key << "generator" << YAML::Value << "handscan sim generate --target charuco";
    y << YAML::Key << "target" << YAML::Value << "charuco";
    y << YAML::Key << "poses" << YAML::Value << o.poses + 2 * o.projector_poses;
    y << YAML::Key << "projector_lit" << YAML::Value << YAML::Flow << YAML::BeginSeq;
    for (int k = o.poses; k < total; ++k)
      if (lit(k)) y << k;
    y << YAML::EndSeq;
    y << YAML::Key << "cameras" << YAML::Value << o.cameras;
    y << YAML::Key << "width" << YAML::Value << o.width;
    y << YAML::Key << "height" << YAML::Value << o.height;
    y << YAML::Key << "seed" << YAML::Value << o.seed;
    y << YAML::Key << "pixel_format" << YAML::Value
      << (o.format == PixelFormat::kBayerRG8 ? "BayerRG8" : "RGB8");
    y << YAML::Key << "effects" << YAML::Value << YAML::BeginMap << YAML::Key << "noise"
      << YAML::Value << o.noise << YAML::Key << "defocus" << YAML::Value << o.defocus
      << YAML::EndMap;
    writePhysicalModels(y, o);
    y << YAML::EndMap;
    std::ofstream f(tmp / "clip.yaml");
    f << y.c_str() << "\n";
  }

  std::ofstream poses_csv(tmp / "truth" / "board_poses.csv");
  poses_csv << "pose,qw,qx,qy,qz,tx,ty,tz\n";
  poses_csv.precision(12);
  ClipSummary sum;
  const StripePattern pattern;
  std::optional<ProjectedPattern> projected;
  if (o.projection) projected.emplace(pattern, *o.projection);
  for (int k = 0; k < total; ++k) {
    const bool for_projector = k >= o.poses;
    const Eigen::Isometry3d T = for_projector
                                    ? projectorBoardPose(rig, o.board, (k - o.poses) / 2, o.seed)
                                    : calibrationBoardPose(rig, o.board, k, o.seed);
    const Eigen::Quaterniond q = canonical(Eigen::Quaterniond(T.linear()));
    poses_csv << k << ',' << q.w() << ',' << q.x() << ',' << q.y() << ',' << q.z() << ','
              << T.translation().x() << ',' << T.translation().y() << ',' << T.translation().z()
              << '\n';
    const fs::path frames = tmp / "frames" / poseDir(k);
    fs::create_directories(frames);
    BoardLighting light;
    if (lit(k)) {
      light.room = false;
      light.projector = &rig.projector;
      light.pattern = &pattern;
      if (projected) light.projected = &*projected;
    }
    tbb::parallel_for(size_t{0}, rig.cameras.size(), [&](size_t c) {
      RenderOptions ropt;
      ropt.lens = o.lens;
      ropt.sensor = o.sensor;
      if (ropt.sensor)  // each camera's own fixed pattern, the same in every pose
        ropt.sensor->pattern_seed = o.seed * 1009 + c;
      if (ropt.lens)  // each camera's prism its own way, as in the hand clips
        ropt.lens->thin_prism_angle = thinPrismAngle(o.seed, c);
      ropt.format = o.format;
      ropt.effects.noise = o.noise;
      ropt.effects.defocus = o.defocus;
      ropt.noise_seed = (o.seed * 1000003ull + static_cast<uint64_t>(k)) * 257 + c + 17;
      const auto& cam = rig.cameras[c];
      writeFramePng(frames / (cam.name + ".png"),
                    renderBoardView(cam, board, texture, kTexturePxPerMm, T, ropt, light));
    });
    sum.files += rig.cameras.size();
    if (progress) progress({"render", k + 1, total, elapsed()});
  }
  poses_csv.close();
  if (!poses_csv) throw std::runtime_error("cannot write truth/board_poses.csv");
  sum.files += 4;
  folder.commit();
  sum.dir = folder.out();
  sum.poses = total;
  sum.cameras = static_cast<int>(rig.cameras.size());
  for (const auto& c : rig.cameras)
    sum.scanners += c.role == CameraRole::kScanner;
  sum.seconds = elapsed();
  return sum;
}

}  // namespace handscan::sim
