// The camera: the one place where the ray through each pixel is defined. The browser viewer must
// reproduce this exactly (docs/rendering.md gives the same formulas).
//
// Space: level-0 voxel space scaled per axis by `scale` ("display space"): a point p of voxel
// space is displayed at (p.x*sx, p.y*sy, p.z*sz). Voxel (i,j,k) fills [i,i+1) x [j,j+1) x [k,k+1).
// eye, center and up are given in display space.
//
// Pixel (i, j), i = 0..width-1 left to right, j = 0..height-1 top to bottom; its centre has
//   u = (2 (i + 0.5) / width - 1) * aspect,   v = 1 - 2 (j + 0.5) / height,   aspect = width / height
// forward = normalize(center - eye), right = normalize(forward x up), true_up = right x forward.
// Perspective (vertical field of view fov): origin = eye,
//   direction = normalize(forward + tan(fov/2) (u right + v true_up)).
// Orthographic (visible height h): origin = eye + (h/2) (u right + v true_up), direction = forward.
//
// Defaults frame the box (the cube, or the crop box): center = the box centre; the eye looks from
// direction (1, -2, 1.5) (normalised) at the distance where the box's bounding sphere just fits the
// smaller of the two fields of view; up = (0, 0, 1); for ortho the visible height defaults to the
// sphere's diameter.
#pragma once

#include <optional>

#include "skybrick/store/box.h"
#include "skybrick/core/status.h"

namespace skybrick {

struct Vec3 {
  double x = 0, y = 0, z = 0;
  Vec3 operator+(const Vec3& o) const { return {x + o.x, y + o.y, z + o.z}; }
  Vec3 operator-(const Vec3& o) const { return {x - o.x, y - o.y, z - o.z}; }
  Vec3 operator*(double s) const { return {x * s, y * s, z * s}; }
  double operator[](int a) const { return a == 0 ? x : (a == 1 ? y : z); }
};
double Dot(const Vec3& a, const Vec3& b);
Vec3 Cross(const Vec3& a, const Vec3& b);
double Length(const Vec3& a);
Vec3 Normalize(const Vec3& a);
// "x,y,z" with three finite numbers. Errors quote `what` and the text.
Result<Vec3> ParseVec3(const std::string& text, const std::string& what);

struct CameraParams {
  int width = 1385, height = 500;
  std::optional<Vec3> eye, center, up;
  double fov_deg = 30;           // perspective: vertical field of view
  std::optional<double> ortho;   // orthographic: visible height in display units
  Vec3 scale{1, 1, 1};
};

class Camera {
 public:
  // Resolves the defaults against `frame0` (level-0 voxels). Errors: InvalidArgument for a
  // degenerate view (eye == center, up parallel to the view, fov outside (0, 180), bad sizes).
  static Result<Camera> Make(const CameraParams& p, const Box3& frame0);

  // The ray through the centre of pixel (i, j), in display space; direction has unit length.
  void Ray(int i, int j, Vec3* origin, Vec3* direction) const;
  // The size of one pixel's footprint at `distance` from the eye, in display units.
  double PixelSize(double distance) const;
  // The pixels [*i0, *i1) x [*j0, *j1) outside which no ray meets the box [lo, hi] (display
  // space): the box's corners projected, their bounding rectangle and a pixel more each side for
  // rounding (a box is convex: its image is the hull of its corners' images). The whole image
  // when a corner is not in front of the eye (perspective) or a value is not finite.
  void PixelBounds(const Vec3& lo, const Vec3& hi, int* i0, int* i1, int* j0, int* j1) const;
  // The same for a box of level-0 voxels (display space: times scale()).
  void PixelBounds(const Box3& box0, int* i0, int* i1, int* j0, int* j1) const;

  int width() const { return width_; }
  int height() const { return height_; }
  const Vec3& eye() const { return eye_; }
  const Vec3& center() const { return center_; }
  const Vec3& up() const { return true_up_; }
  bool orthographic() const { return ortho_ > 0; }
  const Vec3& scale() const { return scale_; }

 private:
  int width_ = 1, height_ = 1;
  Vec3 eye_, center_, forward_, right_, true_up_, scale_{1, 1, 1};
  double tan_half_ = 0, ortho_ = 0, aspect_ = 1;
};

}  // namespace skybrick
