#pragma once
// Reading one job of a given kind for the kind-specific views (/v1/optimisations/{id}, ...).
#include <string>

#include "database.hpp"
#include "job_repository.hpp"

namespace optrack::server::jobs {

/// The job `id` if it exists and is of `kind`; otherwise throws api::ApiError 404 with
/// `not_found_code` (e.g. "optimisation_not_found").
storage::JobRecord require_job_of_kind(storage::Database& db, const std::string& id,
                                       const std::string& kind, const std::string& not_found_code);

}  // namespace optrack::server::jobs
