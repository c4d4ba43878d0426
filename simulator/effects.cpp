#include "simulator/effects.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>

namespace handscan::sim {

double circleOfConfusionPx(const LensModel& lens, double depth_mm) {
  const double f = lens.focal_mm, s = lens.focus_mm, aperture = f / lens.f_number;
  if (!(depth_mm > f) || !(s > f)) return 0;
  return aperture * f * std::abs(depth_mm - s) / (depth_mm * (s - f)) / lens.pixel_mm;
}

double diffractionSigmaPx(const LensModel& lens, double wavelength_um) {
  return 0.42 * wavelength_um * 1e-3 * lens.f_number / lens.pixel_mm;
}

double lensSigmaPx(const LensModel& lens, double depth_mm, int c) {
  const double disk = circleOfConfusionPx(lens, depth_mm) / 4;
  const double airy = lens.diffraction ? diffractionSigmaPx(lens, kChannelWavelengthUm[c]) : 0;
  return std::sqrt(disk * disk + airy * airy);
}

Eigen::Vector2d thinPrismSource(const LensModel& lens, const PinholeModel& camera, double x,
                                double y) {
  const double fx = camera.K(0, 0), fy = camera.K(1, 1), cx = camera.K(0, 2), cy = camera.K(1, 2);
  const double nx = (x - cx) / fx, ny = (y - cy) / fy;
  const double shift = lens.thin_prism * (nx * nx + ny * ny);
  return {x - fx * shift * std::cos(lens.thin_prism_angle),
          y - fy * shift * std::sin(lens.thin_prism_angle)};
}

namespace {

// The sampling of ProjectedPattern's precomputed profiles: 8 samples a panel pixel.
constexpr int kProfileSteps = 8;

double normalCdf(double z) {
  return 0.5 * std::erfc(-z / std::sqrt(2.0));
}

}  // namespace

ProjectedPattern::ProjectedPattern(const StripePattern& pattern, const ProjectorModel& model)
    : model_(model) {
  lens_.focal_mm = model.focal_mm;
  lens_.pixel_mm = model.pixel_mm;
  lens_.f_number = model.f_number;
  lens_.focus_mm = model.focus_mm;
  const int W = pattern.spec().width;
  column_.resize(W);
  for (int u = 0; u < W; ++u) {
    const auto code = pattern.rgb(u);  // what pattern.png holds at column u
    for (int c = 0; c < 3; ++c) {
      const double v = std::lround(255 * std::clamp(code[c], 0.f, 1.f)) / 255.0;
      column_[u][c] =
          static_cast<float>(model.black + (1 - model.black) * std::pow(v, model.gamma));
    }
  }
  // Levels from the blur at focus up to 11 px, by 2^¼ (blended in σ², a profile between two is
  // within 0.3 % of full scale of its own), and one profile each.
  const double first = std::max(model.edge_sigma_px, 0.05), step = std::pow(2.0, 0.25);
  for (double s = first; s < 11 * step; s *= step)
    level_sigma_.push_back(s);
  level_.resize(level_sigma_.size());
  tbb::parallel_for(size_t{0}, level_sigma_.size(), [&](size_t k) {
    level_[k].resize(static_cast<size_t>(W) * kProfileSteps + 1);
    for (size_t i = 0; i < level_[k].size(); ++i)
      level_[k][i] = rgbExact(static_cast<double>(i) / kProfileSteps - 0.5, level_sigma_[k]);
  });
}

double ProjectedPattern::sigmaPx(double depth_mm) const {
  const double disk = circleOfConfusionPx(lens_, depth_mm) / 4;
  return std::sqrt(disk * disk + model_.edge_sigma_px * model_.edge_sigma_px);
}

std::array<float, 3> ProjectedPattern::rgbExact(double u, double sigma) const {
  // Pixel j is lit over j ± fill/2 with column_[j] / fill (a uniform field keeps its mean):
  // its share of a Gaussian of σ about u is the difference of two normal CDFs.
  sigma = std::max(sigma, 1e-3);
  const double half = model_.fill / 2;
  const int W = static_cast<int>(column_.size());
  const int j0 = std::max(0, static_cast<int>(std::floor(u - 6 * sigma - 1)));
  const int j1 = std::min(W - 1, static_cast<int>(std::ceil(u + 6 * sigma + 1)));
  std::array<double, 3> acc{};
  for (int j = j0; j <= j1; ++j) {
    const double w = normalCdf((j + half - u) / sigma) - normalCdf((j - half - u) / sigma);
    for (int c = 0; c < 3; ++c)
      acc[c] += w * column_[j][c];
  }
  std::array<float, 3> out;
  for (int c = 0; c < 3; ++c)
    out[c] = static_cast<float>(acc[c] / model_.fill);
  return out;
}

std::array<float, 3> ProjectedPattern::rgb(double u, double sigma) const {
  const double x = (u + 0.5) * kProfileSteps;
  const double last = static_cast<double>(level_.front().size() - 1);
  if (!(x >= 0) || x > last) return rgbExact(u, sigma);
  const size_t i = std::min(static_cast<size_t>(x), level_.front().size() - 2);
  const float f = static_cast<float>(x - static_cast<double>(i));
  auto lerp = [](const std::array<float, 3>& a, const std::array<float, 3>& b, float t) {
    return std::array<float, 3>{a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]),
                                a[2] + t * (b[2] - a[2])};
  };
  auto sample = [&](size_t k) { return lerp(level_[k][i], level_[k][i + 1], f); };
  if (sigma >= level_sigma_.back()) return sample(level_sigma_.size() - 1);  // the widest
  sigma = std::max(sigma, level_sigma_.front());
  size_t k = 0;  // level_sigma_[k] <= σ < level_sigma_[k + 1]
  while (level_sigma_[k + 1] <= sigma)
    ++k;
  // In σ², as the lens's levels: the blend then has the blur's own second moment.
  const double s0 = level_sigma_[k] * level_sigma_[k],
               s1 = level_sigma_[k + 1] * level_sigma_[k + 1];
  return lerp(sample(k), sample(k + 1), static_cast<float>((sigma * sigma - s0) / (s1 - s0)));
}

std::vector<double> exposureSamples(double offset, int count) {
  std::vector<double> t(static_cast<size_t>(std::max(count, 1)));
  for (size_t i = 0; i < t.size(); ++i)
    t[i] = offset - 0.5 + (static_cast<double>(i) + 0.5) / static_cast<double>(t.size());
  return t;
}

double scatterMtf(const SkinScatter& s, int c, double cycles_per_mm) {
  auto gauss = [&](double sigma_mm) {
    return std::exp(-2 * M_PI * M_PI * sigma_mm * sigma_mm * cycles_per_mm * cycles_per_mm);
  };
  return (1 - s.diffuse) * gauss(s.surface_mm) + s.diffuse * gauss(s.scatter_mm[c]);
}

namespace {

// The blur levels a pixel's σ is interpolated between (px); the first is no blur.
constexpr std::array<float, 12> kLevels = {0.f, 0.25f, 0.5f, 0.75f, 1.f, 1.4f,
                                           2.f, 2.8f,  4.f,  5.6f,  8.f, 11.f};

// A sampled Gaussian of σ over ±4σ (at least ±1 px), and the variance it really has: below
// about 0.6 px a sampled Gaussian is narrower than its σ.
cv::Mat gaussianKernel(double sigma, double* variance) {
  const int half = std::max(1, static_cast<int>(std::ceil(4 * sigma)));
  cv::Mat k = cv::getGaussianKernel(2 * half + 1, sigma, CV_32F);
  double v = 0;
  for (int i = -half; i <= half; ++i)
    v += k.at<float>(i + half) * static_cast<double>(i * i);
  if (variance) *variance = v;
  return k;
}

cv::Mat gaussian(const cv::Mat& in, double sigma) {
  if (sigma <= 0) return in.clone();
  const cv::Mat k = gaussianKernel(sigma, nullptr);
  cv::Mat out;
  cv::sepFilter2D(in, out, -1, k, k, cv::Point(-1, -1), 0, cv::BORDER_REPLICATE);
  return out;
}

// (thread_local: each rendering thread keeps its own. The parallel loops below reach it through
// a reference, as a thread_local named inside a worker's lambda would be the worker's own.)
struct LensScratch {
  cv::Mat sigma, reach;
  std::vector<cv::Mat> levels;
};
LensScratch& threadLensScratch() {
  thread_local LensScratch scratch;
  return scratch;
}

// Bilinear sample of channel c at (x, y); 0 outside the image.
float sampleChannel(const cv::Mat& img, double x, double y, int c) {
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  const float fx = static_cast<float>(x - x0), fy = static_cast<float>(y - y0);
  auto at = [&](int xx, int yy) {
    if (xx < 0 || yy < 0 || xx >= img.cols || yy >= img.rows) return 0.f;
    return img.ptr<cv::Vec3f>(yy)[xx][c];
  };
  return (1 - fy) * ((1 - fx) * at(x0, y0) + fx * at(x0 + 1, y0)) +
         fy * ((1 - fx) * at(x0, y0 + 1) + fx * at(x0 + 1, y0 + 1));
}

// Vignetting and lateral chromatic aberration, about the principal point, in one pass.
cv::Mat vignetteAndShift(const cv::Mat& radiance, const PinholeModel& camera,
                         const LensModel& lens) {
  const int W = radiance.cols, H = radiance.rows;
  const double fx = camera.K(0, 0), fy = camera.K(1, 1), cx = camera.K(0, 2), cy = camera.K(1, 2);
  const double corner = std::max({std::hypot(cx, cy), std::hypot(W - 1 - cx, cy),
                                  std::hypot(cx, H - 1 - cy), std::hypot(W - 1 - cx, H - 1 - cy)});
  // Red (BGR index 2) magnified by 1 + a, blue (0) shrunk by 1 − a: the image of a point at
  // radius r lies at r (1 ± a), so each output pixel samples the light at r / (1 ± a).
  const double a = corner > 0 ? lens.lateral_ca_px / corner : 0;
  const double red = 1 / (1 + a), blue = 1 / (1 - a);
  cv::Mat out(H, W, CV_32FC3);
  tbb::parallel_for(0, H, [&](int y) {
    auto* o = out.ptr<cv::Vec3f>(y);
    const auto* in = radiance.ptr<cv::Vec3f>(y);
    const double ny = (y - cy) / fy;
    for (int x = 0; x < W; ++x) {
      cv::Vec3f v = in[x];
      if (a != 0) {
        v[2] = sampleChannel(radiance, cx + (x - cx) * red, cy + (y - cy) * red, 2);
        v[0] = sampleChannel(radiance, cx + (x - cx) * blue, cy + (y - cy) * blue, 0);
      }
      if (lens.vignetting > 0) {
        const double nx = (x - cx) / fx;
        const double cos4 = std::pow(1 / (1 + nx * nx + ny * ny), 2);  // of the off-axis angle
        v *= static_cast<float>(lens.vignetting == 1 ? cos4 : std::pow(cos4, lens.vignetting));
      }
      o[x] = v;
    }
  });
  return out;
}

}  // namespace

cv::Mat applyLens(const cv::Mat& radiance, const cv::Mat& depth, const PinholeModel& camera,
                  const LensModel& lens) {
  CV_Assert(radiance.type() == CV_32FC3 && depth.type() == CV_32F &&
            radiance.size() == depth.size());
  const int W = radiance.cols, H = radiance.rows;
  const cv::Mat light = vignetteAndShift(radiance, camera, lens);
  // Each pixel's σ per channel; where no surface, the largest of its neighbours' within 7 px
  // (the blur of a defocused surface reaches past its silhouette), else the in-focus blur.
  LensScratch& scratch = threadLensScratch();
  cv::Mat& sigma = scratch.sigma;
  cv::Mat& reach = scratch.reach;
  sigma.create(H, W, CV_32FC3);
  sigma.setTo(cv::Scalar::all(0));
  cv::Vec3f in_focus;
  std::array<double, 3> airy2{};  // diffraction's σ² by channel: the same at every depth
  for (int c = 0; c < 3; ++c) {
    in_focus[c] = static_cast<float>(lensSigmaPx(lens, lens.focus_mm, c));
    if (lens.diffraction) airy2[c] = std::pow(diffractionSigmaPx(lens, kChannelWavelengthUm[c]), 2);
  }
  tbb::parallel_for(0, H, [&](int y) {  // lensSigmaPx, its circle of confusion once a pixel
    const float* d = depth.ptr<float>(y);
    auto* s = sigma.ptr<cv::Vec3f>(y);
    for (int x = 0; x < W; ++x)
      if (std::isfinite(d[x])) {
        const double disk = circleOfConfusionPx(lens, d[x]) / 4;
        for (int c = 0; c < 3; ++c)
          s[x][c] = static_cast<float>(std::sqrt(disk * disk + airy2[c]));
      }
  });
  cv::dilate(sigma, reach, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(15, 15)));
  std::vector<float> row_most(H, 0.f);
  tbb::parallel_for(0, H, [&](int y) {
    const float* d = depth.ptr<float>(y);
    auto* s = sigma.ptr<cv::Vec3f>(y);
    const auto* r = reach.ptr<cv::Vec3f>(y);
    float m = 0;
    for (int x = 0; x < W; ++x) {
      if (!std::isfinite(d[x]))
        for (int c = 0; c < 3; ++c)
          s[x][c] = std::max(r[x][c], in_focus[c]);
      for (int c = 0; c < 3; ++c)
        s[x][c] = std::min(s[x][c], kLevels.back());
      m = std::max({m, s[x][0], s[x][1], s[x][2]});
    }
    row_most[y] = m;
  });
  const float most = *std::max_element(row_most.begin(), row_most.end());
  // The light blurred at every level up to the largest σ, then each pixel interpolated between
  // the two levels either side of its own (a gather: each pixel takes its own depth's blur).
  std::vector<cv::Mat>& levels = scratch.levels;  // kept: the next frame blurs into the same memory
  levels.resize(kLevels.size());
  levels[0] = light;
  std::vector<float> var{0.f};  // each level's variance as blurred (px²)
  size_t used = 1;
  std::vector<cv::Mat> kernels(1);
  for (size_t k = 1; k < kLevels.size() && kLevels[k - 1] < most; ++k, ++used) {
    double v = 0;
    kernels.push_back(gaussianKernel(kLevels[k], &v));
    var.push_back(static_cast<float>(v));
  }
  // The two levels a pixel's channel blends (the same rule as below).
  auto bracket = [&](float s) {
    const float v2 = s * s;
    size_t k = 0;
    while (k + 2 < used && var[k + 1] <= v2)
      ++k;
    return k;
  };
  // Each level is read only by the pixels whose σ it brackets: blur only the rectangle around
  // them (a far surface's few pixels need a wide kernel, the hand's many a narrow one).
  std::vector<int> lo_x(used * H, W), hi_x(used * H, -1);
  tbb::parallel_for(0, H, [&](int y) {
    const auto* s = sigma.ptr<cv::Vec3f>(y);
    for (int x = 0; x < W; ++x)
      for (int c = 0; c < 3; ++c) {
        const size_t k = bracket(s[x][c]);
        for (size_t j = k; j <= std::min(k + 1, used - 1); ++j) {
          lo_x[j * H + y] = std::min(lo_x[j * H + y], x);
          hi_x[j * H + y] = std::max(hi_x[j * H + y], x);
        }
      }
  });
  for (size_t k = 1; k < used; ++k) {
    int x0 = W, x1 = -1, y0 = H, y1 = -1;
    for (int y = 0; y < H; ++y)
      if (hi_x[k * H + y] >= 0) {
        x0 = std::min(x0, lo_x[k * H + y]);
        x1 = std::max(x1, hi_x[k * H + y]);
        y0 = std::min(y0, y);
        y1 = y;
      }
    const cv::Mat& kernel = kernels[k];
    levels[k].create(H, W, CV_32FC3);
    if (x1 < 0) continue;  // no pixel reads it
    const cv::Rect roi(x0, y0, x1 - x0 + 1, y1 - y0 + 1);
    cv::Mat dst = levels[k](roi);
    // On a region of a larger image the filter reads the pixels around it, as a whole-image
    // blur would.
    cv::sepFilter2D(light(roi), dst, -1, kernel, kernel, cv::Point(-1, -1), 0,
                    cv::BORDER_REPLICATE);
  }
  cv::Mat out(H, W, CV_32FC3);
  tbb::parallel_for(0, H, [&](int y) {
    const auto* s = sigma.ptr<cv::Vec3f>(y);
    auto* o = out.ptr<cv::Vec3f>(y);
    for (int x = 0; x < W; ++x)
      for (int c = 0; c < 3; ++c) {
        const float v2 = s[x][c] * s[x][c];
        const size_t k = bracket(s[x][c]);
        if (k + 1 >= used) {
          o[x][c] = levels[k].ptr<cv::Vec3f>(y)[x][c];
          continue;
        }
        // In variance: the blend of the two levels then has the pixel's own second moment.
        const float t = std::clamp((v2 - var[k]) / (var[k + 1] - var[k]), 0.f, 1.f);
        o[x][c] =
            (1 - t) * levels[k].ptr<cv::Vec3f>(y)[x][c] + t * levels[k + 1].ptr<cv::Vec3f>(y)[x][c];
      }
  });
  return out;
}

cv::Mat applyMotionBlur(const cv::Mat& light, const cv::Mat& motion,
                        const std::vector<double>& samples) {
  CV_Assert(light.type() == CV_32FC3 && motion.type() == CV_32FC2 && light.size() == motion.size());
  cv::Mat out(light.size(), CV_32FC3);
  const float inv = 1.f / static_cast<float>(samples.size());
  tbb::parallel_for(0, light.rows, [&](int y) {
    const auto* m = motion.ptr<cv::Vec2f>(y);
    const auto* in = light.ptr<cv::Vec3f>(y);
    auto* o = out.ptr<cv::Vec3f>(y);
    for (int x = 0; x < light.cols; ++x) {
      if (m[x][0] == 0 && m[x][1] == 0) {
        o[x] = in[x];
        continue;
      }
      cv::Vec3f acc(0, 0, 0);
      for (const double s : samples) {
        const double sx = x - s * m[x][0], sy = y - s * m[x][1];
        for (int c = 0; c < 3; ++c)
          acc[c] += sampleChannel(light, std::clamp(sx, 0.0, light.cols - 1.0),
                                  std::clamp(sy, 0.0, light.rows - 1.0), c);
      }
      o[x] = acc * inv;
    }
  });
  return out;
}

cv::Mat applySkinScatter(const cv::Mat& light, const SkinScatter& s, double px_per_mm) {
  CV_Assert(light.type() == CV_32FC3);
  std::vector<cv::Mat> ch;
  cv::split(light, ch);
  tbb::parallel_for(0, 3, [&](int c) {
    const cv::Mat near = gaussian(ch[c], s.surface_mm * px_per_mm);
    const cv::Mat far = gaussian(ch[c], s.scatter_mm[c] * px_per_mm);
    cv::addWeighted(near, 1 - s.diffuse, far, s.diffuse, 0, ch[c]);
  });
  cv::Mat out;
  cv::merge(ch, out);
  return out;
}

namespace {

// The fixed pattern at pixel (x, y), a function of the seed and the pixel alone (splitmix64 of
// both): the same in every frame with nothing stored per camera. Its Gaussians are sums of four
// uniform 16-bit parts of a hash, scaled to unit variance (Irwin–Hall; the tails end at ±3.5σ).
// The gain is read where the charge is collected, the dark signal where it is read out.
uint64_t splitmix(uint64_t z) {
  z += 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

float unitGaussian(uint64_t h) {
  float sum = 0;
  for (int i = 0; i < 4; ++i)
    sum += static_cast<float>((h >> (16 * i)) & 0xFFFF) + 0.5f;
  return (sum / 65536.f - 2.f) * 1.7320508f;  // 4 uniforms: mean 2, variance 1/3
}

// The hash of pixel (x, y)'s `part` (0 gain, 1 dark offset, 2 hot).
uint64_t pixelHash(const SensorModel& s, int x, int y, uint64_t part) {
  return splitmix((s.pattern_seed * 0x100000001B3ull ^
                   (static_cast<uint64_t>(y) << 32 | static_cast<uint32_t>(x))) +
                  part * 0xD1B54A32D192ED03ull);
}

float pixelGain(const SensorModel& s, int x, int y) {
  return std::max(0.f, 1.f + static_cast<float>(s.prnu) * unitGaussian(pixelHash(s, x, y, 0)));
}

struct PixelDark {
  float offset;  // e⁻
  bool hot;
};

PixelDark pixelDark(const SensorModel& s, int x, int y) {
  return {
      std::max(0.f, static_cast<float>(s.dark_e + s.dsnu_e * unitGaussian(pixelHash(s, x, y, 1)))),
      static_cast<double>(pixelHash(s, x, y, 2) >> 11) * 0x1.0p-53 < s.hot_fraction};
}

}  // namespace

cv::Mat exposeElectrons(const cv::Mat& radiance, double exposure, const SensorModel& model,
                        bool bayer, uint64_t noise_seed, bool noise) {
  CV_Assert(radiance.type() == CV_32FC3);
  SensorModel s = model;
  if (!noise) s.prnu = s.dsnu_e = s.read_noise_e = s.hot_fraction = 0;
  const int W = radiance.cols, H = radiance.rows;
  const float to_e = static_cast<float>(exposure * s.full_well_e);
  const float to_dn = static_cast<float>(s.gain * 255.0 / s.full_well_e);
  const float well = static_cast<float>(s.full_well_e);
  auto channelAt = [](int x, int y) {  // RGGB, as BGR indices
    return (y % 2 == 0) ? (x % 2 == 0 ? 2 : 1) : (x % 2 == 0 ? 1 : 0);
  };
  // Charge collected: each pixel's light through its filter, times its own gain.
  const int planes = bayer ? 1 : 3;
  cv::Mat charge(H, W, CV_32FC(planes));
  tbb::parallel_for(0, H, [&](int y) {
    const auto* r = radiance.ptr<cv::Vec3f>(y);
    float* q = charge.ptr<float>(y);
    for (int x = 0; x < W; ++x) {
      const float g = pixelGain(s, x, y);
      if (bayer) {
        q[x] = to_e * r[x][channelAt(x, y)] * g;
      } else {
        for (int c = 0; c < 3; ++c)
          q[3 * x + c] = to_e * r[x][c] * g;
      }
    }
  });
  if (bayer && s.crosstalk > 0) {  // a share of each pixel's charge reaches its 4 neighbours
    cv::Mat near;
    const cv::Mat cross = (cv::Mat_<float>(3, 3) << 0, 1, 0, 1, 0, 1, 0, 1, 0);
    cv::filter2D(charge, near, CV_32F, cross, cv::Point(-1, -1), 0, cv::BORDER_REFLECT_101);
    const float k = static_cast<float>(s.crosstalk);
    charge = (1 - 4 * k) * charge + k * near;
  }
  // Dark signal, shot noise (Poisson, as a Gaussian of the charge's variance) and read noise
  // (one Gaussian of their summed variance), the well's limit, gain to DN, 8 bits; hot pixels
  // read near full scale. Each row has its own generator, seeded from noise_seed and the row.
  cv::Mat image(H, W, bayer ? CV_8U : CV_8UC3);
  const float read2 = static_cast<float>(s.read_noise_e * s.read_noise_e);
  tbb::parallel_for(0, H, [&](int y) {
    std::mt19937_64 rng(noise_seed * 0x9E3779B97F4A7C15ull + static_cast<uint64_t>(y));
    std::normal_distribution<float> gauss(0.f, 1.f);
    const float* q = charge.ptr<float>(y);
    uint8_t* dst = image.ptr<uint8_t>(y);
    for (int x = 0; x < W; ++x) {
      const PixelDark p = pixelDark(s, x, y);
      for (int c = 0; c < planes; ++c) {
        float e = std::max(0.f, q[planes * x + c]) + p.offset;
        const float var = (noise ? e : 0.f) + read2;
        if (var > 0) e += gauss(rng) * std::sqrt(var);
        const float dn = p.hot ? 250.f : std::min(e, well) * to_dn;
        dst[planes * x + c] = cv::saturate_cast<uint8_t>(std::lround(dn));
      }
    }
  });
  return image;
}

double specularTerm(const Eigen::Vector3d& n, const Eigen::Vector3d& to_light,
                    const Eigen::Vector3d& to_viewer, double m, double index) {
  const double cos_i = n.dot(to_light), cos_o = n.dot(to_viewer);
  if (cos_i <= 0 || cos_o <= 0) return 0;
  const Eigen::Vector3d h = (to_light + to_viewer).normalized();
  const double cos_h = n.dot(h), vh = to_viewer.dot(h);
  if (cos_h <= 0 || vh <= 0) return 0;
  const double c2 = cos_h * cos_h, tan2 = (1 - c2) / c2;
  const double D = std::exp(-tan2 / (m * m)) / (M_PI * m * m * c2 * c2);
  const double G = std::min({1.0, 2 * cos_h * cos_o / vh, 2 * cos_h * cos_i / vh});
  const double r = (index - 1) / (index + 1), f0 = r * r;
  const double q = 1 - vh, q2 = q * q;
  const double F = f0 + (1 - f0) * q2 * q2 * q;
  return M_PI * F * D * G / (4 * cos_o);
}

}  // namespace handscan::sim
