#include "processing/markers/detect.h"

#include <algorithm>
#include <array>
#include <cmath>
#ifdef __SSE2__
#include <emmintrin.h>
#endif
#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#endif

#include "core/enum_names.h"

namespace handscan {

constexpr EnumName<BlobReject> kBlobRejectNames[] = {
    {BlobReject::kNone, "accepted"},       {BlobReject::kSmall, "small"},
    {BlobReject::kLarge, "large"},         {BlobReject::kElongated, "elongated"},
    {BlobReject::kSaturated, "saturated"}, {BlobReject::kFaint, "faint"}};

const char* toString(BlobReject r) {
  return nameIn(kBlobRejectNames, r);
}

namespace {

// Greenness ×2 of one cell, in integers: G1 + G2 − 2·max(R, B).
struct Mosaic {
  const uint8_t* data;
  int stride;  // bytes per image row
  int cells_x, cells_y;
  bool bayer;
  int s2(int cx, int cy) const {
    if (bayer) {
      const uint8_t* r0 = data + static_cast<size_t>(2 * cy) * stride + 2 * cx;
      const uint8_t* r1 = r0 + stride;
      return r0[1] + r1[0] - 2 * std::max(r0[0], r1[1]);
    }
    const uint8_t* p = data + static_cast<size_t>(cy) * stride + 3 * cx;
    return 2 * p[1] - 2 * std::max(p[0], p[2]);
  }
  // Green level ×2 of a cell.
  int g2(int cx, int cy) const {
    if (bayer) {
      const uint8_t* r0 = data + static_cast<size_t>(2 * cy) * stride + 2 * cx;
      return r0[1] + r0[stride];
    }
    return 2 * data[static_cast<size_t>(cy) * stride + 3 * cx + 1];
  }
  bool clipped(int cx, int cy) const {
    if (bayer) {
      const uint8_t* r0 = data + static_cast<size_t>(2 * cy) * stride + 2 * cx;
      return r0[1] == 255 || r0[stride] == 255;
    }
    return data[static_cast<size_t>(cy) * stride + 3 * cx + 1] == 255;
  }
  // Pixel coordinates of a cell's centre.
  double u(double cx) const { return bayer ? 2 * cx + 0.5 : cx; }
  double v(double cy) const { return bayer ? 2 * cy + 0.5 : cy; }
};

// Background level and spread of the greenness from every 32nd cell row (every other cell):
// a histogram gives the median and the median absolute deviation without sorting.
int threshold2(const Mosaic& m, const DetectOptions& o) {
  std::array<uint32_t, 1021> hist{};  // s2 in [-510, 510]
  uint32_t n = 0;
  for (int cy = 8; cy < m.cells_y; cy += 32)
    for (int cx = 1; cx < m.cells_x; cx += 2) {
      hist[static_cast<size_t>(m.s2(cx, cy) + 510)]++;
      ++n;
    }
  if (n == 0) return 2 * o.min_contrast;
  auto quantile = [](const auto& h, uint32_t rank) {
    uint32_t acc = 0;
    for (size_t i = 0; i < h.size(); ++i)
      if ((acc += h[i]) > rank) return static_cast<int>(i);
    return static_cast<int>(h.size()) - 1;
  };
  const int median = quantile(hist, n / 2) - 510;
  std::array<uint32_t, 1021> dev{};
  for (size_t i = 0; i < hist.size(); ++i)
    dev[static_cast<size_t>(std::abs(static_cast<int>(i) - 510 - median))] += hist[i];
  const int mad = quantile(dev, n / 2);
  const double sigma = std::max(1.0, 1.4826 * mad);
  return std::max(2 * o.min_contrast,
                  median + static_cast<int>(std::lround(o.noise_sigmas * sigma)));
}

#if defined(__x86_64__) && defined(__GNUC__)
// The same test as scanRow's SSE2 loop, 16 cells at a time; returns where it stopped.
__attribute__((target("avx2"))) int scanRowAvx2(const uint8_t* r0, const uint8_t* r1, int cells,
                                                int t2, int* start, int cy,
                                                std::vector<uint32_t>* runs) {
  const __m256i lo = _mm256_set1_epi16(0x00ff);
  const __m256i thr = _mm256_set1_epi16(static_cast<int16_t>(t2));
  int cx = 0;
  auto close = [&](int end) {
    runs->push_back(static_cast<uint32_t>(cy) << 16 | static_cast<uint32_t>(*start));
    runs->push_back(static_cast<uint32_t>(end));
    *start = -1;
  };
  for (; cx + 16 <= cells; cx += 16) {
    const __m256i a = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(r0 + 2 * cx));
    const __m256i b = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(r1 + 2 * cx));
    const __m256i rb = _mm256_max_epi16(_mm256_and_si256(a, lo), _mm256_srli_epi16(b, 8));
    const __m256i s2 =
        _mm256_sub_epi16(_mm256_add_epi16(_mm256_srli_epi16(a, 8), _mm256_and_si256(b, lo)),
                         _mm256_add_epi16(rb, rb));
    const unsigned mask = static_cast<unsigned>(_mm256_movemask_epi8(_mm256_cmpgt_epi16(s2, thr)));
    if (mask == 0) {
      if (*start >= 0) close(cx);
      continue;
    }
    for (int k = 0; k < 16; ++k) {
      const bool on = mask & (1u << (2 * k));
      if (on && *start < 0) *start = cx + k;
      if (!on && *start >= 0) close(cx + k);
    }
  }
  return cx;
}
const bool kHaveAvx2 = __builtin_cpu_supports("avx2");
#endif

// Appends the runs of cells with s2 > t2 in cell row cy as (cy << 16 | x0, x1) pairs.
void scanRow(const Mosaic& m, int cy, int t2, std::vector<uint32_t>* runs) {
  int start = -1;
  auto close = [&](int end) {
    runs->push_back(static_cast<uint32_t>(cy) << 16 | static_cast<uint32_t>(start));
    runs->push_back(static_cast<uint32_t>(end));
    start = -1;
  };
  int cx = 0;
#if defined(__x86_64__) && defined(__GNUC__)
  if (m.bayer && kHaveAvx2) {
    const uint8_t* r0 = m.data + static_cast<size_t>(2 * cy) * m.stride;
    cx = scanRowAvx2(r0, r0 + m.stride, m.cells_x, t2, &start, cy, runs);
  }
#endif
#ifdef __SSE2__
  if (m.bayer) {
    const uint8_t* r0 = m.data + static_cast<size_t>(2 * cy) * m.stride;
    const uint8_t* r1 = r0 + m.stride;
    const __m128i lo = _mm_set1_epi16(0x00ff);
    const __m128i thr = _mm_set1_epi16(static_cast<int16_t>(t2));
    for (; cx + 8 <= m.cells_x; cx += 8) {
      const __m128i a = _mm_loadu_si128(reinterpret_cast<const __m128i*>(r0 + 2 * cx));  // R G1
      const __m128i b = _mm_loadu_si128(reinterpret_cast<const __m128i*>(r1 + 2 * cx));  // G2 B
      const __m128i red = _mm_and_si128(a, lo), g1 = _mm_srli_epi16(a, 8);
      const __m128i g2 = _mm_and_si128(b, lo), blue = _mm_srli_epi16(b, 8);
      const __m128i rb = _mm_max_epi16(red, blue);
      const __m128i s2 = _mm_sub_epi16(_mm_add_epi16(g1, g2), _mm_add_epi16(rb, rb));
      const int mask = _mm_movemask_epi8(_mm_cmpgt_epi16(s2, thr));
      if (mask == 0) {
        if (start >= 0) close(cx);
        continue;
      }
      for (int k = 0; k < 8; ++k) {
        const bool on = mask & (1 << (2 * k));
        if (on && start < 0) start = cx + k;
        if (!on && start >= 0) close(cx + k);
      }
    }
  }
#endif
  for (; cx < m.cells_x; ++cx) {
    const bool on = m.s2(cx, cy) > t2;
    if (on && start < 0) start = cx;
    if (!on && start >= 0) close(cx);
  }
  if (start >= 0) close(m.cells_x);
}

int find(std::vector<int>& parent, int i) {
  while (parent[static_cast<size_t>(i)] != i) {
    parent[static_cast<size_t>(i)] = parent[static_cast<size_t>(parent[static_cast<size_t>(i)])];
    i = parent[static_cast<size_t>(i)];
  }
  return i;
}

struct Accum {
  double w = 0, wx = 0, wy = 0, wxx = 0, wyy = 0, wxy = 0;
  int cells = 0, clipped = 0, peak2 = 0;
  int x0 = 1 << 30, x1 = -1, y0 = 1 << 30, y1 = -1;  // cell bounds, inclusive
};

// The centroid from the green level above the blob's surroundings (the mean of the ring just
// outside its bounds), over the bounds grown by two cells. The greenness that found the blob
// subtracts the red and blue sites, which the stripes modulate across a dot: weighting by it
// would pull the centre towards the dark stripe.
bool greenCentroid(const Mosaic& m, const Accum& a, double* cx, double* cy) {
  // Two cells of margin: on a bright stripe a dot's rim is not green-dominant, so the cells that
  // found the blob can stop short of the dot's edge on that side.
  const int x0 = std::max(0, a.x0 - 2), x1 = std::min(m.cells_x - 1, a.x1 + 2);
  const int y0 = std::max(0, a.y0 - 2), y1 = std::min(m.cells_y - 1, a.y1 + 2);
  double ring = 0;
  int nring = 0;
  for (int y = y0; y <= y1; ++y)
    for (int x = x0; x <= x1; ++x)
      if (y == y0 || y == y1 || x == x0 || x == x1) ring += m.g2(x, y), ++nring;
  if (nring == 0) return false;
  const double bg = ring / nring / 2;  // per green site
  // Each green site at its own position: the quincunx samples the dot twice as densely as the
  // cells do, which halves the pull of the sampling grid on a small dot.
  double w = 0, wx = 0, wy = 0;
  auto add = [&](double level, double px, double py) {
    const double v = level - bg;
    if (v <= 0) return;
    w += v;
    wx += v * px;
    wy += v * py;
  };
  for (int y = y0 + 1; y < y1; ++y)
    for (int x = x0 + 1; x < x1; ++x) {
      if (m.bayer) {
        const uint8_t* r0 = m.data + static_cast<size_t>(2 * y) * m.stride + 2 * x;
        add(r0[1], 2 * x + 1, 2 * y);
        add(r0[m.stride], 2 * x, 2 * y + 1);
      } else {
        add(m.g2(x, y) / 2.0, x, y);
      }
    }
  if (w <= 0) return false;
  *cx = wx / w;  // pixel coordinates
  *cy = wy / w;
  return true;
}

}  // namespace

Detections detectMarkers(const uint8_t* data, int width, int height, PixelFormat format,
                         const DetectOptions& o, DetectScratch* scratch) {
  Detections out;
  DetectScratch local;
  DetectScratch& s = scratch ? *scratch : local;
  const bool bayer = format == PixelFormat::kBayerRG8;
  const Mosaic m{data, width * bytesPerPixel(format), bayer ? width / 2 : width,
                 bayer ? height / 2 : height, bayer};
  const int t2 = threshold2(m, o);
  out.threshold = static_cast<float>(t2) / 2;

  s.runs.clear();
  for (int cy = 0; cy < m.cells_y; ++cy) {
    scanRow(m, cy, t2, &s.runs);
    if (s.runs.size() / 2 > 64 * o.max_blobs) {
      out.overflow = true;
      return out;
    }
  }
  // Runs touching (8-connected) a run of the previous row belong to its blob.
  const size_t n = s.runs.size() / 2;
  auto row = [&](size_t i) { return static_cast<int>(s.runs[2 * i] >> 16); };
  auto x0 = [&](size_t i) { return static_cast<int>(s.runs[2 * i] & 0xffff); };
  auto x1 = [&](size_t i) { return static_cast<int>(s.runs[2 * i + 1]); };
  s.parent.resize(n);
  for (size_t i = 0; i < n; ++i)
    s.parent[i] = static_cast<int>(i);
  size_t prev_begin = 0, prev_end = 0;  // runs of the previous row
  for (size_t i = 0; i < n;) {
    size_t j = i;
    while (j < n && row(j) == row(i))
      ++j;
    const bool adjacent = prev_end > prev_begin && row(prev_begin) == row(i) - 1;
    if (adjacent) {
      size_t p = prev_begin;
      for (size_t k = i; k < j; ++k) {
        while (p < prev_end && x1(p) < x0(k))
          ++p;
        for (size_t q = p; q < prev_end && x0(q) <= x1(k); ++q) {
          const int a = find(s.parent, static_cast<int>(k)),
                    b = find(s.parent, static_cast<int>(q));
          if (a != b) s.parent[static_cast<size_t>(std::max(a, b))] = std::min(a, b);
        }
      }
    }
    prev_begin = i;
    prev_end = j;
    i = j;
  }
  // Measure each blob: greenness above the threshold weights the centroid and the moments.
  std::vector<int> index(n, -1);
  std::vector<Accum> acc;
  for (size_t i = 0; i < n; ++i) {
    const int r = find(s.parent, static_cast<int>(i));
    if (index[static_cast<size_t>(r)] < 0) {
      if (acc.size() >= o.max_blobs) {
        out.overflow = true;
        return out;
      }
      index[static_cast<size_t>(r)] = static_cast<int>(acc.size());
      acc.emplace_back();
    }
    Accum& a = acc[static_cast<size_t>(index[static_cast<size_t>(r)])];
    const int cy = row(i);
    for (int cx = x0(i); cx < x1(i); ++cx) {
      const int v = m.s2(cx, cy);
      const double w = v - t2;
      a.w += w;
      a.wx += w * cx;
      a.wy += w * cy;
      a.wxx += w * cx * cx;
      a.wyy += w * cy * cy;
      a.wxy += w * cx * cy;
      a.cells++;
      a.x0 = std::min(a.x0, cx);
      a.x1 = std::max(a.x1, cx);
      a.y0 = std::min(a.y0, cy);
      a.y1 = std::max(a.y1, cy);
      a.clipped += m.clipped(cx, cy);
      a.peak2 = std::max(a.peak2, v);
    }
  }
  for (const Accum& a : acc) {
    Blob2D b;
    const double mx = a.wx / a.w, my = a.wy / a.w;
    if (!greenCentroid(m, a, &b.u, &b.v)) {
      b.u = m.u(mx);
      b.v = m.v(my);
    }
    b.cells = a.cells;
    b.peak = static_cast<float>(a.peak2) / 2;
    const double sxx = a.wxx / a.w - mx * mx, syy = a.wyy / a.w - my * my,
                 sxy = a.wxy / a.w - mx * my;
    const double mean = (sxx + syy) / 2, d = std::sqrt((sxx - syy) * (sxx - syy) / 4 + sxy * sxy);
    b.roundness =
        mean + d > 0 ? static_cast<float>(std::sqrt(std::max(0.0, mean - d) / (mean + d))) : 1.0f;
    if (a.cells < o.min_cells)
      b.reject = BlobReject::kSmall;
    else if (a.cells > o.max_cells)
      b.reject = BlobReject::kLarge;
    else if (a.peak2 < 2 * t2)
      b.reject = BlobReject::kFaint;
    else if (a.cells >= 9 && b.roundness < o.min_roundness)
      b.reject = BlobReject::kElongated;
    else if (a.clipped > o.max_saturated * a.cells)
      b.reject = BlobReject::kSaturated;
    (b.reject == BlobReject::kNone ? out.blobs : out.rejected).push_back(b);
  }
  return out;
}

}  // namespace handscan
