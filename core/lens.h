// OpenCV's 5-parameter lens distortion (k1 k2 p1 p2 k3) of normalised coordinates (x/z, y/z),
// written once for every number type that uses it: double (PinholeModel), float (the decoder,
// the cross-check, the carving) and Ceres' Jet (the calibration solvers' residuals).
//
// The expressions are evaluated in one fixed order (the radial term in Horner form), so a
// given type gives the same bits wherever it is used.
#pragma once

namespace handscan {

template <typename T>
struct LensDistortion {
  T k1{}, k2{}, p1{}, p2{}, k3{};

  // From five coefficients in OpenCV's order (a Vector5d, an array, a pointer), each converted
  // to T.
  template <typename Coefficients>
  static LensDistortion from(const Coefficients& d) {
    return {static_cast<T>(d[0]), static_cast<T>(d[1]), static_cast<T>(d[2]), static_cast<T>(d[3]),
            static_cast<T>(d[4])};
  }

  // 1 + k1 r² + k2 r⁴ + k3 r⁶.
  T radial(const T& r2) const { return T(1) + r2 * (k1 + r2 * (k2 + r2 * k3)); }

  // The tangential displacement at (x, y), r2 = x² + y².
  void tangential(const T& x, const T& y, const T& r2, T* dx, T* dy) const {
    *dx = T(2) * p1 * x * y + p2 * (r2 + T(2) * x * x);
    *dy = p1 * (r2 + T(2) * y * y) + T(2) * p2 * x * y;
  }

  // The distorted coordinates of (x, y). The tangential terms are written out rather than
  // added as tangential()'s sum: x·radial + a + b and x·radial + (a + b) round differently,
  // and this order is the one the clips and calibrations were made with.
  void apply(const T& x, const T& y, T* xd, T* yd) const {
    const T r2 = x * x + y * y;
    const T rad = radial(r2);
    *xd = x * rad + T(2) * p1 * x * y + p2 * (r2 + T(2) * x * x);
    *yd = y * rad + p1 * (r2 + T(2) * y * y) + T(2) * p2 * x * y;
  }
};

}  // namespace handscan
