// Writes a synthetic spectral-line cube for benchmarks and large tests, streamed plane by plane:
// Gaussian noise, a few rotating discs whose line shifts with position (a velocity field), and a
// blank (NaN) margin like a primary-beam cut. Deterministic for a given seed.
//   gen_cube NX NY NZ OUT.raw|OUT.fits [--seed N] [--blank-margin FRACTION]
#include <fitsio.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

int main(int argc, char** argv) {
  if (argc < 5) {
    std::fprintf(stderr, "usage: gen_cube NX NY NZ OUT.raw|OUT.fits [--seed N] [--blank-margin F]\n");
    return 2;
  }
  const long nx = std::atol(argv[1]), ny = std::atol(argv[2]), nz = std::atol(argv[3]);
  const std::string out = argv[4];
  unsigned seed = 1;
  double margin = 0.05;
  for (int i = 5; i + 1 < argc; i += 2) {
    std::string k = argv[i];
    if (k == "--seed") seed = static_cast<unsigned>(std::atol(argv[i + 1]));
    else if (k == "--blank-margin") margin = std::atof(argv[i + 1]);
  }
  if (nx < 1 || ny < 1 || nz < 1) {
    std::fprintf(stderr, "gen_cube: bad dims\n");
    return 2;
  }
  const bool fits = out.size() > 5 && out.substr(out.size() - 5) == ".fits";
  std::FILE* raw = nullptr;
  fitsfile* f = nullptr;
  int status = 0;
  if (fits) {
    long naxes[3] = {nx, ny, nz};
    std::string name = "!" + out;
    fits_create_file(&f, name.c_str(), &status);
    fits_create_img(f, FLOAT_IMG, 3, naxes, &status);
    const char* keys[][2] = {{"CTYPE1", "RA---SIN"}, {"CTYPE2", "DEC--SIN"}, {"CTYPE3", "FREQ"},
                             {"CUNIT3", "Hz"},       {"BUNIT", "Jy/beam"},   {"SPECSYS", "BARYCENT"}};
    for (auto& kv : keys) fits_write_key(f, TSTRING, kv[0], const_cast<char*>(kv[1]), nullptr, &status);
    double v;
    v = nx / 2.0; fits_write_key(f, TDOUBLE, "CRPIX1", &v, nullptr, &status);
    v = ny / 2.0; fits_write_key(f, TDOUBLE, "CRPIX2", &v, nullptr, &status);
    v = 1; fits_write_key(f, TDOUBLE, "CRPIX3", &v, nullptr, &status);
    v = 150.0; fits_write_key(f, TDOUBLE, "CRVAL1", &v, nullptr, &status);
    v = -30.0; fits_write_key(f, TDOUBLE, "CRVAL2", &v, nullptr, &status);
    v = 1.4e9; fits_write_key(f, TDOUBLE, "CRVAL3", &v, nullptr, &status);
    v = -1.0 / 3600; fits_write_key(f, TDOUBLE, "CDELT1", &v, nullptr, &status);
    v = 1.0 / 3600; fits_write_key(f, TDOUBLE, "CDELT2", &v, nullptr, &status);
    v = 26e3; fits_write_key(f, TDOUBLE, "CDELT3", &v, nullptr, &status);
    v = 1.420405752e9; fits_write_key(f, TDOUBLE, "RESTFRQ", &v, nullptr, &status);
    if (status) {
      std::fprintf(stderr, "gen_cube: cannot create %s\n", out.c_str());
      return 1;
    }
  } else {
    raw = std::fopen(out.c_str(), "wb");
    if (!raw) {
      std::perror(out.c_str());
      return 1;
    }
  }
  struct Disc {
    double x, y, r, peak, v0, slope;
  };
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<Disc> discs;
  for (int i = 0; i < 6; ++i)
    discs.push_back({u(rng) * nx, u(rng) * ny, (0.03 + 0.08 * u(rng)) * std::min(nx, ny),
                     2 + 8 * u(rng), (0.2 + 0.6 * u(rng)) * nz, (u(rng) - 0.5) * 0.6});
  std::normal_distribution<float> noise(0.f, 0.1f);
  std::vector<float> plane(static_cast<size_t>(nx * ny));
  const double cx = nx / 2.0, cy = ny / 2.0, rmax = (0.5 - margin) * std::hypot(nx, ny);
  const double width = std::max(1.0, nz / 40.0);
  for (long z = 0; z < nz; ++z) {
    for (long y = 0; y < ny; ++y)
      for (long x = 0; x < nx; ++x) {
        float v = noise(rng);
        if (margin > 0 && std::hypot(x - cx, y - cy) > rmax) v = NAN;
        plane[static_cast<size_t>(y * nx + x)] = v;
      }
    for (const Disc& d : discs) {
      const long x0 = std::max(0L, long(d.x - d.r)), x1 = std::min(nx, long(d.x + d.r) + 1);
      const long y0 = std::max(0L, long(d.y - d.r)), y1 = std::min(ny, long(d.y + d.r) + 1);
      for (long y = y0; y < y1; ++y)
        for (long x = x0; x < x1; ++x) {
          const double dx = (x - d.x) / d.r, dy = (y - d.y) / d.r, rr = dx * dx + dy * dy;
          if (rr > 1) continue;
          const double vc = d.v0 + d.slope * nz * dx;  // line centre shifts across the disc
          const double line = std::exp(-0.5 * std::pow((z - vc) / width, 2));
          float& p = plane[static_cast<size_t>(y * nx + x)];
          if (!std::isnan(p)) p += static_cast<float>(d.peak * (1 - rr) * line);
        }
    }
    if (fits) {
      long fpixel[3] = {1, 1, z + 1};
      fits_write_pix(f, TFLOAT, fpixel, nx * ny, plane.data(), &status);
      if (status) {
        std::fprintf(stderr, "gen_cube: write failed at plane %ld\n", z);
        return 1;
      }
    } else if (std::fwrite(plane.data(), 4, plane.size(), raw) != plane.size()) {
      std::perror(out.c_str());
      return 1;
    }
  }
  if (fits) fits_close_file(f, &status);
  else std::fclose(raw);
  return status ? 1 : 0;
}
