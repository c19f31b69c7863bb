// The endpoint table: every request a cube answers (roi, render and each product) declared once,
// with its parameters (name, type, help), its summary, output and example. The HTTP routes
// (httpd/src/routes.cpp), the CLI's commands and their --help (cmd/endpoint_cmd.cpp), the OpenAPI
// document (httpd/src/openapi.cpp) and the metrics labels are all made from Endpoints(), so they
// cannot drift. A product is added in products/ (one file, one registry line) and appears here by
// itself; a new kind of endpoint is a file in api/src and one line in api/src/registry.cpp.
#pragma once

#include <cmath>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "skybrick/wcs/world.h"
#include "skybrick/products/product.h"
#include "skybrick/core/cancel.h"
#include "skybrick/store/store.h"

namespace skybrick {

// State an endpoint keeps across requests for one server (the render's per-cube cost models).
// Opaque to the transport: made by MakeEndpointState, passed back in every EndpointCube.
class EndpointState {
 public:
  virtual ~EndpointState() = default;
};
std::unique_ptr<EndpointState> MakeEndpointState();

// The cube a request is for.
struct EndpointCube {
  const Store& store;
  const WorldCoordinates& world;  // the cube's own WCS, built once per cube
  std::string id;                 // the cube's id (file names of answers)
  std::string request_path;       // the path the client asked for ("" on the command line)
  EndpointState* state = nullptr;  // the server's (null on the command line: a fresh process)
};

// The caps a server puts on work; the command line has none.
struct EndpointLimits {
  int64_t max_budget = int64_t{1} << 62;  // roi: the largest payload a budget may ask for
  double max_render_work = INFINITY;      // render: width x height / step
};

// An answer as the endpoints give it: the product's bytes and headers, with what the transport
// counts and what the command line prints.
struct EndpointAnswer {
  Answer answer;
  std::string summary;  // one line for the command line's stderr ("" for none)
  bool counts_bricks = false;  // the server's brick counters take bricks_read / bricks_decoded
  int64_t bricks_read = 0, bricks_decoded = 0;
};

// A request checked against its cube, nothing read yet.
struct EndpointPlan {
  // Headers known before anything is read: sent with a 304 too.
  std::vector<std::pair<std::string, std::string>> headers;
  // Conditional requests: the ETag is "<cube fingerprint>-<etag_tag><hex CRC of etag_key>".
  // Not cacheable (a budget render: its choice follows the machine's load): Cache-Control: no-store.
  bool cacheable = true;
  std::string etag_tag, etag_key;
  // If-None-Match is answered only after run() succeeded (its checks are not all in the plan).
  bool run_before_conditional = false;
  // Memory held in the server's in-flight budget from before run() until the answer's last byte is
  // written (0: none), and the words for refusing it: "this <what> needs N bytes..." and, when the
  // budget stays full, `busy`.
  int64_t peak_bytes = 0;
  std::string what = "answer";
  std::string busy = "the server is busy with other large answers; retry shortly";
  bool needs_render_slot = false;  // waits for one of the server's render slots
  // Reads and encodes. `cancel` may be null. Errors: the store's (DataLoss names the file), the
  // encoder's, ResourceExhausted when cancelled.
  std::function<Result<EndpointAnswer>(const CancelToken* cancel)> run;
};

struct Endpoint {
  std::string name;         // route /api/v1/cubes/{id}/<name>, command `skybrick <name>`
  std::string summary;      // one line (the command list, OpenAPI's summary)
  std::string description;  // the command's --help text before "Output:" ("" = made from summary)
  std::string output;       // what comes back
  std::string example;      // the command line's example, after `skybrick <name> cube.skyb`
  std::vector<ParamSpec> params;       // query parameters (and --options)
  std::vector<ParamSpec> path_params;  // path segments after the name, in order (and --options)
  bool post = false;                   // POST with a JSON object of the same parameters too
  bool output_required = false;        // the command line needs -o (else it writes to stdout)
  std::string output_help = "Output file, or - for stdout (default)";
  std::vector<std::pair<std::string, std::string>> response_headers;  // documented in OpenAPI
  std::vector<std::string> content_types;                            // documented in OpenAPI
  // The command line only: parameters it takes from the output's name (render: the format from
  // the extension). Null: none. Errors: InvalidArgument naming the output.
  std::function<Status(const std::string& output, ParamMap* p)> command_line_defaults;
  // Checks the parameters against the cube and the limits. Errors: InvalidArgument quoting the bad
  // value (400); OutOfRange for work over a limit (413).
  std::function<Result<EndpointPlan>(const EndpointCube& cube, const ParamMap& p, const EndpointLimits& limits)> plan;

  // The query (and --option) names, then the path parameters' names.
  std::vector<std::string> QueryNames() const { return ParamNames(params); }
  // "/api/v1/cubes/{id}/<name>" with "/{p}" for each path parameter.
  std::string RouteTemplate() const;
  // The metrics label: "/api/v1/cubes/{id}/<name>".
  std::string MetricsLabel() const { return "/api/v1/cubes/{id}/" + name; }
};

// Every endpoint, in the order of api/src/registry.cpp (roi, render, then the products). Never
// fails; the same objects for the life of the process.
const std::vector<Endpoint>& Endpoints();
// The endpoint named `name`, or null.
const Endpoint* FindEndpoint(const std::string& name);

// The endpoints of each kind (api/src/*.cpp), for the registry.
Endpoint RoiEndpoint();
Endpoint RenderEndpoint();
Endpoint ProductEndpoint(const ProductSpec& product);

}  // namespace skybrick
