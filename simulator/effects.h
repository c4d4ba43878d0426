// The physical models behind the renderer's harder effects (docs/sim.md, "Effects"): a thin lens
// (defocus from depth, diffraction, vignetting, lateral chromatic aberration), light scattered
// under the skin by wavelength, and a sensor counted in electrons (full well, gain, shot, read
// and fixed-pattern noise, hot pixels, Bayer crosstalk, 8-bit quantisation after gain).
//
// Each model is off unless the render options carry it (RenderOptions::lens, ::skin_scatter,
// ::sensor); the `ideal` preset carries none and renders as the simulator always has, the
// `realistic` preset all three with the values below (their sources in docs/sim.md).
#pragma once

#include <array>
#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "core/calibration.h"

namespace handscan::sim {

// The wavelengths (µm) the three colour channels stand for, in BGR order as images hold them.
inline constexpr std::array<double, 3> kChannelWavelengthUm = {0.46, 0.53, 0.62};

// A thin lens in front of the pixel grid. The cameras' focal length in pixels comes from the
// calibration; `focal_mm` and `pixel_mm` only set the aperture's size and the blur's scale.
struct LensModel {
  double focal_mm = 12;        // 12 mm on 4.5 µm pixels: the simulated rig's 2667 px
  double pixel_mm = 0.0045;    // the sensor's pixel pitch
  double f_number = 5.6;       // aperture: diameter focal_mm / f_number
  double focus_mm = 520;       // object distance in focus (the dome's radius)
  double vignetting = 1;       // strength of the cos⁴ fall-off: 0 none, 1 natural
  double lateral_ca_px = 0.6;  // red magnified and blue shrunk by this much at the corner
  bool diffraction = true;     // the Airy disk (its Gaussian σ 0.42 λ N) by wavelength
};

// The circle of confusion's diameter on the sensor (px) for a point at `depth_mm` (along the
// optical axis) with the lens focused at focus_mm: A f |d − s| / (d (s − f)), A = f / N.
double circleOfConfusionPx(const LensModel& lens, double depth_mm);
// The Gaussian σ (px) of the Airy disk at `wavelength_um`: 0.42 λ N.
double diffractionSigmaPx(const LensModel& lens, double wavelength_um);
// The blur σ (px) of channel `c` (BGR) at `depth_mm`: a uniform disk of the circle of confusion
// (σ = diameter / 4, the disk's second moment) and diffraction, added in quadrature.
double lensSigmaPx(const LensModel& lens, double depth_mm, int c);

// Light that enters the skin and leaves it elsewhere: a share `diffuse` re-emerges spread by a
// Gaussian of σ scatter_mm (per channel, BGR), the rest near its entry point (σ surface_mm).
struct SkinScatter {
  std::array<double, 3> scatter_mm = {0.35, 0.55, 1.0};  // blue, green, red
  double surface_mm = 0.1;
  double diffuse = 0.5;
};

// The modulation transfer of the scattering kernel at `cycles_per_mm`, channel c: what a
// sinusoid of that frequency keeps of its contrast.
double scatterMtf(const SkinScatter& s, int c, double cycles_per_mm);

// The sensor: light to electrons (radiance 1 at exposure 1 fills the well), gain to DN.
struct SensorModel {
  double full_well_e = 10500;
  double gain = 1;  // DN per e⁻ is gain · 255 / full_well_e
  double read_noise_e = 8;
  double prnu = 0.01;          // photo-response non-uniformity: σ of a pixel's gain / mean
  double dsnu_e = 4;           // dark-signal non-uniformity: σ of a pixel's offset (e⁻)
  double dark_e = 20;          // mean dark signal (e⁻)
  double hot_fraction = 2e-5;  // pixels that read near full scale whatever the light
  double crosstalk = 0.02;     // share of a pixel's charge that reaches each 4-neighbour
  uint64_t pattern_seed = 1;   // the fixed pattern (PRNU, DSNU, hot pixels): one per camera
};

// Blurs `radiance` (CV_32FC3, BGR) for the lens: each pixel and channel gets lensSigmaPx at
// its depth (CV_32F, mm along the optical axis; NaN where no surface: there the nearest
// surface's blur within a few pixels, so a defocused edge spreads onto the background).
// Vignetting and lateral chromatic aberration are applied first, about camera's principal point.
cv::Mat applyLens(const cv::Mat& radiance, const cv::Mat& depth, const PinholeModel& camera,
                  const LensModel& lens);

// Blurs projector light that fell on skin (CV_32FC3, BGR) by the scattering kernel, at
// `px_per_mm` image pixels per millimetre of skin.
cv::Mat applySkinScatter(const cv::Mat& light, const SkinScatter& s, double px_per_mm);

// The model's sensor: CV_8U mosaicked RGGB when `bayer`, else CV_8UC3 (BGR). The fixed pattern
// is a function of s.pattern_seed and the pixel: the same in every frame. Without `noise`, none
// of shot, read or fixed-pattern noise, nor hot pixels: the mean dark signal, gain, crosstalk
// and quantisation only.
cv::Mat exposeElectrons(const cv::Mat& radiance, double exposure, const SensorModel& s, bool bayer,
                        uint64_t noise_seed, bool noise = true);

}  // namespace handscan::sim
