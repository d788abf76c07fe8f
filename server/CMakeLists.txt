# server/storage: the only code that talks to a database (SQLite; PostgreSQL through libpq).
# Migrations of both dialects are compiled in (the same numbers and names in both folders).
optrack_embed_files(${CMAKE_CURRENT_BINARY_DIR}/migrations_embedded.cpp
  optrack::server::storage::internal embedded_migrations
  ${PROJECT_SOURCE_DIR}/migrations/0001_init.sql
  ${PROJECT_SOURCE_DIR}/migrations/0002_result_profile.sql
  ${PROJECT_SOURCE_DIR}/migrations/0003_robot.sql)
optrack_embed_files(${CMAKE_CURRENT_BINARY_DIR}/migrations_postgres_embedded.cpp
  optrack::server::storage::internal embedded_postgres_migrations
  ${PROJECT_SOURCE_DIR}/migrations/postgresql/0001_init.sql
  ${PROJECT_SOURCE_DIR}/migrations/postgresql/0002_result_profile.sql
  ${PROJECT_SOURCE_DIR}/migrations/postgresql/0003_robot.sql)
add_library(optrack_storage
  storage/database.cpp
  storage/sqlite_backend.cpp
  storage/postgres_backend.cpp
  storage/migrations.cpp
  storage/job_repository.cpp
  storage/path_repository.cpp
  storage/idempotency_repository.cpp
  storage/robot_repository.cpp
  ${CMAKE_CURRENT_BINARY_DIR}/migrations_embedded.cpp
  ${CMAKE_CURRENT_BINARY_DIR}/migrations_postgres_embedded.cpp)
target_include_directories(optrack_storage PUBLIC storage)
target_link_libraries(optrack_storage PRIVATE SQLite::SQLite3 PkgConfig::LIBPQ Threads::Threads)
optrack_target_defaults(optrack_storage)

# server/log: the log lines on stderr (text or JSON); depends on nothing of ours, and nothing
# below server/jobs uses it.
add_library(optrack_log log/log.cpp)
target_include_directories(optrack_log PUBLIC log)
optrack_target_defaults(optrack_log)

# server/jobs: durable queue, workers, job runners.
add_library(optrack_jobs
  jobs/job_queue.cpp
  jobs/optimisation.cpp
  jobs/solver_process.cpp
  jobs/robot_service.cpp
  jobs/robot_node.cpp
  jobs/identification.cpp
  jobs/tracking.cpp
  jobs/egm_robot.cpp
  jobs/telemetry_hub.cpp
  jobs/job_lookup.cpp
  jobs/job_service.cpp
  jobs/path_service.cpp
  jobs/runners.cpp)
target_include_directories(optrack_jobs PUBLIC jobs)
target_link_libraries(optrack_jobs PUBLIC optrack_storage optrack_api Threads::Threads
  PRIVATE optrack_log optrack_egm)
optrack_target_defaults(optrack_jobs)

# server/http: the only code that includes httplib. The dashboard's files (web/) are compiled in.
optrack_embed_files(${CMAKE_CURRENT_BINARY_DIR}/dashboard_embedded.cpp
  optrack::server::http::internal embedded_dashboard_files
  ${PROJECT_SOURCE_DIR}/web/index.html
  ${PROJECT_SOURCE_DIR}/web/app.js
  ${PROJECT_SOURCE_DIR}/web/app.css)
add_library(optrack_http
  ${CMAKE_CURRENT_BINARY_DIR}/dashboard_embedded.cpp
  http/routes_dashboard.cpp
  http/http_server.cpp
  http/guarded_server.cpp
  http/metrics.cpp
  http/http_common.cpp
  http/job_json.cpp
  http/routes_jobs.cpp
  http/routes_paths.cpp
  http/routes_optimisations.cpp
  http/idempotency.cpp
  http/routes_robot.cpp
  http/routes_identifications.cpp
  http/routes_tracking.cpp
  http/routes_plots.cpp)
target_include_directories(optrack_http PUBLIC http)
target_link_libraries(optrack_http PUBLIC optrack_jobs optrack_api optrack_storage optrack_plot
  PRIVATE optrack_log PkgConfig::HTTPLIB PkgConfig::OPENSSL)
optrack_target_defaults(optrack_http)

# server/app: composition root.
add_library(optrack_app app/config.cpp app/app.cpp)
target_include_directories(optrack_app PUBLIC app)
target_link_libraries(optrack_app PUBLIC optrack_http optrack_jobs optrack_storage optrack_log)
optrack_target_defaults(optrack_app)

add_executable(optrackd app/main.cpp)
target_link_libraries(optrackd PRIVATE optrack_app)
optrack_target_defaults(optrackd)
