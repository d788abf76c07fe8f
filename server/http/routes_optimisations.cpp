// /v1/optimisations: submit time-optimal optimisation jobs, read results.
#include "http_internal.hpp"

namespace optrack::server::http::internal {

void add_optimisation_routes(Router& /*router*/, Context /*ctx*/) {}

}  // namespace optrack::server::http::internal
