#include "skybrick/render/camera.h"

#include <algorithm>
#include <cmath>

#include "skybrick/core/units.h"

namespace skybrick {

double Dot(const Vec3& a, const Vec3& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
Vec3 Cross(const Vec3& a, const Vec3& b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
double Length(const Vec3& a) { return std::sqrt(Dot(a, a)); }
Vec3 Normalize(const Vec3& a) {
  const double l = Length(a);
  return l > 0 ? a * (1.0 / l) : a;
}

Result<Vec3> ParseVec3(const std::string& text, const std::string& what) {
  Vec3 v;
  double* out[3] = {&v.x, &v.y, &v.z};
  size_t pos = 0;
  for (int a = 0; a < 3; ++a) {
    const size_t comma = text.find(',', pos);
    if ((a < 2) != (comma != std::string::npos))
      return InvalidArgument(what + " '" + text + "' is not x,y,z");
    SKYBRICK_ASSIGN_OR_RETURN(*out[a], ParseDouble(text.substr(pos, comma - pos), what));
    pos = comma + 1;
  }
  return v;
}

Result<Camera> Camera::Make(const CameraParams& p, const Box3& frame0) {
  if (p.width < 1 || p.height < 1 || p.width > 8192 || p.height > 8192)
    return InvalidArgument("image size " + std::to_string(p.width) + "x" + std::to_string(p.height) +
                           " must be 1..8192 on each side");
  // Beyond these the doubles of the ray set-up lose the voxels (a 1e-12 scale or a 1e-14 degree
  // field rendered partly blank, hostile test, session 9).
  for (int a = 0; a < 3; ++a)
    if (!(p.scale[a] >= 1e-6 && p.scale[a] <= 1e6))
      return InvalidArgument("scale must be in [1e-6, 1e6] on every axis");
  Camera c;
  c.width_ = p.width;
  c.height_ = p.height;
  c.aspect_ = static_cast<double>(p.width) / p.height;
  c.scale_ = p.scale;
  const Index3 lo = frame0.inclusive_min(), hi = frame0.exclusive_max();
  const Vec3 blo{static_cast<double>(lo.x) * p.scale.x, static_cast<double>(lo.y) * p.scale.y,
                 static_cast<double>(lo.z) * p.scale.z};
  const Vec3 bhi{static_cast<double>(hi.x) * p.scale.x, static_cast<double>(hi.y) * p.scale.y,
                 static_cast<double>(hi.z) * p.scale.z};
  const Vec3 mid = (blo + bhi) * 0.5;
  const double radius = std::max(1e-9, 0.5 * Length(bhi - blo));
  if (p.ortho) {
    if (!(*p.ortho > 0) || !std::isfinite(*p.ortho)) return InvalidArgument("ortho must be a positive height");
    c.ortho_ = *p.ortho;
  } else {
    if (!(p.fov_deg >= 1e-6 && p.fov_deg < 180)) return InvalidArgument("fov must be in [1e-6, 180) degrees");
    c.tan_half_ = std::tan(p.fov_deg * M_PI / 360.0);
  }
  c.center_ = p.center.value_or(mid);
  Vec3 up = p.up.value_or(Vec3{0, 0, 1});
  if (!(Length(up) > 0 && std::isfinite(Length(up))))
    return InvalidArgument("up must be a non-zero vector of finite length");
  if (p.eye) {
    c.eye_ = *p.eye;
  } else {
    const Vec3 dir = Normalize(Vec3{1, -2, 1.5});
    double dist;
    if (p.ortho) {
      dist = 3 * radius;
    } else {
      const double half_min = std::atan(c.tan_half_ * std::min(1.0, c.aspect_));
      dist = radius / std::sin(half_min);
    }
    c.eye_ = c.center_ + dir * dist;
  }
  const Vec3 f = c.center_ - c.eye_;
  if (!std::isfinite(Length(f)))
    return InvalidArgument("the eye is too far from the center to compute (a field of view too narrow, or a scale or "
                           "eye too large)");
  if (!(Length(f) > 0)) return InvalidArgument("eye and center are the same point");
  c.forward_ = Normalize(f);
  const Vec3 r = Cross(c.forward_, up);
  if (!(Length(r) > 1e-12 * Length(up))) return InvalidArgument("up is parallel to the view direction");
  c.right_ = Normalize(r);
  c.true_up_ = Cross(c.right_, c.forward_);
  return c;
}

void Camera::Ray(int i, int j, Vec3* origin, Vec3* direction) const {
  const double u = (2.0 * (i + 0.5) / width_ - 1.0) * aspect_;
  const double v = 1.0 - 2.0 * (j + 0.5) / height_;
  if (ortho_ > 0) {
    *origin = eye_ + (right_ * u + true_up_ * v) * (0.5 * ortho_);
    *direction = forward_;
  } else {
    *origin = eye_;
    *direction = Normalize(forward_ + (right_ * u + true_up_ * v) * tan_half_);
  }
}

void Camera::PixelBounds(const Vec3& lo, const Vec3& hi, int* i0, int* i1, int* j0, int* j1) const {
  *i0 = 0, *i1 = width_, *j0 = 0, *j1 = height_;
  // Ray's inverse. A ray leaves along forward + tan (u right + v up) (perspective) or from
  // eye + ortho/2 (u right + v up) along forward: a point's (u, v) come from its coordinates in
  // the basis (forward, right, up), solved exactly (Cramer), since with an `up` close to the view
  // direction right_ is not quite orthogonal to forward_ and the dot products would be off by
  // more than the margin.
  const Vec3 rxu = Cross(right_, true_up_), uxf = Cross(true_up_, forward_), fxr = Cross(forward_, right_);
  const double det = Dot(forward_, rxu);
  if (!(std::fabs(det) > 1e-3)) return;  // a degenerate basis: every pixel
  double pi_lo = INFINITY, pi_hi = -INFINITY, pj_lo = INFINITY, pj_hi = -INFINITY;
  for (int m = 0; m < 8; ++m) {
    const Vec3 x{(m & 1) ? hi.x : lo.x, (m & 2) ? hi.y : lo.y, (m & 4) ? hi.z : lo.z};
    const Vec3 f = x - eye_;
    const double a = Dot(f, rxu) / det, b = Dot(f, uxf) / det, c = Dot(f, fxr) / det;  // f = a F + b R + c U
    double u, v;
    if (ortho_ > 0) {
      u = b / (0.5 * ortho_);
      v = c / (0.5 * ortho_);
    } else {
      if (!(a > 0)) return;  // behind the eye, or on its plane
      u = b / (a * tan_half_);
      v = c / (a * tan_half_);
    }
    // Ray's inverse: pixel i's centre has u = (2 (i + 0.5) / width - 1) aspect.
    const double pi = (u / aspect_ + 1) * 0.5 * width_ - 0.5, pj = (1 - v) * 0.5 * height_ - 0.5;
    if (!std::isfinite(pi) || !std::isfinite(pj)) return;
    pi_lo = std::min(pi_lo, pi), pi_hi = std::max(pi_hi, pi);
    pj_lo = std::min(pj_lo, pj), pj_hi = std::max(pj_hi, pj);
  }
  const auto clamp = [](double p, int n) { return static_cast<int>(std::min<double>(n, std::max(0.0, p))); };
  *i0 = clamp(std::floor(pi_lo) - 1, width_), *i1 = clamp(std::ceil(pi_hi) + 2, width_);
  *j0 = clamp(std::floor(pj_lo) - 1, height_), *j1 = clamp(std::ceil(pj_hi) + 2, height_);
}

void Camera::PixelBounds(const Box3& box0, int* i0, int* i1, int* j0, int* j1) const {
  const Index3 lo = box0.inclusive_min(), hi = box0.exclusive_max();
  PixelBounds(Vec3{static_cast<double>(lo.x) * scale_.x, static_cast<double>(lo.y) * scale_.y,
                   static_cast<double>(lo.z) * scale_.z},
              Vec3{static_cast<double>(hi.x) * scale_.x, static_cast<double>(hi.y) * scale_.y,
                   static_cast<double>(hi.z) * scale_.z},
              i0, i1, j0, j1);
}

double Camera::PixelSize(double distance) const {
  if (ortho_ > 0) return ortho_ / height_;
  return 2.0 * distance * tan_half_ / height_;
}

}  // namespace skybrick
