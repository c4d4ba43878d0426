#include "simulator/renderer.h"

#include <embree3/rtcore.h>
#include <spdlog/spdlog.h>
#include <tbb/parallel_for.h>

#include <atomic>
#include <cmath>
#include <limits>
#include <mutex>
#include <opencv2/imgproc.hpp>
#include <random>
#include <stdexcept>

#include "simulator/skin_detail.h"

namespace handscan::sim {
namespace {

const Eigen::Vector3f kSkin(0.78f, 0.52f, 0.43f);        // linear RGB albedo
const Eigen::Vector3f kMarkerGlow(0.08f, 0.92f, 0.06f);  // emitted under black light
const Eigen::Vector3f kAmbient(0.05f, 0.05f, 0.07f);     // black light, slightly violet
constexpr float kMarkerReflect = 0.25f;   // marker film reflects some projector light
constexpr float kProjectorPower = 0.95f;  // irradiance at the reference distance
constexpr double kShadowBias = 0.02;      // mm off the surface along the normal

void embreeError(void*, RTCError code, const char* message) {
  spdlog::error("embree error {}: {}", static_cast<int>(code), message ? message : "");
}

}  // namespace

struct SceneRenderer::Impl {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  std::vector<float> vertices;  // padded: Embree reads 16 bytes for the last vertex
  std::vector<uint32_t> indices;
  std::vector<Eigen::Vector3f> normals;
  std::vector<Eigen::Vector3f> reference;
  std::vector<float> disk_vertices;  // padded like `vertices`
  std::vector<uint32_t> disk_indices;
  std::vector<Eigen::Vector3f> disk_normals;  // per disk triangle
  size_t disk_count = 0;
  // Displacement over an exposure (setMotion): per vertex, per disk; empty without motion.
  std::vector<Eigen::Vector3f> vertex_motion;
  std::vector<Eigen::Vector3f> disk_motion;
  std::shared_ptr<const SkinDetail> detail;  // the skin's surface detail (setSkinDetail)
  PinholeModel projector;
  const StripePattern* pattern = nullptr;
  Eigen::Vector3d projector_center = Eigen::Vector3d::Zero();
  double projector_distance = 560;
  // The pattern as the last projector model cast it (render() builds it on first use).
  mutable std::mutex projected_mutex;
  mutable std::shared_ptr<const ProjectedPattern> projected;

  std::shared_ptr<const ProjectedPattern> projectedPattern(const ProjectorModel& model) const {
    std::lock_guard lock(projected_mutex);
    if (!projected || projected->model() != model)
      projected = std::make_shared<const ProjectedPattern>(*pattern, model);
    return projected;
  }

  bool occluded(const Eigen::Vector3d& from, const Eigen::Vector3d& to) const {
    const Eigen::Vector3d d = to - from;
    const double len = d.norm();
    RTCRay ray{};
    ray.org_x = static_cast<float>(from.x());
    ray.org_y = static_cast<float>(from.y());
    ray.org_z = static_cast<float>(from.z());
    ray.dir_x = static_cast<float>(d.x() / len);
    ray.dir_y = static_cast<float>(d.y() / len);
    ray.dir_z = static_cast<float>(d.z() / len);
    ray.tnear = 0.f;
    ray.tfar = static_cast<float>(len);
    ray.mask = 0xffffffff;
    ray.flags = 0;
    RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    rtcOccluded1(scene, &ctx, &ray);
    return ray.tfar < 0;
  }

  // Casts one camera ray; returns false on a miss.
  bool intersect(const Eigen::Vector3d& org, const Eigen::Vector3d& dir, RTCRayHit& rh,
                 RTCIntersectContext& ctx) const {
    rh.ray.org_x = static_cast<float>(org.x());
    rh.ray.org_y = static_cast<float>(org.y());
    rh.ray.org_z = static_cast<float>(org.z());
    rh.ray.dir_x = static_cast<float>(dir.x());
    rh.ray.dir_y = static_cast<float>(dir.y());
    rh.ray.dir_z = static_cast<float>(dir.z());
    rh.ray.tnear = 0.f;
    rh.ray.tfar = std::numeric_limits<float>::infinity();
    rh.ray.mask = 0xffffffff;
    rh.ray.flags = 0;
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
    rtcIntersect1(scene, &ctx, &rh);
    return rh.hit.geomID != RTC_INVALID_GEOMETRY_ID;
  }
};

SceneRenderer::SceneRenderer() : impl_(std::make_unique<Impl>()) {
  impl_->device = rtcNewDevice(nullptr);
  if (!impl_->device) throw std::runtime_error("embree: cannot create a device");
  rtcSetDeviceErrorFunction(impl_->device, embreeError, nullptr);
}

SceneRenderer::~SceneRenderer() {
  if (impl_->scene) rtcReleaseScene(impl_->scene);
  rtcReleaseDevice(impl_->device);
}

namespace {
constexpr int kDiskSides = 48;  // a regular polygon: its centroid is the disk centre
constexpr unsigned kSkinGeometry = 0;
constexpr int kMotionSamples = 5;  // moments of an exposure the motion is sampled at

void attachTriangles(RTCDevice device, RTCScene scene, const std::vector<float>& vertices,
                     const std::vector<uint32_t>& indices) {
  RTCGeometry geom = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
  rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, vertices.data(), 0,
                             3 * sizeof(float), (vertices.size() - 1) / 3);
  rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, indices.data(), 0,
                             3 * sizeof(uint32_t), indices.size() / 3);
  rtcCommitGeometry(geom);
  rtcAttachGeometry(scene, geom);
  rtcReleaseGeometry(geom);
}
}  // namespace

void SceneRenderer::setScene(const TriangleMesh& mesh, const std::vector<Eigen::Vector3f>& normals,
                             const std::vector<Eigen::Vector3f>& reference_positions,
                             const std::vector<MarkerDisk>& markers) {
  Impl& m = *impl_;
  if (m.scene) rtcReleaseScene(m.scene);
  m.vertices.assign(mesh.vertices.size() * 3 + 1, 0.f);
  for (size_t i = 0; i < mesh.vertices.size(); ++i)
    for (int k = 0; k < 3; ++k)
      m.vertices[3 * i + k] = mesh.vertices[i][k];
  m.indices.resize(mesh.triangles.size() * 3);
  for (size_t i = 0; i < mesh.triangles.size(); ++i)
    for (int k = 0; k < 3; ++k)
      m.indices[3 * i + k] = static_cast<uint32_t>(mesh.triangles[i][k]);
  m.normals = normals;
  m.reference = reference_positions;
  m.disk_vertices.clear();
  m.disk_indices.clear();
  m.disk_normals.clear();
  for (const auto& d : markers) {
    const Eigen::Vector3f u = d.normal.unitOrthogonal(), v = d.normal.cross(u);
    const uint32_t base = static_cast<uint32_t>(m.disk_vertices.size() / 3);
    auto push = [&](const Eigen::Vector3f& p) {
      m.disk_vertices.insert(m.disk_vertices.end(), {p.x(), p.y(), p.z()});
    };
    push(d.center);
    // Circumscribed polygon of the same area as the disk.
    const float R =
        d.radius *
        std::sqrt(static_cast<float>(2 * M_PI / kDiskSides / std::sin(2 * M_PI / kDiskSides)));
    for (int k = 0; k < kDiskSides; ++k) {
      const float a = static_cast<float>(2 * M_PI * k / kDiskSides);
      push(d.center + R * (std::cos(a) * u + std::sin(a) * v));
    }
    for (int k = 0; k < kDiskSides; ++k) {
      m.disk_indices.insert(m.disk_indices.end(),
                            {base, base + 1 + k, base + 1 + (k + 1) % kDiskSides});
      m.disk_normals.push_back(d.normal);
    }
  }
  m.disk_vertices.push_back(0.f);
  m.disk_count = markers.size();
  m.vertex_motion.clear();
  m.disk_motion.clear();

  m.scene = rtcNewScene(m.device);
  rtcSetSceneBuildQuality(m.scene, RTC_BUILD_QUALITY_MEDIUM);
  attachTriangles(m.device, m.scene, m.vertices, m.indices);  // geometry 0: skin
  if (!markers.empty()) attachTriangles(m.device, m.scene, m.disk_vertices, m.disk_indices);
  rtcCommitScene(m.scene);
}

void SceneRenderer::setMotion(const std::vector<Eigen::Vector3f>& vertex_displacement,
                              const std::vector<Eigen::Vector3f>& marker_displacement) {
  Impl& m = *impl_;
  if (vertex_displacement.size() != m.normals.size() || marker_displacement.size() != m.disk_count)
    throw std::invalid_argument(
        "SceneRenderer::setMotion: " + std::to_string(vertex_displacement.size()) +
        " vertices and " + std::to_string(marker_displacement.size()) + " markers for a scene of " +
        std::to_string(m.normals.size()) + " and " + std::to_string(m.disk_count));
  m.vertex_motion = vertex_displacement;
  m.disk_motion = marker_displacement;
}

void SceneRenderer::setProjector(const PinholeModel& projector, const StripePattern* pattern) {
  impl_->projector = projector;
  impl_->pattern = pattern;
  impl_->projected.reset();
  impl_->projector_center = projector.center();
  impl_->projector_distance = impl_->projector_center.norm();
}

void SceneRenderer::setSkinDetail(std::shared_ptr<const SkinDetail> detail) {
  impl_->detail = std::move(detail);
}

bool SceneRenderer::visible(const Eigen::Vector3d& from, const Eigen::Vector3d& to) const {
  return !impl_->occluded(from, to);
}

RenderedView SceneRenderer::render(const PinholeModel& camera, const RenderOptions& o,
                                   bool with_truth) const {
  const Impl& m = *impl_;
  if (!m.scene) throw std::logic_error("SceneRenderer::render before setScene");
  const int W = camera.width, H = camera.height;
  const RenderEffects& fx = o.effects;
  const bool projector = fx.projector && o.projector_on && m.pattern != nullptr;
  const auto projected = projector && o.projection ? m.projectedPattern(*o.projection) : nullptr;
  const bool prism = o.lens && o.lens->thin_prism != 0;
  // The exposure's sample times when the hand moves; the material's image motion per pixel.
  const bool moving = o.motion_blur && (!m.vertex_motion.empty() || !m.disk_motion.empty());
  const std::vector<double> samples =
      moving ? exposureSamples(o.exposure_offset, kMotionSamples) : std::vector<double>{};
  cv::Mat motion;
  if (moving) motion = cv::Mat::zeros(H, W, CV_32FC2);
  Eigen::Vector3f room = Eigen::Vector3f::Zero();  // RGB, as kAmbient
  if (o.room)
    room = static_cast<float>(o.room->level) *
           Eigen::Vector3d(o.room->bgr[2], o.room->bgr[1], o.room->bgr[0]).cast<float>();
  cv::Mat proj(H, W, CV_32FC3, cv::Scalar::all(0));  // projector light, before subsurface blur
  cv::Mat base(H, W, CV_32FC3, cv::Scalar::all(0));  // ambient and marker glow
  // The projector's light reflected off the surface (SkinSurface): not scattered.
  const SkinSurface* surface = o.skin_surface ? &*o.skin_surface : nullptr;
  cv::Mat glint;
  if (surface) glint = cv::Mat::zeros(H, W, CV_32FC3);
  const SkinDetail* detail = surface && m.detail ? m.detail.get() : nullptr;
  const float fx_px = static_cast<float>(camera.K(0, 0));
  RenderedView out;
  // Depth along the optical axis for the lens and the scattering models (NaN: no surface).
  cv::Mat depth;
  if (o.lens || o.skin_scatter) {
    depth.create(H, W, CV_32F);
    depth.setTo(std::numeric_limits<float>::quiet_NaN());
  }
  if (with_truth) {
    out.depth.create(H, W, CV_32F);
    out.depth.setTo(std::numeric_limits<float>::quiet_NaN());
    out.lit = cv::Mat::zeros(H, W, CV_8U);
  }
  const Eigen::Vector3d org = camera.center();
  std::atomic<uint64_t> rays{0};
  tbb::parallel_for(0, H, [&](int y) {
    RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
    uint64_t row_rays = 0;
    auto* prow = proj.ptr<cv::Vec3f>(y);
    auto* brow = base.ptr<cv::Vec3f>(y);
    auto* grow = surface ? glint.ptr<cv::Vec3f>(y) : nullptr;
    for (int x = 0; x < W; ++x) {
      // The pixel of the five-coefficient model whose ray this pixel receives.
      const Eigen::Vector2d src =
          prism ? thinPrismSource(*o.lens, camera, x, y) : Eigen::Vector2d(x, y);
      const Eigen::Vector3d dir = camera.pixelRay(src.x(), src.y());
      RTCRayHit rh{};
      ++row_rays;
      if (!m.intersect(org, dir, rh, ctx)) continue;
      const Eigen::Vector3d p = org + static_cast<double>(rh.ray.tfar) * dir;
      const bool on_marker = rh.hit.geomID != kSkinGeometry;
      Eigen::Vector3f n, albedo = kSkin;
      float sebum = surface ? static_cast<float>(surface->sebum) : 0.f;
      Eigen::Vector3d moved = Eigen::Vector3d::Zero();  // over the exposure (mm)
      if (on_marker) {
        n = m.disk_normals[rh.hit.primID];
        if (moving) moved = m.disk_motion[rh.hit.primID / kDiskSides].cast<double>();
      } else {
        const uint32_t* tri = &m.indices[3 * rh.hit.primID];
        const float bu = rh.hit.u, bv = rh.hit.v, bw = 1.f - bu - bv;
        n = (bw * m.normals[tri[0]] + bu * m.normals[tri[1]] + bv * m.normals[tri[2]]).normalized();
        if (moving)
          moved = (bw * m.vertex_motion[tri[0]] + bu * m.vertex_motion[tri[1]] +
                   bv * m.vertex_motion[tri[2]])
                      .cast<double>();
        // Where the texture is looked up: the point in the reference pose.
        const Eigen::Vector3f ref =
            fx.albedo_variation || detail
                ? Eigen::Vector3f(bw * m.reference[tri[0]] + bu * m.reference[tri[1]] +
                                  bv * m.reference[tri[2]])
                : Eigen::Vector3f::Zero();
        if (fx.albedo_variation) {
          const float v = 0.65f * valueNoise(ref / 7.f) +
                          0.35f * valueNoise(ref / 2.3f + Eigen::Vector3f::Constant(17.f));
          albedo *= 0.82f + 0.36f * v;
        }
        if (detail) {
          const int t = static_cast<int>(rh.hit.primID);
          albedo = detail->albedo(t, bu, bv, ref, albedo, rh.ray.tfar / fx_px);
          sebum = detail->sebum(t, bu, bv);
        }
      }
      if (n.cast<double>().dot(dir) > 0) n = -n;
      // Where along this pixel's ray the moving surface is: its tangent plane moved by `moved`
      // meets the ray `along` further at the end of the exposure than in its middle.
      Eigen::Vector3d along = Eigen::Vector3d::Zero();
      if (moving && moved.squaredNorm() > 0) {
        // p projects to `src`, the pixel its ray came from.
        if (const auto b = camera.project(p + moved))
          motion.at<cv::Vec2f>(y, x) =
              cv::Vec2f(static_cast<float>(b->x() - src.x()), static_cast<float>(b->y() - src.y()));
        const double cos_view = n.cast<double>().dot(dir);  // < 0: n faces the camera
        const double depth_change = n.cast<double>().dot(moved) / std::min(cos_view, -0.2);
        along = depth_change * dir;  // (grazing views limited to 5× the normal motion)
      }
      if (with_truth || !depth.empty()) {
        const float z = static_cast<float>(camera.toCamera(p).z());
        if (with_truth) out.depth.at<float>(y, x) = z;
        if (!depth.empty()) depth.at<float>(y, x) = z;
      }
      Eigen::Vector3f reflect = on_marker ? Eigen::Vector3f::Constant(kMarkerReflect) : albedo;
      Eigen::Vector3f b = Eigen::Vector3f::Zero();
      if (fx.ambient) b += reflect.cwiseProduct(kAmbient);
      if (o.room) b += (0.5f * (1 + n.z())) * reflect.cwiseProduct(room);  // from the ceiling
      if (on_marker) b += kMarkerGlow;
      brow[x] = cv::Vec3f(b.z(), b.y(), b.x());  // BGR

      // Projector light: inside its image, facing it, and (with shadows) unoccluded.
      const Eigen::Vector3d pc = m.projector.toCamera(p);
      if (pc.z() <= 0) continue;
      const auto uv = m.projector.project(p);
      if (!uv || uv->x() < -0.5 || uv->y() < -0.5 || uv->x() > m.projector.width - 0.5 ||
          uv->y() > m.projector.height - 0.5)
        continue;
      const Eigen::Vector3d to_light = m.projector_center - p;
      const double dist = to_light.norm();
      const double cos_i = n.cast<double>().dot(to_light / dist);
      if (cos_i <= 0) continue;
      if (fx.shadows) {
        ++row_rays;
        if (m.occluded(p + kShadowBias * n.cast<double>(), m.projector_center)) continue;
      }
      if (with_truth) out.lit.at<uint8_t>(y, x) = 255;
      if (!projector) continue;
      auto cast = [&](double u, double z) {
        return projected ? projected->rgb(u, projected->sigmaPx(z)) : m.pattern->rgb(u);
      };
      std::array<float, 3> rgb{};
      if (along.squaredNorm() > 0) {  // the stripes at each moment of the exposure
        for (const double s : samples) {
          const Eigen::Vector3d q = m.projector.toCamera(p + s * along);
          const auto uq = m.projector.projectCamera(q);
          const auto c = uq ? cast(uq->x(), q.z()) : std::array<float, 3>{};
          for (int i = 0; i < 3; ++i)
            rgb[i] += c[i] / static_cast<float>(samples.size());
        }
      } else {
        rgb = cast(uv->x(), pc.z());
      }
      const double irradiance = kProjectorPower * std::pow(m.projector_distance / dist, 2);
      const double e = fx.foreshortening ? irradiance * cos_i : irradiance;
      const Eigen::Vector3f l =
          static_cast<float>(e) * reflect.cwiseProduct(Eigen::Vector3f(rgb[0], rgb[1], rgb[2]));
      prow[x] = cv::Vec3f(l.z(), l.y(), l.x());
      if (surface) {  // the surface's reflection: the light's colour, not the albedo's
        const double spec = on_marker
                                ? specularTerm(n.cast<double>(), to_light / dist, -dir,
                                               surface->film_roughness, surface->film_index)
                                : sebum * specularTerm(n.cast<double>(), to_light / dist, -dir,
                                                       surface->roughness, surface->sebum_index);
        const auto g = static_cast<float>(irradiance * spec);
        grow[x] = cv::Vec3f(g * rgb[2], g * rgb[1], g * rgb[0]);
      }
    }
    rays += row_rays;
  });
  out.rays = rays;
  // The glow and the ambient light move with the skin's material across the image.
  if (moving) base = applyMotionBlur(base, motion, samples);
  if (fx.subsurface && o.skin_scatter) {
    // The kernel in millimetres of skin, at the median depth of the lit skin.
    std::vector<float> lit_depth;
    for (int y = 0; y < H; y += 4) {
      const float* d = depth.ptr<float>(y);
      const auto* l = proj.ptr<cv::Vec3f>(y);
      for (int x = 0; x < W; x += 4)
        if (std::isfinite(d[x]) && l[x][0] + l[x][1] + l[x][2] > 0) lit_depth.push_back(d[x]);
    }
    if (!lit_depth.empty()) {
      auto mid = lit_depth.begin() + static_cast<std::ptrdiff_t>(lit_depth.size() / 2);
      std::nth_element(lit_depth.begin(), mid, lit_depth.end());
      proj = applySkinScatter(proj, *o.skin_scatter, camera.K(0, 0) / *mid);
    }
  } else if (fx.subsurface && o.subsurface_sigma_px > 0) {
    cv::GaussianBlur(proj, proj, cv::Size(), o.subsurface_sigma_px);
  }
  cv::Mat radiance = proj + base;
  if (surface) radiance += glint;
  out.image = exposeSensor(
      fx.defocus && o.lens ? applyLens(radiance, depth, camera, *o.lens) : radiance, o);
  return out;
}

cv::Mat exposeSensor(cv::Mat radiance, const RenderOptions& o) {
  const int H = radiance.rows, W = radiance.cols;
  cv::Mat image;
  if (o.effects.defocus && !o.lens && o.defocus_sigma_px > 0)
    cv::GaussianBlur(radiance, radiance, cv::Size(), o.defocus_sigma_px);
  if (o.sensor)
    return exposeElectrons(radiance, o.exposure, *o.sensor, o.format == PixelFormat::kBayerRG8,
                           o.noise_seed, o.effects.noise);

  // Sensor: linear radiance → DN, noise, 8 bits, then the colour filter array.
  std::mt19937_64 rng(o.noise_seed);
  std::normal_distribution<float> gauss(0.f, 1.f);
  const float gain = static_cast<float>(255.0 * o.exposure);
  if (o.format == PixelFormat::kBayerRG8) {
    image.create(H, W, CV_8U);
    for (int y = 0; y < H; ++y) {
      const auto* r = radiance.ptr<cv::Vec3f>(y);
      auto* dst = image.ptr<uint8_t>(y);
      for (int x = 0; x < W; ++x) {
        // RGGB: R at (even, even), B at (odd, odd), G elsewhere. Channel index in BGR.
        const int ch = (y % 2 == 0) ? (x % 2 == 0 ? 2 : 1) : (x % 2 == 0 ? 1 : 0);
        float dn = gain * r[x][ch];
        if (o.effects.noise)
          dn += gauss(rng) * std::sqrt(static_cast<float>(o.shot_noise) * std::max(dn, 0.f) +
                                       static_cast<float>(o.read_noise_dn * o.read_noise_dn));
        dst[x] = cv::saturate_cast<uint8_t>(std::lround(dn));
      }
    }
  } else {
    image.create(H, W, CV_8UC3);
    for (int y = 0; y < H; ++y) {
      const auto* r = radiance.ptr<cv::Vec3f>(y);
      auto* dst = image.ptr<cv::Vec3b>(y);
      for (int x = 0; x < W; ++x)
        for (int c = 0; c < 3; ++c) {
          float dn = gain * r[x][c];
          if (o.effects.noise)
            dn += gauss(rng) * std::sqrt(static_cast<float>(o.shot_noise) * std::max(dn, 0.f) +
                                         static_cast<float>(o.read_noise_dn * o.read_noise_dn));
          dst[x][c] = cv::saturate_cast<uint8_t>(std::lround(dn));
        }
    }
  }
  return image;
}

}  // namespace handscan::sim
