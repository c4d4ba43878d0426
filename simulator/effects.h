// The physical models behind the renderer's harder effects (docs/sim.md, "Effects"): a thin lens
// (defocus from depth, diffraction, vignetting, lateral chromatic aberration, a thin-prism
// distortion the calibration does not model), light scattered under the skin by wavelength, a
// sensor counted in electrons (full well, gain, shot, read and fixed-pattern noise, hot pixels,
// Bayer crosstalk, 8-bit quantisation after gain), the projector as built (a panel of 8-bit
// pixels, gamma, black level, its own lens's blur by depth), the room's light, and the hand's
// motion during the exposure with the cameras' trigger jitter.
//
// Each model is off unless the options carry it (PhysicalModels, below: part of RenderOptions and
// ClipOptions); the `ideal` preset carries none and renders as the simulator always has, the
// `realistic` preset all of them with the values below (their sources in docs/sim.md).
#pragma once

#include <array>
#include <cstdint>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/calibration.h"
#include "processing/oneshot/pattern/stripe_pattern.h"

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
  // A thin-prism distortion (a tilted or decentred element), beyond the five coefficients the
  // calibration fits: a point at normalised radius r appears moved by thin_prism · r² (in
  // normalised coordinates, r of the distorted point) towards thin_prism_angle (radians from
  // the image's +x; each camera its own).
  double thin_prism = 5e-4;
  double thin_prism_angle = 0;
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

// Where pixel (x, y) of `camera` looks with the lens's thin prism: the pixel of the five-
// coefficient model whose ray it receives (x, y minus the prism's displacement there).
Eigen::Vector2d thinPrismSource(const LensModel& lens, const PinholeModel& camera, double x,
                                double y);

// The projector as built: the pattern shown on a panel of pixels (each column's 8-bit value,
// lit over `fill` of its pitch), its response (light = black + (1 − black) · value^gamma), and
// its lens: a thin lens focused at focus_mm (the circle of confusion as for the cameras, in
// panel pixels) and the optics' blur at focus, edge_sigma_px.
struct ProjectorModel {
  double focal_mm = 15.2;       // 2000 px on 7.6 µm mirrors: the simulated projector
  double pixel_mm = 0.0076;     // a 0.45" WXGA DLP's mirror pitch
  double f_number = 2.0;        // a projector's bright lens: a shallow depth of field
  double focus_mm = 560;        // its distance from the volume centre
  double edge_sigma_px = 0.35;  // the lens's blur at focus (panel px)
  double fill = 0.92;           // the share of a pixel's pitch that is lit (mirror gaps)
  double gamma = 2.2;
  double black = 0.004;  // light in black as a share of white: 250:1 in the rig's room
  bool operator==(const ProjectorModel&) const = default;
};

// A pattern as a projector model casts it: per panel column the light of each channel, and
// that light blurred by the projector's lens. Immutable; safe to share between threads.
class ProjectedPattern {
 public:
  ProjectedPattern(const StripePattern& pattern, const ProjectorModel& model);
  const ProjectorModel& model() const { return model_; }
  // The blur σ (panel px) at depth_mm along the projector's axis: the circle of confusion / 4
  // and edge_sigma_px in quadrature.
  double sigmaPx(double depth_mm) const;
  // Linear RGB of the light at panel column u (continuous) blurred by a Gaussian of σ (panel
  // px; at least edge_sigma_px): interpolated, in σ², between profiles precomputed at levels.
  std::array<float, 3> rgb(double u, double sigma) const;
  // The same computed directly (a sum over the panel's pixels): what rgb() approximates.
  std::array<float, 3> rgbExact(double u, double sigma) const;

 private:
  ProjectorModel model_;
  LensModel lens_;                            // the model's thin lens, for circleOfConfusionPx
  std::vector<std::array<float, 3>> column_;  // each panel column's light, before the lens
  std::vector<double> level_sigma_;
  std::vector<std::vector<std::array<float, 3>>> level_;  // per level, sampled every 1/8 px
};

// The room's light, from the ceiling (+z, the rig's up): a surface of unit normal n receives
// `level` · (1 + n_z) / 2 of full scale (a uniform sky above), in the colour `bgr`. No shadows.
struct RoomLight {
  double level = 0.03;                           // the rig's room lights dimmed for scanning
  std::array<double, 3> bgr = {0.9, 1.0, 0.95};  // fluorescent white, BGR
};

// The hand's motion during an exposure: each point moves along its path towards the next pose
// (the scene's displacements, SceneRenderer::setMotion), scaled so that the hand's RMS speed is
// speed_mm_s, for exposure_ms; the exposure is centred on the pose the truth records. Each
// camera's exposure starts late by its trigger jitter, drawn from N(0, jitter_us) per frame.
struct MotionBlur {
  double speed_mm_s = 100;  // a hand held still by a subject, moving slowly
  double exposure_ms = 4;
  double jitter_us = 10;
};

// The exposure's sample times, as fractions of the exposure about its middle, for a camera
// whose exposure starts `offset` (a fraction of the exposure) late: `count` midpoints of equal
// parts of [offset − 1/2, offset + 1/2].
std::vector<double> exposureSamples(double offset, int count);

// Blurs `light` (CV_32FC3) along each pixel's own image motion over the exposure (CV_32FC2, px;
// the material at x at the middle of the exposure is at x + s·motion at time s): each pixel is
// the mean of the light at x − s·motion over `samples` (bilinear).
cv::Mat applyMotionBlur(const cv::Mat& light, const cv::Mat& motion,
                        const std::vector<double>& samples);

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

// The models a render or a clip carries, each off when empty.
// The skin's deformation at a real hand's size. The geometry file's amplitudes (bulge 1.5–3.5
// mm, fold 0.6–1.2 mm at full flexion) deform the simulated skin by at most 1.7–2.3 mm over a
// clip, while the seed's Fig. 10 colours its scale to 4.3 mm and beyond at the knuckles,
// between thumb and index and at the wrist. `scale` multiplies every joint's bulge and fold
// (bulges 2.4–5.6 mm, the largest at the wrist, the thumb's base and the knuckles; folds
// 1.0–1.9 mm), and the summed displacement is clamped at ±limit_mm instead of ±5.
struct SkinDeformation {
  double scale = 1.6;
  double limit_mm = 8;
};

// The skin's surface, beyond the light scattered beneath it: the reflection off its sebum
// layer, melanin over the hand, fine hair and creases at the joints (simulator/skin_detail.h
// places the hair and the creases on the hand; docs/sim.md gives the sources).
struct SkinSurface {
  // Specular reflection of the projector's light off the skin's surface, not scattered and
  // not coloured by the albedo: Torrance–Sparrow facets with Beckmann's distribution of RMS
  // slope `roughness`, Schlick's Fresnel term for the layer's refractive index; `sebum` scales
  // it (the layer's coverage: half of it on the palm, which has no sebaceous glands).
  double sebum_index = 1.44;
  double roughness = 0.35;
  double sebum = 1;
  // The markers' film: a smoother plastic.
  double film_index = 1.5;
  double film_roughness = 0.15;
  // Melanin: albedo · exp(−d · absorption) per channel, its optical density d varying by
  // ±melanin (smooth noise of 15 mm), half of it on the palm; absorption ∝ λ^−3.5 (BGR).
  double melanin = 0.15;
  std::array<double, 3> melanin_absorption = {1.0, 0.61, 0.35};
  // Vellus hair on the back of the hand and the proximal phalanges, lying along the bone:
  // hair_per_cm2 roots, each hair_length_mm long (±40 %) and hair_width_mm wide, covering the
  // skin by hair_opacity with its own albedo (linear RGB, dark brown).
  double hair_per_cm2 = 15;
  double hair_length_mm = 4;
  double hair_width_mm = 0.05;
  double hair_opacity = 0.8;
  std::array<double, 3> hair_rgb = {0.09, 0.06, 0.045};
  // Creases: on the flexor side of every joint two lines 1.6 mm apart, each darkening the
  // albedo by crease_depth at its centre with a Gaussian profile of FWHM crease_width_mm; on
  // the extensor side wrinkles every wrinkle_spacing_mm within 4 mm of the joint, darkening by
  // wrinkle_depth.
  double crease_depth = 0.45;
  double crease_width_mm = 0.35;
  double wrinkle_spacing_mm = 1.3;
  double wrinkle_depth = 0.2;
  uint64_t seed = 1;  // where the hairs grow
};

// The specular term of SkinSurface as the renderer adds it, relative to the projector's
// irradiance at normal incidence (the diffuse term is albedo · cos i on the same scale):
// π F(v·h) D(h) G / (4 cos o), with unit normal n, unit directions to the light and to the
// viewer, Beckmann roughness m and refractive index `index`.
double specularTerm(const Eigen::Vector3d& n, const Eigen::Vector3d& to_light,
                    const Eigen::Vector3d& to_viewer, double m, double index);

struct PhysicalModels {
  std::optional<LensModel> lens;
  std::optional<SkinScatter> skin_scatter;
  std::optional<SensorModel> sensor;
  std::optional<ProjectorModel> projection;
  std::optional<RoomLight> room;
  std::optional<MotionBlur> motion_blur;
  std::optional<SkinDeformation> deformation;
  std::optional<SkinSurface> skin_surface;
  bool any() const {
    return lens || skin_scatter || sensor || projection || room || motion_blur || deformation ||
           skin_surface;
  }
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
