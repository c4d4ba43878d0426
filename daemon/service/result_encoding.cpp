#include "daemon/service/result_encoding.h"

#include <sys/mman.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <atomic>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/mesh.h"
#include "processing/oneshot/range_mesh.h"

namespace handscan::service {
namespace fs = std::filesystem;

void encodeResult(const FrameSetResult& r, const std::vector<std::string>& cameras,
                  const ResultComponents& k, v1::FrameSetResult* out) {
  out->set_seq(r.seq);
  out->set_trigger_ns(r.trigger_ns);
  out->set_latency_ms((r.processed_ns - r.trigger_ns) / 1e6);
  out->set_outcome(r.outcome == SetOutcome::kComplete ? v1::OUTCOME_COMPLETE : v1::OUTCOME_PARTIAL);
  out->set_processed(r.processed);
  out->set_projector_lit(r.projector_lit);
  for (size_t c = 0; c < r.missing.size() && c < cameras.size(); ++c)
    if (r.missing[c]) out->add_missing_cameras(cameras[c]);
  if (k.cameras)
    for (size_t c = 0; c < cameras.size(); ++c) {
      v1::CameraFrame* f = out->add_cameras();
      f->set_camera(cameras[c]);
      const bool missing = c < r.missing.size() && r.missing[c];
      f->set_missing(missing);
      if (missing)
        f->set_status("missing");
      else if (c < r.status.size())
        f->set_status(toString(r.status[c]));
    }
  if (r.markers) {
    const MarkerSetResult& m = *r.markers;
    const auto* names = m.segment_names.get();
    auto name = [&](int s) {
      return names && s >= 0 && static_cast<size_t>(s) < names->size() ? (*names)[s]
                                                                       : std::string();
    };
    if (k.markers)
      for (const auto& p : m.points) {
        v1::Marker* x = out->add_markers();
        x->set_segment(name(p.segment));
        x->set_index(p.marker);
        x->set_x(p.position.x());
        x->set_y(p.position.y());
        x->set_z(p.position.z());
        x->set_residual_px(p.residual_px);
        x->set_views(p.views);
      }
    if (k.segments)
      for (size_t s = 0; s < m.segments.size(); ++s) {
        const SegmentMotion& sm = m.segments[s];
        v1::SegmentMotion* x = out->add_segments();
        x->set_segment(name(static_cast<int>(s)));
        x->set_valid(sm.valid);
        if (!sm.valid) continue;
        Eigen::Quaterniond q(sm.world_from_segment.linear());
        if (q.w() < 0) q.coeffs() *= -1;
        x->set_qw(q.w());
        x->set_qx(q.x());
        x->set_qy(q.y());
        x->set_qz(q.z());
        x->set_tx(sm.world_from_segment.translation().x());
        x->set_ty(sm.world_from_segment.translation().y());
        x->set_tz(sm.world_from_segment.translation().z());
        x->set_rms_mm(sm.rms_mm);
        x->set_markers(sm.markers);
      }
  }
  if (k.oneshot && (r.oneshot || r.oneshot_summary)) {
    const OneshotSummary sum = r.oneshot_summary ? *r.oneshot_summary : summarize(*r.oneshot);
    v1::OneshotSummary* o = out->mutable_oneshot();
    o->set_views(sum.views);
    o->set_views_decoded(sum.decoded);
    o->set_decoded_px(sum.decoded_px);
    o->set_triangles(sum.triangles);
    o->set_ms(sum.ms);
  }
  out->set_session(r.session);
}

v1::Preview encodePreview(const Session::LatestFrame& f, int quality, int max_width) {
  auto* data = const_cast<uint8_t*>(f.pixels.data());
  cv::Mat bgr;
  switch (f.format) {
    case PixelFormat::kBayerRG8:
      // OpenCV's name for an RGGB mosaic.
      cv::cvtColor(cv::Mat(f.height, f.width, CV_8UC1, data), bgr, cv::COLOR_BayerBG2BGR);
      break;
    case PixelFormat::kRGB8:
      cv::cvtColor(cv::Mat(f.height, f.width, CV_8UC3, data), bgr, cv::COLOR_RGB2BGR);
      break;
    case PixelFormat::kMono8:
      bgr = cv::Mat(f.height, f.width, CV_8UC1, data);
      break;
  }
  if (max_width > 0 && bgr.cols > max_width) {
    cv::Mat small;
    cv::resize(bgr, small, cv::Size(max_width, bgr.rows * max_width / bgr.cols), 0, 0,
               cv::INTER_AREA);
    bgr = small;
  }
  std::vector<uchar> jpeg;
  cv::imencode(".jpg", bgr, jpeg, {cv::IMWRITE_JPEG_QUALITY, quality});
  v1::Preview p;
  p.set_width(bgr.cols);
  p.set_height(bgr.rows);
  p.set_jpeg(std::string(jpeg.begin(), jpeg.end()));
  return p;
}

v1::Mesh encodeMesh(const FrameSetResult& r, const std::vector<CameraCalibration>& cameras) {
  std::vector<CameraMesh> meshes;
  std::vector<const RangeImage*> ranges;
  for (const auto& v : r.oneshot->views)
    if (v.decoded) {
      meshes.push_back(v.mesh);
      ranges.push_back(&v.range);
    }
  const FusedMesh fused = fuseMeshes(meshes, ranges, cameras);
  // writePly writes files: an anonymous one in memory (memfd), read back through its fd.
  const int fd = ::memfd_create("handscand-mesh", MFD_CLOEXEC);
  if (fd < 0) throw std::runtime_error(std::string("mesh: memfd_create: ") + std::strerror(errno));
  std::string bytes;
  try {
    writePly("/proc/self/fd/" + std::to_string(fd), fused.mesh);
    const off_t size = ::lseek(fd, 0, SEEK_END);
    bytes.resize(static_cast<size_t>(std::max<off_t>(0, size)));
    if (::pread(fd, bytes.data(), bytes.size(), 0) != static_cast<ssize_t>(bytes.size()))
      throw std::runtime_error(std::string("mesh: read back: ") + std::strerror(errno));
  } catch (...) {
    ::close(fd);
    throw;
  }
  ::close(fd);
  v1::Mesh m;
  m.set_seq(r.seq);
  m.set_vertices(fused.mesh.vertices.size());
  m.set_triangles(fused.mesh.triangles.size());
  m.set_ply(std::move(bytes));
  return m;
}

}  // namespace handscan::service
