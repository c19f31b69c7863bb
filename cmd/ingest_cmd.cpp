#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <csignal>
#include <cstdio>

#include "commands.h"
#include "skybrick/ingest/ingest.h"
#include "skybrick/core/units.h"

namespace skybrick::cmd {

namespace {
struct IngestArgs {
  std::string input, output, dims, dtype = "f32", endian = "little", memory = "1GiB";
  std::string stokes;
  int hdu = -1, threads = 0, brick = 32, shard = 256;
  int64_t column = 0;
  std::string store_uuid;
  bool force = false, quiet = false;
};

Result<Index3> ParseDims(const std::string& s) {
  Index3 d;
  size_t pos = 0;
  for (int a = 0; a < 3; ++a) {
    size_t comma = s.find(',', pos);
    if ((a < 2) != (comma != std::string::npos))
      return InvalidArgument("--dims '" + s + "' is not NX,NY,NZ");
    SKYBRICK_ASSIGN_OR_RETURN(d[a], ParseInt(s.substr(pos, comma - pos), "--dims"));
    if (d[a] < 1) return InvalidArgument("--dims '" + s + "' must be positive");
    pos = comma + 1;
  }
  return d;
}
}  // namespace

Runner AddIngest(CLI::App& app) {
  auto a = std::make_shared<IngestArgs>();
  app.description(
      "Convert a raw, FITS, CASA or HDF5 cube into a skybrick store (a folder of OpenVDB files with\n"
      "an exact max/mean pyramid). INPUT is a CASA (or MIRIAD) image when it is a folder holding\n"
      "table.dat (or header and image), HDF5 in CARTA's IDIA schema when it ends in .h5 or .hdf5,\n"
      "FITS when it ends in .fits .fit .fts .fz or .gz, else raw.\n"
      "The input is streamed: peak memory stays under --memory-limit whatever the cube size.\n"
      "Example: skybrick ingest cube.fits cube.skyb\n"
      "         skybrick ingest cube.raw cube.skyb --dims 853,384,431 --dtype f32\n"
      "In parallel over MPI (each rank reads and writes its own z-slab; the same options on every\n"
      "rank, --memory-limit and --threads per rank; .gz, CASA and HDF5 input by rank 0 alone):\n"
      "         mpirun -np 4 skybrick ingest cube.fits cube.skyb   (see docs/scale-out.md)");
  app.add_option("INPUT", a->input, "Raw, FITS or IDIA HDF5 cube, or CASA/MIRIAD image folder")->required();
  app.add_option("OUTPUT", a->output, "Store folder to create (by convention NAME.skyb)")->required();
  app.add_option("--dims", a->dims, "Raw only: NX,NY,NZ (x fastest in the file)");
  app.add_option("--dtype", a->dtype, "Raw only: f32 f64 i16 i32 u8 u16")->capture_default_str();
  app.add_option("--endian", a->endian, "Raw only: little or big")->capture_default_str();
  app.add_option("--hdu", a->hdu, "FITS: HDU to read, 0 = primary (default: first with NAXIS>=3)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--stokes", a->stokes,
                 "FITS, CASA, HDF5: the plane of a Stokes axis longer than 1: an index from 0, a name\n"
                 "(I Q U V RR LL ... XX YY ...), or all: one store per plane, OUTPUT with -NAME\n"
                 "before .skyb (cube.skyb -> cube-I.skyb, cube-Q.skyb, ...)");
  app.add_option("--memory-limit", a->memory, "Peak memory to plan for, e.g. 512MiB, 4GiB")
      ->capture_default_str();
  app.add_option("--threads", a->threads, "Worker threads (default: all cores)")
      ->check(CLI::Range(1, 1024));
  app.add_option("--brick", a->brick, "Brick edge in voxels (a power of two, 8..256)")->capture_default_str();
  app.add_option("--shard", a->shard, "Shard edge in x and y in voxels (multiple of --brick)")
      ->capture_default_str();
  app.add_flag("--force", a->force, "Replace an existing store (only once the new one is complete)");
  app.add_flag("-q,--quiet", a->quiet, "No progress on stderr");
  app.add_option("--store-uuid", a->store_uuid,
                 "Store id to record (default: a random one); the same input, options and id give "
                 "byte-identical shard files");
  // Expert/testing: the stage-0 column edge (a multiple of --shard), as if the planes were too wide
  // for the memory limit. Hidden from --help.
  app.add_option("--column", a->column, "")->group("")->check(CLI::PositiveNumber);
  return [a]() -> int {
    IngestOptions o;
    o.input = a->input;
    o.output = a->output;
    if (!a->dims.empty()) {
      auto d = ParseDims(a->dims);
      if (!d.ok()) return Fail("ingest", d.status().message());
      o.dims = *d;
    }
    auto t = ParseRawType(a->dtype);
    if (!t.ok()) return Fail("ingest", t.status().message());
    o.dtype = *t;
    if (a->endian != "little" && a->endian != "big")
      return Fail("ingest", "--endian '" + a->endian + "' is not little or big");
    o.big_endian = a->endian == "big";
    auto mem = ParseSize(a->memory);
    if (!mem.ok()) return Fail("ingest", "--memory-limit: " + mem.status().message());
    o.memory_limit = *mem;
    o.hdu = a->hdu;
    bool all_stokes = false;
    if (!a->stokes.empty()) {
      const std::string& v = a->stokes;
      if (v == "all") {
        all_stokes = true;
      } else if (std::all_of(v.begin(), v.end(), [](unsigned char c) { return std::isdigit(c); })) {
        if (v.size() > 6) return Fail("ingest", "--stokes " + v + " is not a plane index");
        o.stokes = std::stoi(v);
      } else if (std::all_of(v.begin(), v.end(), [](unsigned char c) { return std::isalpha(c); }) && v.size() <= 4) {
        o.stokes_name = v;
      } else {
        return Fail("ingest", "--stokes '" + v + "' is not an index, a Stokes name (I Q U V ...) or all");
      }
    }
    o.threads = a->threads;
    o.force = a->force;
    o.brick = a->brick;
    o.shard_xy = a->shard;
    o.force_column = a->column;
    if (!a->store_uuid.empty()) {
      bool valid = a->store_uuid.size() <= 64;
      for (char c : a->store_uuid) valid = valid && (std::isalnum(static_cast<unsigned char>(c)) || c == '-');
      if (!valid) {
        Fail("ingest", "--store-uuid '" + a->store_uuid + "' must be up to 64 letters, digits and '-'");
        return 2;
      }
    }
    o.store_uuid = a->store_uuid;
    o.progress = !a->quiet;
    o.command_line = "skybrick ingest " + a->input + " " + a->output;
    if (!a->stokes.empty()) o.command_line += " --stokes " + a->stokes;
    std::vector<IngestReport> reports;
    Status failed;
    if (all_stokes) {
      auto r = IngestEachStokes(o);
      if (!r.ok()) failed = r.status();
      else reports = std::move(*r);
    } else {
      auto r = Ingest(o);
      if (!r.ok()) failed = r.status();
      else reports.push_back(std::move(*r));
    }
    if (!failed.ok()) {
      // Each rank says what it knows before MPI_Finalize (collective), so that no rank has exited,
      // and made mpirun end the others, before they have said theirs.
      const int rc = IngestRanks() > 1
                         ? Fail("ingest", "rank " + std::to_string(IngestRank()) + ": " + failed.message())
                         : Fail("ingest", failed.message());
      std::fflush(stderr);
      FinalizeIngestRanks();
      return rc;
    }
    FinalizeIngestRanks();
    if (IngestRank() != 0) return 0;  // rank 0 reports
    for (const IngestReport& r : reports) {
      if (all_stokes && !a->quiet) std::fprintf(stderr, "skybrick ingest: wrote %s\n", r.output.c_str());
      if (r.clamped > 0)
        std::fprintf(stderr, "skybrick ingest: warning: %lld values beyond float range were clamped in %s\n",
                     static_cast<long long>(r.clamped), r.output.c_str());
    }
    return 0;
  };
}

}  // namespace skybrick::cmd
