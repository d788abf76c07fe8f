openapi: 3.1.0
info:
  title: optrack
  version: 0.2.0
  summary: Time-optimal path tracking for industrial robots.
  license:
    name: All rights reserved (the repository has no licence file)
    identifier: LicenseRef-AllRightsReserved
  description: |
    optrack stores robot joint paths, runs time-optimal speed-profile optimisations,
    identifies paths by contact-force control and tracks them with Path Velocity Control on
    a simulated ABB IRB140, all as durable jobs. A client page with an example per route, the
    job lifecycle and the error codes is `docs/api.md` in the repository.

    Conventions every operation follows:

    - **Errors** are RFC 9457 `application/problem+json` documents with a stable `code`
      (schema `Problem`); validation failures list JSON pointers in `errors`.
    - **Jobs**: a POST that starts work answers `202` with `Location: /v1/jobs/{id}` and
      `Retry-After`, the body being the job. Poll `GET /v1/jobs/{id}` (long poll with
      `?wait=SECONDS`) or stream `GET /v1/jobs/{id}/events`. A job's `summary` is its
      kind's own (`Job` is a `oneOf` on `kind`).
    - **One media type per route**: JSON routes serve `application/json` only; the CSV form
      of a table is the route with `.csv` appended (`/trajectory.csv`), a figure of it the
      route ending in `.svg` (`image/svg+xml`: `/profile.svg`). An `Accept` header
      that takes none of a route's type is `406 not_acceptable`; `format` names the route's
      own form (`json` or `csv`) or is `400 invalid_format`.
    - **Every response** carries `X-Request-Id` (the request's own, if it sent a sane one).
    - **Every GET** also answers `HEAD` (same status and headers, no body). A method a path
      does not have is `405 method_not_allowed` with `Allow` listing the ones it has; an
      unknown path is `404 route_not_found`.
    - **Idempotency**: the POSTs that create something take an optional `Idempotency-Key`
      header; a replay carries `Idempotent-Replayed: true`.
    - **Unknown members** of a request are ignored, except in the objects that set what the
      robot does (docs/api.md, "Strict objects"): the tracking and identification requests
      with their `pvc`, `disturbances`, torque pulses, bar and approach, and an optimisation's
      `model`, `limits`, `boundary`, `options` and `velocity_reference`. These have
      `additionalProperties: false` here, and an unknown member is 422 `validation_failed` at
      its pointer, the message naming the known ones.
    - **Authentication**: with an API token configured, every `/v1` route needs
      `Authorization: Bearer <token>` (401 otherwise); the health routes never do.
servers:
  - url: http://127.0.0.1:8080
    description: A local optrackd (`scripts/run-server.sh`).
security:
  - {}
  - bearer: []
tags:
  - name: health
    description: Liveness, readiness, metrics and this document.
  - name: paths
    description: Stored joint paths (JSON or CSV samples), with ETags.
  - name: optimisations
    description: Time-optimal speed profiles along a path (jobs), their profiles and trajectories.
  - name: jobs
    description: The generic job view of every kind, cancellation, long poll and progress events.
  - name: robot
    description: The simulated IRB140, its state and the latched e-stop.
  - name: identifications
    description: Path identification by contact-force control along a bar (jobs on the robot).
  - name: tracking
    description: Path Velocity Control tracking sessions on the simulated robot (jobs), their figures, logs and live telemetry.
  - name: dashboard
    description: The browser dashboard (three static files compiled into the server; it calls the /v1 API itself).
components:
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
      description: Required on /v1 when the server has an API token (`--api-token`).
  headers:
    XRequestId:
      description: The request's id (the client's own `X-Request-Id` if it sent a sane one, else a new one); also in the server's log line.
      required: true
      schema: {type: string, minLength: 1, maxLength: 128}
      example: 9887b338e265a401
    LocationRequired:
      description: URL of the created resource or of the job.
      required: true
      schema: {type: string}
      example: /v1/jobs/f839592b-80ec-4cee-bf3f-fa352b10d088
    RetryAfterRequired:
      description: Seconds to wait before polling (or retrying) again.
      required: true
      schema: {type: integer, minimum: 0}
      example: 1
    RetryAfterWhileRunning:
      description: Seconds to wait before polling again; sent only while the job is not finished.
      required: false
      schema: {type: integer, minimum: 0}
      example: 1
    RetryAfterOn503:
      description: Seconds to wait before retrying; sent with every 503.
      required: false
      schema: {type: integer, minimum: 0}
      example: 2
    ETagRequired:
      description: Strong validator of the representation (for a path, the same as its `etag` field).
      required: true
      schema: {type: string}
      example: '"d566888097de7205"'
    IdempotentReplayed:
      description: "`true` when this is the stored answer to an earlier request with the same Idempotency-Key."
      required: false
      schema: {type: string, enum: ["true"]}
      example: "true"
    WWWAuthenticate:
      description: The scheme to authenticate with.
      required: true
      schema: {type: string}
      example: Bearer realm="optrack"
    CacheControlNoStore:
      description: Event streams are never cached.
      required: true
      schema: {type: string, enum: [no-store]}
      example: no-store
  parameters:
    Id:
      name: id
      in: path
      required: true
      description: A job's or a path's id (a UUID; a job and the path it identified share one).
      schema: {type: string, pattern: "^[0-9a-f-]+$"}
      example: f839592b-80ec-4cee-bf3f-fa352b10d088
    PageSize:
      name: page_size
      in: query
      description: Items per page (default 50); values above 500 are coerced to 500; 0, negative or not a number is 400 `invalid_page_size`.
      schema: {type: integer, minimum: 1, default: 50}
      example: 20
    PageToken:
      name: page_token
      in: query
      description: The `next_page_token` of the previous page, asked for with the same `order` (anything else is 400 `invalid_page_token`).
      schema: {type: string}
      example: c12
    Order:
      name: order
      in: query
      description: "`oldest` first (the default) or `newest` first; anything else is 400 `invalid_order`. A page token continues the order it was issued for."
      schema: {type: string, enum: [oldest, newest], default: oldest}
      example: newest
    FormatJson:
      name: format
      in: query
      description: Optional; `json` only (the CSV is the same route with `.csv`); anything else is 400 `invalid_format`.
      schema: {type: string, enum: [json]}
      example: json
    FormatCsv:
      name: format
      in: query
      description: Optional; `csv` only (the JSON is the same route without `.csv`); anything else is 400 `invalid_format`.
      schema: {type: string, enum: [csv]}
      example: csv
    FormatSvg:
      name: format
      in: query
      description: Optional; `svg` only (the figure's one form); anything else is 400 `invalid_format`.
      schema: {type: string, enum: [svg]}
      example: svg
    Dt:
      name: dt
      in: query
      description: Sample period [s] (default the request's `options.sample_period_s`, else 0.004); outside (0, 1] is 400 `invalid_dt`.
      schema: {type: number, exclusiveMinimum: 0, maximum: 1}
      example: 0.004
    IfNoneMatch:
      name: If-None-Match
      in: header
      description: "An ETag list (weak tags compare equal) or `*`: 304 without a body when it matches."
      schema: {type: string}
      example: '"d566888097de7205"'
    IdempotencyKey:
      name: Idempotency-Key
      in: header
      description: >-
        Same key + same body replays the first response (with `Idempotent-Replayed: true`) for
        24 h; another body is 422 `idempotency_key_reused`; in flight is 409
        `idempotency_key_in_flight`; a malformed key is 400 `invalid_idempotency_key`. A request
        answered 4xx or 5xx keeps no key.
      schema: {type: string, minLength: 8, maxLength: 200, pattern: "^[\\x20-\\x7E]+$"}
      example: 3f2b8c1e-5d0a-4e4f-9a71-0c6d2b9e8f11
  responses:
    NotModified:
      description: Not modified (If-None-Match matched); no body.
      headers:
        ETag: {$ref: "#/components/headers/ETagRequired"}
        X-Request-Id: {$ref: "#/components/headers/XRequestId"}
    BadRequest:
      description: >-
        Malformed request: unreadable framing or body, or a body that is not the object an
        EmptyObject route takes (`bad_request`), malformed JSON (nesting deeper than 32 included)
        (`malformed_json`), or a bad query parameter or header (`invalid_format`,
        `invalid_page_size`, `invalid_page_token`, `invalid_order`, `invalid_filter`, `invalid_wait`, `invalid_dt`,
        `invalid_include`, `invalid_idempotency_key`, `repeated_parameter`: a query parameter given twice).
      headers:
        X-Request-Id: {$ref: "#/components/headers/XRequestId"}
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
          example:
            type: https://optrack.dev/problems/malformed_json
            title: Malformed JSON
            status: 400
            code: malformed_json
            detail: "[json.exception.parse_error.101] parse error at line 1, column 2"
    UriTooLong:
      description: "The request target is longer than the HTTP layer reads (8 KiB): `http_414`, before any route."
      headers:
        X-Request-Id: {$ref: "#/components/headers/XRequestId"}
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
          example: {type: https://optrack.dev/problems/http_414, title: HTTP error, status: 414, code: http_414}
    Unauthorized:
      description: Missing or wrong bearer token (`unauthorized`; only with an API token configured).
      headers:
        WWW-Authenticate: {$ref: "#/components/headers/WWWAuthenticate"}
        X-Request-Id: {$ref: "#/components/headers/XRequestId"}
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
          example: {type: https://optrack.dev/problems/unauthorized, title: Missing or invalid API token, status: 401, code: unauthorized, detail: "send Authorization: Bearer <token>"}
    NotFound:
      description: >-
        No such resource (`path_not_found`, `job_not_found`, `optimisation_not_found`,
        `identification_not_found`, `tracking_session_not_found`; in a request body with the
        pointer of the field that names it).
      headers:
        X-Request-Id: {$ref: "#/components/headers/XRequestId"}
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
          example: {type: https://optrack.dev/problems/job_not_found, title: No such job, status: 404, code: job_not_found, detail: no job 00000000-0000-4000-8000-000000000000}
    NotAcceptable:
      description: "`not_acceptable`: the Accept header takes none of the route's one media type (the detail names the sibling route of the other form)."
      headers:
        X-Request-Id: {$ref: "#/components/headers/XRequestId"}
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
          example: {type: https://optrack.dev/problems/not_acceptable, title: Not acceptable, status: 406, code: not_acceptable, detail: "this route serves application/json only; CSV is at /v1/paths/{id}/samples.csv"}
    Conflict:
      description: >-
        Conflicts with the resource's state: the job already finished (`job_terminal`), the path
        in use by a queued or running job (`path_in_use`), the e-stop latched or not
        (`estop_latched`, `estop_not_latched`), the optimisation to track not succeeded
        (`optimisation_not_succeeded`),
        an Idempotency-Key in flight (`idempotency_key_in_flight`).
      headers:
        X-Request-Id: {$ref: "#/components/headers/XRequestId"}
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
          example: {type: https://optrack.dev/problems/job_terminal, title: Job already finished, status: 409, code: job_terminal, detail: job f839592b-80ec-4cee-bf3f-fa352b10d088 is succeeded}
    SvgFigure:
      description: >-
        The figure as an SVG document (900 px wide, with a viewBox so that it scales; axis
        labels with units, a legend above the plot areas, limits dashed; docs/api.md, "Plots").
      headers:
        X-Request-Id: {$ref: "#/components/headers/XRequestId"}
      content:
        image/svg+xml:
          schema: {type: string}
          example: "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"900\" height=\"720\" viewBox=\"0 0 900 720\" font-family=\"sans-serif\">\n<title>Speed profile: R2</title>\n...</svg>\n"
    ResultNotReady:
      description: "`result_not_ready`: the job has no result (yet, or it did not succeed)."
      headers:
        X-Request-Id: {$ref: "#/components/headers/XRequestId"}
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
          example: {type: https://optrack.dev/problems/result_not_ready, title: No result, status: 409, code: result_not_ready, detail: optimisation f839592b-80ec-4cee-bf3f-fa352b10d088 is running}
    PreconditionFailed:
      description: "`precondition_failed`: If-Match does not name the path's ETag."
      headers:
        X-Request-Id: {$ref: "#/components/headers/XRequestId"}
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
          example: {type: https://optrack.dev/problems/precondition_failed, title: Precondition failed, status: 412, code: precondition_failed, detail: "the path's ETag is \"d566888097de7205\""}
    TooLarge:
      description: "`payload_too_large`: the body is larger than the server's limit (`max_body_bytes`)."
      headers:
        X-Request-Id: {$ref: "#/components/headers/XRequestId"}
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
          example: {type: https://optrack.dev/problems/payload_too_large, title: Request body too large, status: 413, code: payload_too_large, detail: the limit is 8388608 bytes}
    UnsupportedMediaType:
      description: "`unsupported_media_type`: a body that is not application/json (any case, any parameters; form-urlencoded is read as JSON, other JSON types such as text/json are refused; a path also takes text/csv)."
      headers:
        X-Request-Id: {$ref: "#/components/headers/XRequestId"}
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
          example: {type: https://optrack.dev/problems/unsupported_media_type, title: Unsupported media type, status: 415, code: unsupported_media_type, detail: send application/json}
    Invalid:
      description: "`validation_failed` (`errors` lists JSON pointers), or `idempotency_key_reused`."
      headers:
        X-Request-Id: {$ref: "#/components/headers/XRequestId"}
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
          example:
            type: https://optrack.dev/problems/validation_failed
            title: The request is not valid
            status: 422
            code: validation_failed
            detail: "/force_N: must be in (0, 100]"
            errors: [{pointer: /force_N, message: "must be in (0, 100]"}]
    TooManySamples:
      description: "`too_many_samples`: dt is so small that the download would exceed 100,000 samples (the detail gives the smallest dt that fits, rounded up; for a trajectory longer than 99,998 s, which no dt up to 1 s fits, it points at the profile instead)."
      headers:
        X-Request-Id: {$ref: "#/components/headers/XRequestId"}
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
          example: {type: https://optrack.dev/problems/too_many_samples, title: Too many samples, status: 422, code: too_many_samples, detail: "dt = 1e-06 s gives 1.65e+06 samples for the 1.64741 s traverse; at most 100000 per download: use dt >= 1.65e-05 s"}
    StorageFull:
      description: >-
        `storage_full`: no room in the database (a full disk or its `db_max_mb` limit); nothing
        of the request was stored. Deleting paths or finished jobs frees room.
      headers:
        X-Request-Id: {$ref: "#/components/headers/XRequestId"}
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
          example: {type: https://optrack.dev/problems/storage_full, title: Insufficient storage, status: 507, code: storage_full, detail: the database has no space for this request; nothing was stored}
    Unavailable:
      description: >-
        Queue full (`queue_full`), too many event streams (`too_many_streams`), too many
        connections from this client (`too_many_connections`, sent before the request is read),
        the database failing (`storage_unavailable`), or (a robot session on a node that does not
        own the robot) no node owning the robot (`robot_unavailable`); retry after `Retry-After`.
      headers:
        Retry-After: {$ref: "#/components/headers/RetryAfterRequired"}
        X-Request-Id: {$ref: "#/components/headers/XRequestId"}
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
          example: {type: https://optrack.dev/problems/queue_full, title: Queue full, status: 503, code: queue_full, detail: try again later}
    ServerError:
      description: >-
        `internal_error` (500, no internals in the body) or `storage_unavailable` (503, the
        database failing for a moment, with `Retry-After`); on `:estop` and `:reset` also
        `estop_not_stored` (503: the e-stop's latch is not in the database yet; docs/api.md,
        "The e-stop's latch").
      headers:
        Retry-After: {$ref: "#/components/headers/RetryAfterOn503"}
        X-Request-Id: {$ref: "#/components/headers/XRequestId"}
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
          example: {type: https://optrack.dev/problems/storage_unavailable, title: Storage temporarily unavailable, status: 503, code: storage_unavailable, detail: try again shortly}
  examples:
    Path:
      summary: A stored path's metadata
      value: &Path
        id: 59563dd2-a69f-467f-823d-d65c9a668180
        name: arc
        source: upload
        dof: 2
        sample_count: 4
        etag: '"d566888097de7205"'
        created_at: "2026-12-17T11:07:11.826Z"
        links:
          self: /v1/paths/59563dd2-a69f-467f-823d-d65c9a668180
          samples: /v1/paths/59563dd2-a69f-467f-823d-d65c9a668180/samples
    QueuedOptimisationJob:
      summary: An optimisation just accepted
      value: &QueuedOptimisationJob
        id: f839592b-80ec-4cee-bf3f-fa352b10d088
        kind: optimisation
        state: queued
        done: false
        attempt: 0
        max_attempts: 3
        cancel_requested: false
        progress: {fraction: 0, phase: queued, iteration: 0}
        created_at: "2026-12-17T11:05:14.933Z"
        updated_at: "2026-12-17T11:05:14.933Z"
        started_at: null
        finished_at: null
        path_id: c3cf7f4c-8a08-42c2-98af-2fd35d1b44c9
        links:
          self: /v1/jobs/f839592b-80ec-4cee-bf3f-fa352b10d088
          resource: /v1/optimisations/f839592b-80ec-4cee-bf3f-fa352b10d088
          events: /v1/jobs/f839592b-80ec-4cee-bf3f-fa352b10d088/events
          cancel: /v1/jobs/f839592b-80ec-4cee-bf3f-fa352b10d088:cancel
    CancelingOptimisationJob:
      summary: A running optimisation asked to cancel
      value: &CancelingOptimisationJob
        id: f839592b-80ec-4cee-bf3f-fa352b10d088
        kind: optimisation
        state: canceling
        done: false
        attempt: 1
        max_attempts: 3
        cancel_requested: true
        progress: {fraction: 0.4, phase: solving, iteration: 12}
        created_at: "2026-12-17T11:05:14.933Z"
        updated_at: "2026-12-17T11:05:15.100Z"
        started_at: "2026-12-17T11:05:14.942Z"
        finished_at: null
        path_id: c3cf7f4c-8a08-42c2-98af-2fd35d1b44c9
        links:
          self: /v1/jobs/f839592b-80ec-4cee-bf3f-fa352b10d088
          resource: /v1/optimisations/f839592b-80ec-4cee-bf3f-fa352b10d088
          events: /v1/jobs/f839592b-80ec-4cee-bf3f-fa352b10d088/events
          cancel: /v1/jobs/f839592b-80ec-4cee-bf3f-fa352b10d088:cancel
    SucceededOptimisationJob:
      summary: A succeeded optimisation
      value: &SucceededOptimisationJob
        id: f839592b-80ec-4cee-bf3f-fa352b10d088
        kind: optimisation
        state: succeeded
        done: true
        attempt: 1
        max_attempts: 3
        cancel_requested: false
        progress: {fraction: 1, phase: solving, iteration: 16}
        created_at: "2026-12-17T11:05:14.933Z"
        updated_at: "2026-12-17T11:05:15.542Z"
        started_at: "2026-12-17T11:05:14.942Z"
        finished_at: "2026-12-17T11:05:15.542Z"
        path_id: c3cf7f4c-8a08-42c2-98af-2fd35d1b44c9
        summary: &OptimisationSummary
          status: optimal
          method: collocation
          traverse_time_s: 0.3099450567709904
          pure_time_s: 0.30194810526400634
          pure_time_method: reachability
          solve_time_s: 0.486564159
          grid_points: 101
          profile_nodes: 2557
          iterations: 23
          solver_detail: Solve_Succeeded; served on the collocation's nodes
          max_limit_excess: {relative: 6.16e-05, at_nodes: 1.58e-11, kind: torque, joint: 0, s: 0.0129, t: 0.0171, points: 10436}
        links:
          self: /v1/jobs/f839592b-80ec-4cee-bf3f-fa352b10d088
          resource: /v1/optimisations/f839592b-80ec-4cee-bf3f-fa352b10d088
          events: /v1/jobs/f839592b-80ec-4cee-bf3f-fa352b10d088/events
          result: /v1/optimisations/f839592b-80ec-4cee-bf3f-fa352b10d088
    FailedOptimisationJob:
      summary: An infeasible optimisation
      value: &FailedOptimisationJob
        id: 7d1f0a52-3c4b-4a8e-9f10-2b6c5d7e8f90
        kind: optimisation
        state: failed
        done: true
        attempt: 1
        max_attempts: 3
        cancel_requested: false
        progress: {fraction: 0.2, phase: solving, iteration: 3}
        created_at: "2026-12-17T11:06:00.000Z"
        updated_at: "2026-12-17T11:06:00.210Z"
        started_at: "2026-12-17T11:06:00.010Z"
        finished_at: "2026-12-17T11:06:00.210Z"
        error: {type: https://optrack.dev/problems/infeasible, title: No feasible speed profile, status: 422, code: infeasible, detail: gravity exceeds the torque limits at s = 0.31}
        summary: {status: infeasible, method: reachability, message: gravity exceeds the torque limits at s = 0.31}
        links:
          self: /v1/jobs/7d1f0a52-3c4b-4a8e-9f10-2b6c5d7e8f90
          resource: /v1/optimisations/7d1f0a52-3c4b-4a8e-9f10-2b6c5d7e8f90
          events: /v1/jobs/7d1f0a52-3c4b-4a8e-9f10-2b6c5d7e8f90/events
    QueuedIdentificationJob:
      summary: An identification just accepted
      value: &QueuedIdentificationJob
        id: c3cf7f4c-8a08-42c2-98af-2fd35d1b44c9
        kind: identification
        state: queued
        done: false
        attempt: 0
        max_attempts: 1
        cancel_requested: false
        progress: {fraction: 0, phase: queued, iteration: 0}
        created_at: "2026-12-17T11:05:13.010Z"
        updated_at: "2026-12-17T11:05:13.010Z"
        started_at: null
        finished_at: null
        links:
          self: /v1/jobs/c3cf7f4c-8a08-42c2-98af-2fd35d1b44c9
          resource: /v1/identifications/c3cf7f4c-8a08-42c2-98af-2fd35d1b44c9
          events: /v1/jobs/c3cf7f4c-8a08-42c2-98af-2fd35d1b44c9/events
          cancel: /v1/jobs/c3cf7f4c-8a08-42c2-98af-2fd35d1b44c9:cancel
    SucceededIdentificationJob:
      summary: A succeeded identification
      value: &SucceededIdentificationJob
        id: c3cf7f4c-8a08-42c2-98af-2fd35d1b44c9
        kind: identification
        state: succeeded
        done: true
        attempt: 1
        max_attempts: 1
        cancel_requested: false
        progress: {fraction: 1, phase: retract, iteration: 7050}
        created_at: "2026-12-17T11:05:13.010Z"
        updated_at: "2026-12-17T11:05:14.773Z"
        started_at: "2026-12-17T11:05:13.015Z"
        finished_at: "2026-12-17T11:05:14.773Z"
        summary: &IdentificationSummary
          status: completed
          path_id: c3cf7f4c-8a08-42c2-98af-2fd35d1b44c9
          links:
            path: /v1/paths/c3cf7f4c-8a08-42c2-98af-2fd35d1b44c9
            samples: /v1/paths/c3cf7f4c-8a08-42c2-98af-2fd35d1b44c9/samples
          figures:
            rms_deviation_m: 3.418e-05
            max_deviation_m: 4.724e-05
            raw_rms_deviation_m: 3.403e-05
            raw_max_deviation_m: 3.654e-05
            vertical_rms_deviation_m: 1.576e-05
            force_within_10pct_fraction: 0.9968
            measured_force_within_10pct_fraction: 0.9973
            vertical_force_within_10pct_fraction: 0.8281
            normal_force_rms_error_N: 0.257
            vertical_force_rms_error_N: 0.7398
            orientation_max_error_rad: 0.00423
            orientation_rms_error_rad: 0.0019
            coverage: 1
            bar_length_m: 0.5049
            friction_angle_mean_rad: 0.2813
            friction_angle_max_rad: 0.3476
            corrected_angle_mean_rad: 0.00185
            corrected_angle_max_rad: 0.0274
            sim_time_s: 28.484
            slide_time_s: 25.04
            wall_time_s: 1.661
            realtime_factor: 17.15
            cpu_time_s: 0.931
            cpu_realtime_factor: 30.6
            covered_from_m: 0
            covered_to_m: 0.5049
            samples: 6248
            path_samples: 251
        links:
          self: /v1/jobs/c3cf7f4c-8a08-42c2-98af-2fd35d1b44c9
          resource: /v1/identifications/c3cf7f4c-8a08-42c2-98af-2fd35d1b44c9
          events: /v1/jobs/c3cf7f4c-8a08-42c2-98af-2fd35d1b44c9/events
          result: /v1/identifications/c3cf7f4c-8a08-42c2-98af-2fd35d1b44c9
    QueuedTrackingJob:
      summary: A tracking session just accepted
      value: &QueuedTrackingJob
        id: c441e3ed-29b8-41c5-abe7-323f590b5162
        kind: tracking
        state: queued
        done: false
        attempt: 0
        max_attempts: 1
        cancel_requested: false
        progress: {fraction: 0, phase: queued, iteration: 0}
        created_at: "2026-12-17T11:05:15.819Z"
        updated_at: "2026-12-17T11:05:15.819Z"
        started_at: null
        finished_at: null
        links:
          self: /v1/jobs/c441e3ed-29b8-41c5-abe7-323f590b5162
          resource: /v1/tracking-sessions/c441e3ed-29b8-41c5-abe7-323f590b5162
          events: /v1/jobs/c441e3ed-29b8-41c5-abe7-323f590b5162/events
          cancel: /v1/jobs/c441e3ed-29b8-41c5-abe7-323f590b5162:cancel
    RunningTrackingJob:
      summary: A tracking session asked to stop
      value: &RunningTrackingJob
        id: c441e3ed-29b8-41c5-abe7-323f590b5162
        kind: tracking
        state: running
        done: false
        attempt: 1
        max_attempts: 1
        cancel_requested: false
        progress: {fraction: 0.3, phase: tracking, iteration: 8}
        created_at: "2026-12-17T11:05:15.819Z"
        updated_at: "2026-12-17T11:05:15.900Z"
        started_at: "2026-12-17T11:05:15.823Z"
        finished_at: null
        links:
          self: /v1/jobs/c441e3ed-29b8-41c5-abe7-323f590b5162
          resource: /v1/tracking-sessions/c441e3ed-29b8-41c5-abe7-323f590b5162
          events: /v1/jobs/c441e3ed-29b8-41c5-abe7-323f590b5162/events
          cancel: /v1/jobs/c441e3ed-29b8-41c5-abe7-323f590b5162:cancel
    SucceededTrackingJob:
      summary: A succeeded tracking session
      value: &SucceededTrackingJob
        id: c441e3ed-29b8-41c5-abe7-323f590b5162
        kind: tracking
        state: succeeded
        done: true
        attempt: 1
        max_attempts: 1
        cancel_requested: false
        progress: {fraction: 1, phase: tracking, iteration: 25}
        created_at: "2026-12-17T11:05:15.819Z"
        updated_at: "2026-12-17T11:05:16.268Z"
        started_at: "2026-12-17T11:05:15.823Z"
        finished_at: "2026-12-17T11:05:16.268Z"
        summary: &TrackingFigures
          status: reached_end
          message: "traverse 0.3101 s vs planned 0.3099 s (+0.06 %)"
          optimisation_id: f839592b-80ec-4cee-bf3f-fa352b10d088
          reached_end: true
          traverse_time_s: 0.3101425730154024
          planned_time_s: 0.3099450567709904
          pure_time_s: 0.30194810526400634
          time_vs_planned: 0.000637
          time_vs_pure: 0.02714
          true_model_time_s: null
          time_vs_true_model: null
          settle_time_s: 0.328
          end_speed: 0.1169
          tip_in_tool_m: [0.06, 0, 0.144]
          max_deviation_m: 0.000316
          rms_deviation_m: 0.000172
          spline_deviation_max_m: 2.5e-06
          spline_deviation_rms_m: 1.1e-06
          tracking_deviation_max_m: 0.000314
          tracking_deviation_rms_m: 0.000172
          flange_deviation_max_m: 0.000290
          flange_deviation_rms_m: 0.000169
          max_end_overshoot_m: 0
          ring_min_clearance_m: 0.00468
          saturation_fraction: 0.128
          limit_fraction: 0.551
          planned_limit_fraction: 0.586
          max_tracking_error_rad: [0.00084, 0.00088, 0.00096, 0.00071, 0.00053, 0.00278]
          lambda_min: 1
          torque_violations: 0
          max_torque_ratio: 1
          realtime_factor: 1.615
          wall_time_s: 0.203
          sim_time_s: 0.328
          slowdown_summary: "traverse 0.3101 s vs planned 0.3099 s (+0.06 %); biggest losses: 0.0004 s torque_limit joint 1 on sigma [0.011, 0.045]"
          time_lost_per_joint_s: [0.000425, 0, 0, 0, 0, 0]
          slowdowns:
            - {reason: torque_limit, joint: 1, sigma_begin: 0.0113, sigma_end: 0.0446, time_lost_s: 0.000435}
            - {reason: other, joint: null, sigma_begin: 0.0446, sigma_end: 0.107, time_lost_s: 0.00021}
        links:
          self: /v1/jobs/c441e3ed-29b8-41c5-abe7-323f590b5162
          resource: /v1/tracking-sessions/c441e3ed-29b8-41c5-abe7-323f590b5162
          events: /v1/jobs/c441e3ed-29b8-41c5-abe7-323f590b5162/events
          result: /v1/tracking-sessions/c441e3ed-29b8-41c5-abe7-323f590b5162
    TrackingLog:
      summary: Two control periods of a 2-joint log
      value: &TrackingLog
        t: [0, 0.004]
        t_nominal: [0, 0.004]
        sigma: [0, 0.00075]
        sigma_dot: [0, 0.376]
        sigma_ddot: [94.1, 93.8]
        sigma_ddot_min: [0, -201.1]
        sigma_ddot_max: [212.7, 40.6]
        lambda: [1, 1]
        command: [94.1, 93.8]
        x_ref: [0, 0.14]
        model_residual: [0, 0.01]
        deviation_m: [0, 5.3e-05]
        q: [[-0.489, 0.0996], [-0.482, 0.0984]]
        q_ref: [[-0.489, 0.0996], [-0.482, 0.0985]]
        tau: [[110.6, -49.8], [98.2, -40.1]]
        tcp_m: [[0.401, -0.213, 0.494], [0.402, -0.212, 0.494]]
        at_limit: [[1, 0], [0, 0]]
    RobotStateIdle:
      summary: The robot at rest
      value: &RobotStateIdle
        mode: idle
        estop_latched: false
        session: null
        q: [0.40, 0.10, 0.31, 0.0, 1.16, 2.94]
        qd: [0, 0, 0, 0, 0, 0]
        sim_time_s: 0.324
        robot: {kind: embedded}
    RobotStateBusy:
      summary: The robot in a tracking session
      value: &RobotStateBusy
        mode: busy
        estop_latched: false
        session: {id: c441e3ed-29b8-41c5-abe7-323f590b5162, kind: tracking, job: /v1/jobs/c441e3ed-29b8-41c5-abe7-323f590b5162}
        q: [0.40, 0.10, 0.31, 0.0, 1.16, 2.94]
        qd: [0.01, 0, 0, 0, 0, 0]
        sim_time_s: 0.12
        robot: {kind: embedded}
  schemas:
    Uuid:
      type: string
      description: A job's or a path's id (UUID v4 text).
      pattern: "^[0-9a-f-]+$"
    Timestamp:
      type: string
      format: date-time
      description: UTC, RFC 3339 with milliseconds.
    EmptyObject:
      type: object
      description: An empty JSON object (or no body); its members are ignored. JSON that is not an object is 400 `bad_request`.
    Liveness:
      type: object
      description: The process answers.
      required: [status]
      properties:
        status: {type: string, enum: [alive], description: Always `alive`.}
    Readiness:
      type: object
      description: Whether the server takes work.
      required: [status]
      properties:
        status: {type: string, enum: [ready, not_ready, draining], description: "`draining`: stopping after SIGTERM."}
    FieldError:
      type: object
      description: One invalid field.
      required: [pointer, message]
      properties:
        pointer: {type: string, description: "JSON pointer into the request (or /headers/NAME, /QUERY-PARAMETER).", examples: ["/limits/torque_max/3"]}
        message: {type: string, description: What is wrong with it.}
    Problem:
      type: object
      description: RFC 9457 problem details with a stable `code` (the last segment of `type`).
      required: [type, title, status, code]
      properties:
        type: {type: string, description: "A URI naming the problem (`https://optrack.dev/problems/CODE`, or `about:blank`)."}
        title: {type: string, description: Short human-readable summary.}
        status: {type: integer, minimum: 400, maximum: 599, description: The HTTP status.}
        detail: {type: string, description: What happened in this case.}
        code: {type: string, description: Stable machine-readable code (docs/api.md lists them)., examples: [path_not_found, validation_failed, queue_full]}
        errors:
          type: array
          description: "`validation_failed` and some 400s: the fields at fault."
          items: {$ref: "#/components/schemas/FieldError"}
    JointSamples:
      type: array
      minItems: 4
      maxItems: 200000
      description: "Joint positions [rad], one row per sample; every row as long as the first (1 to 12 joints), |q| <= 10000. The path must move: samples that span at most 1e-9 x max(1 rad, largest |q|) in every joint (all equal, say) are 422 `validation_failed` at `/q` (docs/formats.md §4)."
      items:
        type: array
        minItems: 1
        maxItems: 12
        items: {type: number, minimum: -10000, maximum: 10000}
    PathCoordinates: {type: array, maxItems: 200000, items: {type: number}, description: "Strictly increasing path coordinate, one per sample."}
    TimeStamps: {type: array, maxItems: 200000, items: {type: number}, description: "Strictly increasing time stamps [s], one per sample."}
    PathSamples:
      type: object
      description: >-
        Joint samples of a path (docs/formats.md): `q` one row per sample, optionally the path
        coordinate `s` or time stamps `t` (one per sample, strictly increasing).
      required: [q]
      properties:
        name: {type: string, description: 'Default "unnamed".'}
        source: {type: string, description: 'Where it came from (default "upload"; "identification:ID" for an identified path).'}
        q: {$ref: "#/components/schemas/JointSamples"}
        s: {$ref: "#/components/schemas/PathCoordinates"}
        t: {$ref: "#/components/schemas/TimeStamps"}
    PathLinks:
      type: object
      description: Where the path's parts are.
      required: [self, samples]
      properties:
        self: {type: string, description: This path.}
        samples: {type: string, description: Its samples as JSON (append `.csv` for CSV).}
    Path:
      type: object
      description: A stored path's metadata (and its samples with ?include=samples).
      required: [id, name, source, dof, sample_count, etag, created_at, links]
      properties:
        id: {$ref: "#/components/schemas/Uuid"}
        name: {type: string, description: The path's name.}
        source: {type: string, description: Where it came from.}
        dof: {type: integer, minimum: 1, maximum: 12, description: Joints.}
        sample_count: {type: integer, minimum: 4, description: Samples.}
        etag: {type: string, description: Strong validator (as the ETag header).}
        created_at: {$ref: "#/components/schemas/Timestamp"}
        links: {$ref: "#/components/schemas/PathLinks"}
        samples: {$ref: "#/components/schemas/PathSamples"}
    PathPage:
      type: object
      description: One page of paths.
      required: [paths, next_page_token]
      properties:
        paths: {type: array, items: {$ref: "#/components/schemas/Path"}, description: In the order asked for (`order`).}
        next_page_token: {type: string, description: Empty on the last page.}
    Limits:
      type: object
      description: >-
        Each entry an array of one number per joint, or null/absent for no limit; every number
        at most 1e15 in magnitude (422 naming the entry otherwise). Without any
        of the four arrays (absent, or only the scales given) a rigid-body robot's own limits
        are used, times the scales.
      additionalProperties: false
      properties:
        velocity: {type: [array, "null"], items: {type: number, exclusiveMinimum: 0, maximum: 1.0e+15}, description: "Joint speed limits [rad/s]."}
        acceleration: {type: [array, "null"], items: {type: number, exclusiveMinimum: 0, maximum: 1.0e+15}, description: "Joint acceleration limits [rad/s²]."}
        torque_min: {type: [array, "null"], items: {type: number, minimum: -1.0e+15, maximum: 1.0e+15}, description: "Lower torque limits [N m] (with torque_max; needs a model)."}
        torque_max: {type: [array, "null"], items: {type: number, minimum: -1.0e+15, maximum: 1.0e+15}, description: "Upper torque limits [N m]."}
        velocity_scale: {type: number, exclusiveMinimum: 0, maximum: 1, description: Scales the velocity limits.}
        acceleration_scale: {type: number, exclusiveMinimum: 0, maximum: 1, description: Scales the acceleration limits.}
    Payload:
      type: object
      description: A payload on the tool flange.
      required: [mass_kg]
      properties:
        mass_kg: {type: number, minimum: 0, description: Mass.}
        com_m: {type: array, items: {type: number}, minItems: 3, maxItems: 3, description: Centre of mass in the tool frame.}
        inertia_kg_m2: {$ref: "#/components/schemas/Inertia"}
    Inertia:
      description: 'An inertia tensor: a 3 x 3 matrix, or {ixx, iyy, izz (required), ixy, ixz, iyz (default 0)}.'
      oneOf:
        - type: array
          minItems: 3
          maxItems: 3
          items: {type: array, minItems: 3, maxItems: 3, items: {type: number}}
        - type: object
          required: [ixx, iyy, izz]
          properties:
            ixx: {type: number, description: kg m²}
            iyy: {type: number, description: kg m²}
            izz: {type: number, description: kg m²}
            ixy: {type: number, description: kg m²}
            ixz: {type: number, description: kg m²}
            iyz: {type: number, description: kg m²}
    Origin:
      type: object
      description: A frame relative to its parent.
      properties:
        origin_xyz_m: {type: array, items: {type: number}, minItems: 3, maxItems: 3, description: Translation.}
        origin_rpy_rad: {type: array, items: {type: number}, minItems: 3, maxItems: 3, description: "Roll, pitch, yaw."}
    JointLimits:
      type: object
      description: "A joint's limits; torque either symmetric (`torque_N_m`) or as a min/max pair."
      additionalProperties: false
      properties:
        lower_rad: {type: number, description: Lower position limit.}
        upper_rad: {type: number, description: Upper position limit (>= lower_rad).}
        velocity_rad_s: {type: number, exclusiveMinimum: 0, description: Speed limit.}
        acceleration_rad_s2: {type: number, exclusiveMinimum: 0, description: Acceleration limit.}
        torque_N_m: {type: number, exclusiveMinimum: 0, description: Symmetric torque limit.}
        torque_min_N_m: {type: number, description: Lower torque limit.}
        torque_max_N_m: {type: number, description: Upper torque limit (>= torque_min_N_m).}
    RobotJoint:
      type: object
      description: One revolute joint and the link it moves (docs/robot-format.md).
      required: [name, axis, link]
      additionalProperties: false
      properties:
        name: {type: string, description: Unique within the robot.}
        description: {type: string, description: Free text.}
        origin_xyz_m: {type: array, items: {type: number}, minItems: 3, maxItems: 3, description: Joint frame translation from the previous one.}
        origin_rpy_rad: {type: array, items: {type: number}, minItems: 3, maxItems: 3, description: "Joint frame rotation (roll, pitch, yaw)."}
        axis: {type: array, items: {type: number}, minItems: 3, maxItems: 3, description: Rotation axis (non-zero).}
        limits: {$ref: "#/components/schemas/JointLimits"}
        friction:
          type: object
          description: Joint friction.
          additionalProperties: false
          properties:
            viscous_N_m_s_rad: {type: number, minimum: 0, description: Viscous coefficient.}
            coulomb_N_m: {type: number, minimum: 0, description: Coulomb level.}
        armature_kg_m2: {type: number, minimum: 0, description: Rotor inertia seen at the joint.}
        link:
          type: object
          description: Mass properties of the link this joint moves.
          required: [mass_kg]
          additionalProperties: false
          properties:
            mass_kg: {type: number, minimum: 0, description: Mass.}
            com_m: {type: array, items: {type: number}, minItems: 3, maxItems: 3, description: Centre of mass in the joint frame.}
            inertia_kg_m2: {$ref: "#/components/schemas/Inertia"}
    RobotDescription:
      type: object
      description: A serial robot of revolute joints (docs/robot-format.md).
      required: [name, joints]
      properties:
        name: {type: string, description: The robot's name.}
        description: {type: string, description: Free text.}
        gravity_m_s2: {type: array, items: {type: number}, minItems: 3, maxItems: 3, description: Gravity in the base frame.}
        joints: {type: array, minItems: 1, maxItems: 32, items: {$ref: "#/components/schemas/RobotJoint"}, description: Base to tool.}
        tool: {$ref: "#/components/schemas/Origin"}
    ConstantModel:
      type: object
      description: "A constant model: tau = M sddot-terms with a constant inertia matrix and optional viscous friction."
      required: [inertia]
      additionalProperties: false
      properties:
        inertia: {type: array, items: {type: array, items: {type: number}}, description: "n x n inertia matrix."}
        viscous: {type: [array, "null"], items: {type: array, items: {type: number}}, description: "n x n viscous friction matrix D [N m s/rad], or null (zero). It must dissipate: (D + D^T)/2 positive semidefinite, so no diagonal entry negative (422 at `/model/viscous/i/i` or `/model/viscous` otherwise; docs/formats.md §2.2)."}
    RigidBodyModel:
      type: object
      description: "A rigid-body model: the built-in IRB140 (`robot: irb140`, the default) or a robot description."
      not: {required: [inertia]}
      additionalProperties: false
      properties:
        robot:
          description: '"irb140" or a robot description.'
          oneOf:
            - {type: string, enum: [irb140]}
            - {$ref: "#/components/schemas/RobotDescription"}
        payload: {$ref: "#/components/schemas/Payload"}
        armature:
          type: string
          enum: [link_inertia, reflected_rotor]
          description: how the joints' armature enters M(q); default link_inertia, the simulated robot's (docs/robot-format.md)
    Model:
      description: "The dynamic model (null, or absent with no limits either: the built-in IRB140)."
      oneOf:
        - {type: "null"}
        - {$ref: "#/components/schemas/ConstantModel"}
        - {$ref: "#/components/schemas/RigidBodyModel"}
    VelocityReference:
      type: object
      description: >-
        With control velocity_reference only (required then): the joints' model u = M qdd + D qd
        (paper eq. 3), exactly one of time_constant_s, M_s (with D) or servo_model, and the bound
        |u_i| <= bound_rad_s. The model and limits of the problem remain the robot's and bound
        the plan too (docs/formats.md §2.8).
      required: [bound_rad_s]
      additionalProperties: false
      properties:
        time_constant_s: {type: number, exclusiveMinimum: 0, maximum: 10, description: "M = T, D = 1 on every joint [s]."}
        M_s:
          description: "M per joint [s]: one number for all, or one per joint (> 0)."
          oneOf:
            - {type: number, exclusiveMinimum: 0}
            - {type: array, items: {type: number, exclusiveMinimum: 0}}
        D:
          description: "D per joint [-] (with M_s; default 1): one number for all, or one per joint (> 0)."
          oneOf:
            - {type: number, exclusiveMinimum: 0}
            - {type: array, items: {type: number, exclusiveMinimum: 0}}
        servo_model: {type: object, description: "An optrack-velocity-servo-model/1 file (optrack identify-servo --out; docs/velocity-reference.md §2); its joints[i].M_s and D are used."}
        bound_rad_s:
          description: "|u_i| <= bound [rad/s]: one number for all joints (the paper's equal bounds), or one per joint (> 0)."
          oneOf:
            - {type: number, exclusiveMinimum: 0}
            - {type: array, items: {type: number, exclusiveMinimum: 0}}
    Options:
      type: object
      description: Solver options.
      additionalProperties: false
      properties:
        method: {type: string, enum: [auto, reachability, collocation], description: "auto: reachability, or collocation with derivative_weight > 0."}
        grid_points: {type: integer, minimum: 10, maximum: 100000, description: Grid of the solve (default 2000).}
        derivative_weight: {type: number, minimum: 0, description: "Weight rho of the derivative weighting (collocation; not with reachability); what it multiplies: derivative_form."}
        derivative_form:
          type: string
          enum: [path_acceleration, control_rate]
          description: "path_acceleration (default): the squared change of sddot per unit path length; control_rate: the squared rate per unit time of the control signal itself (the joint torques, or the velocity references of a velocity_reference problem; paper eq. 9). docs/method.md §2.5."
        sample_period_s: {type: number, exclusiveMinimum: 0, maximum: 1, description: Default dt of the trajectory download.}
        max_iterations: {type: integer, minimum: 1, maximum: 100000, description: Collocation iteration limit.}
        max_cpu_time_s: {type: number, exclusiveMinimum: 0, description: Collocation CPU time limit.}
        tolerance: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, description: Collocation tolerance.}
        path_smoothing: {type: number, minimum: 0, description: Smoothing of the fitted path (0 interpolates).}
    Boundary:
      type: object
      description: Path speed at the ends (default 0, at rest).
      additionalProperties: false
      properties:
        sdot_start: {type: number, minimum: 0, maximum: 1.34e+154, description: "ds/dt at the start; its square must be finite (at most 1.34e154)."}
        sdot_end: {type: number, minimum: 0, maximum: 1.34e+154, description: "ds/dt at the end; its square must be finite (at most 1.34e154)."}
    OptimisationSettings:
      type: object
      description: What an optimisation request has besides its path (the problem file's fields).
      properties:
        name: {type: string, description: A name for the job.}
        limits: {$ref: "#/components/schemas/Limits"}
        model: {$ref: "#/components/schemas/Model"}
        control: {type: string, enum: [torque, velocity_reference], description: "What the robot is commanded with (default torque; docs/formats.md §2.8)."}
        velocity_reference: {$ref: "#/components/schemas/VelocityReference"}
        boundary: {$ref: "#/components/schemas/Boundary"}
        options: {$ref: "#/components/schemas/Options"}
    OptimisationOfStoredPath:
      description: An optimisation of a stored path.
      allOf:
        - {$ref: "#/components/schemas/OptimisationSettings"}
        - type: object
          required: [path_id]
          properties:
            path_id: {type: string, description: A stored path's id (404 path_not_found otherwise).}
    OptimisationOfInlineSamples:
      description: An optimisation of samples sent inline (`q`, optional `s` or `t`).
      allOf:
        - {$ref: "#/components/schemas/OptimisationSettings"}
        - type: object
          required: [q]
          properties:
            q: {$ref: "#/components/schemas/JointSamples"}
            s: {$ref: "#/components/schemas/PathCoordinates"}
            t: {$ref: "#/components/schemas/TimeStamps"}
    OptimisationRequest:
      description: Either `path_id` or inline `q`, never both.
      oneOf:
        - {$ref: "#/components/schemas/OptimisationOfStoredPath"}
        - {$ref: "#/components/schemas/OptimisationOfInlineSamples"}
    OptimisationRequestEcho:
      description: "The request as stored; inline samples are summarised as `q: {samples: N}`."
      allOf:
        - {$ref: "#/components/schemas/OptimisationSettings"}
        - type: object
          properties:
            path_id: {type: string, description: The stored path optimised.}
            q:
              type: object
              description: How many inline samples the request had.
              required: [samples]
              properties:
                samples: {type: integer, minimum: 0, description: Sample count.}
    LimitExcess:
      type: object
      description: >-
        The result's own check (docs/formats.md §6.2): the served profile re-evaluated densely
        (path, profile and the model's inverse dynamics) against the limits. relative is the worst
        (value - limit) / |limit|, <= 0 when every limit holds.
      required: [relative, at_nodes, s, t, kind, joint, points]
      properties:
        relative: {type: number, description: The worst relative excess.}
        at_nodes: {type: number, description: "the worst relative excess at the profile's nodes alone"}
        kind: {type: [string, "null"], enum: [torque, velocity, acceleration, control, null], description: "The limit of the worst point (control: the velocity-reference bound)."}
        joint: {type: [integer, "null"], description: "0-based"}
        s: {type: number, description: "path coordinate of the worst point"}
        t: {type: number, description: "time of the worst point [s]"}
        points: {type: integer, description: "points evaluated"}
    OptimisationSummary:
      type: object
      description: An optimisation's result summary (the job's `summary` and the optimisation's `result`).
      required: [status]
      properties:
        status: {type: string, enum: [optimal, infeasible, iteration_limit, time_limit, cancelled, numerical_error, unsupported], description: The solver's outcome.}
        method: {type: string, enum: [reachability, collocation], description: The solver used.}
        traverse_time_s: {type: [number, "null"], description: "Time along the path of the served profile; null unless status is optimal (a failed solve serves no profile, even one it computed and refused)."}
        pure_time_s: {type: number, description: The unweighted time-optimal time.}
        pure_time_method: {type: string, enum: [reachability, collocation], description: "the method that computed pure_time_s"}
        solve_time_s: {type: number, description: Wall time of the solve.}
        grid_points: {type: integer, description: Grid of the solve.}
        profile_nodes: {type: integer, description: "nodes of the served profile (the grid, zero-inertia points and refinements)"}
        iterations: {type: integer, description: Solver iterations.}
        message: {type: string, description: Why it is not optimal.}
        solver_detail: {type: string, description: Solver's own report.}
        max_limit_excess: {$ref: "#/components/schemas/LimitExcess"}
    ActiveConstraint:
      type: [object, "null"]
      description: The limit active at a node (null where none is).
      required: [kind, joint]
      properties:
        kind: {type: string, enum: [torque, velocity, acceleration, control], description: "Which limit (control: the velocity-reference bound, docs/formats.md §2.8)."}
        joint: {type: integer, minimum: 0, description: 0-based joint.}
    Profile:
      type: object
      description: The speed profile over the path coordinate, one entry per node.
      required: [s, x, sdot, sddot, t]
      properties:
        representation: {type: string, enum: [linear_sddot, linear_x], description: "linear_sddot: sddot linear in s between nodes, x quadratic (every result of this version); linear_x: x linear, sddot the interval's constant (results stored before)"}
        s: {type: array, items: {type: number}, description: Path coordinate.}
        x: {type: array, items: {type: number}, description: sdot².}
        sdot: {type: array, items: {type: number}, description: ds/dt.}
        sddot: {type: array, items: {type: number}, description: d²s/dt².}
        t: {type: array, items: {type: number}, description: Time at the node.}
        tau: {type: array, items: {type: array, items: {type: number}}, description: Joint torques per node (rigid-body and constant models).}
        control: {type: array, items: {type: array, items: {type: number}}, description: "Velocity-reference problems only: the velocity reference u [rad/s] per node and joint."}
        active: {type: array, items: {$ref: "#/components/schemas/ActiveConstraint"}, description: Active limit per node.}
    Trajectory:
      type: object
      description: The trajectory sampled every dt.
      required: [dt, t, q, qd, qdd]
      properties:
        dt: {type: number, description: Sample period.}
        t: {type: array, items: {type: number}, description: Time.}
        q: {type: array, items: {type: array, items: {type: number}}, description: Joint positions.}
        qd: {type: array, items: {type: array, items: {type: number}}, description: Joint speeds.}
        qdd: {type: array, items: {type: array, items: {type: number}}, description: Joint accelerations.}
        tau: {type: array, items: {type: array, items: {type: number}}, description: Joint torques (with a model).}
    OptimisationLinks:
      type: object
      description: Where the optimisation's parts are.
      required: [job, profile, trajectory]
      properties:
        job: {type: string, description: The job.}
        profile: {type: string, description: The profile (JSON; `.csv` for CSV).}
        trajectory: {type: string, description: The trajectory (JSON; `.csv` for CSV).}
        profile_svg: {type: string, description: "The profile figure (SVG); only once succeeded."}
        limits_svg: {type: string, description: "The joint limits figure (SVG); only once succeeded."}
    Optimisation:
      type: object
      description: An optimisation job's request and result.
      required: [id, job, request, links]
      properties:
        id: {$ref: "#/components/schemas/Uuid"}
        job: {$ref: "#/components/schemas/Job"}
        request: {$ref: "#/components/schemas/OptimisationRequestEcho"}
        result: {$ref: "#/components/schemas/OptimisationSummary"}
        links: {$ref: "#/components/schemas/OptimisationLinks"}
    BarPreset:
      type: string
      description: A built-in bar.
      enum: ["preset:paper", "preset:straight", "preset:s-curve", "preset:arc"]
    Bar:
      type: object
      description: A bar of your own (docs/formats.md); at most 10 m long.
      required: [centerline_m]
      additionalProperties: false
      properties:
        name: {type: string, description: 'Default "bar".'}
        centerline_m: {type: array, minItems: 2, maxItems: 10000, items: {type: array, items: {type: number}, minItems: 3, maxItems: 3}, description: Centre line points in the robot base frame.}
        radius_m: {type: number, exclusiveMinimum: 0, description: Bar radius.}
        friction: {type: number, minimum: 0, description: Probe-bar friction coefficient.}
        approach:
          type: object
          description: Where the probe starts and searches for the bar.
          additionalProperties: false
          properties:
            start_m: {type: array, items: {type: number}, minItems: 3, maxItems: 3, description: Start point.}
            search_direction: {type: array, items: {type: number}, minItems: 3, maxItems: 3, description: Direction to search in.}
            slide_direction: {type: array, items: {type: number}, minItems: 3, maxItems: 3, description: Direction to slide in.}
    IdentificationRequest:
      type: object
      description: 'An identification session. A member given as null means the same as one left out (its default); a stored request is served back without it. Strict, with its bar and approach (docs/api.md, "Strict objects"): an unknown member is 422 naming it and the known ones.'
      additionalProperties: false
      properties:
        name: {type: [string, "null"], description: Name of the identified path.}
        bar:
          description: 'A preset (default "preset:paper") or a bar object.'
          oneOf:
            - {$ref: "#/components/schemas/BarPreset"}
            - {$ref: "#/components/schemas/Bar"}
        force_N: {type: [number, "null"], exclusiveMinimum: 0, maximum: 100, description: Normal contact force.}
        vertical_force_N: {type: [number, "null"], exclusiveMinimum: 0, maximum: 100, description: Vertical contact force.}
        speed_m_s: {type: [number, "null"], minimum: 0.01, maximum: 0.05, description: "Sliding speed; slower and faster slides are refused (docs/formats.md §5.2)."}
        seed: {type: [integer, "null"], minimum: 0, maximum: 2000000000, description: Sensor noise seed.}
    IdentificationFigures:
      type: object
      description: The identified path against the true bar, and the session's times (docs/formats.md).
      properties:
        rms_deviation_m: {type: [number, "null"], description: RMS distance of the identified path from the bar.}
        max_deviation_m: {type: [number, "null"], description: Largest distance.}
        raw_rms_deviation_m: {type: number, description: RMS before smoothing.}
        raw_max_deviation_m: {type: number, description: Largest before smoothing.}
        vertical_rms_deviation_m: {type: number, description: RMS vertical distance.}
        force_within_10pct_fraction: {type: [number, "null"], description: "Share of the slide with the normal force within 10 % (null over EGM: the contact forces are the simulation's to know)"}
        measured_force_within_10pct_fraction: {type: number, description: The same from the sensor's reading.}
        vertical_force_within_10pct_fraction: {type: [number, "null"], description: "The same for the vertical force (null over EGM: the contact forces are the simulation's to know)"}
        normal_force_rms_error_N: {type: [number, "null"], description: "RMS normal force error (null over EGM: the contact forces are the simulation's to know)"}
        vertical_force_rms_error_N: {type: [number, "null"], description: "RMS vertical force error (null over EGM: the contact forces are the simulation's to know)"}
        orientation_max_error_rad: {type: number, description: Largest probe orientation error.}
        orientation_rms_error_rad: {type: number, description: RMS probe orientation error.}
        coverage: {type: [number, "null"], minimum: 0, maximum: 1, description: Share of the bar covered.}
        bar_length_m: {type: number, description: Bar length.}
        friction_angle_mean_rad: {type: [number, "null"], description: "Mean friction angle (null over EGM: the contact forces are the simulation's to know)"}
        friction_angle_max_rad: {type: [number, "null"], description: "Largest friction angle (null over EGM: the contact forces are the simulation's to know)"}
        corrected_angle_mean_rad: {type: [number, "null"], description: "Mean angle after the friction correction (null over EGM: the contact forces are the simulation's to know)"}
        corrected_angle_max_rad: {type: [number, "null"], description: "Largest angle after the correction (null over EGM: the contact forces are the simulation's to know)"}
        sim_time_s: {type: number, description: Robot time of the session.}
        slide_time_s: {type: number, description: Robot time sliding.}
        wall_time_s: {type: number, description: Wall time.}
        realtime_factor: {type: number, description: Robot time / wall time.}
        cpu_time_s: {type: number, description: CPU time.}
        cpu_realtime_factor: {type: number, description: Robot time / CPU time.}
        covered_from_m: {type: [number, "null"], description: Start of the covered stretch along the bar.}
        covered_to_m: {type: [number, "null"], description: End of the covered stretch.}
        samples: {type: integer, description: Control periods recorded.}
        path_samples: {type: integer, description: Samples of the identified path.}
    IdentificationSummary:
      type: object
      description: An identification's outcome (the job's `summary` and the identification's `result`).
      required: [status, figures]
      properties:
        status: {type: string, enum: [running, completed, contact_not_found, settle_timeout, slide_limit, sensor_saturated, start_unreachable, stopped, bar_not_covered, contact_lost, probe_off_bar, orientation_off], description: "`completed`: slid to the end of the bar, covering at least 90 % of the bar ahead of the approach; `bar_not_covered`: it ended short of that (the probe lost the bar; the job fails identification_failed, no path stored); `contact_lost`, `probe_off_bar`, `orientation_off`: stopped by the supervision as soon as the probe lost the bar (docs/method.md §4.5; identification_failed, no path stored)."}
        message: {type: string, description: Why it did not complete.}
        figures: {$ref: "#/components/schemas/IdentificationFigures"}
        egm: {$ref: "#/components/schemas/EgmLinkFigures"}
        path_id: {type: string, description: The identified path (completed only; the job's own id).}
        links:
          type: object
          description: The identified path (completed only).
          required: [path, samples]
          properties:
            path: {type: string, description: The path.}
            samples: {type: string, description: Its samples.}
            path_svg: {type: string, description: "The figure of the path against the bar (SVG; in `GET /v1/identifications/{id}`)."}
        estop:
          type: object
          description: Stopped by the e-stop.
          properties:
            latency_ms: {type: number, description: From the latch to the robot's stop command.}
    Identification:
      type: object
      description: An identification job's request and result.
      required: [id, job, request]
      properties:
        id: {$ref: "#/components/schemas/Uuid"}
        job: {$ref: "#/components/schemas/Job"}
        request: {$ref: "#/components/schemas/IdentificationRequest"}
        result: {$ref: "#/components/schemas/IdentificationSummary"}
    TrackingRequest:
      type: object
      description: >-
        A tracking session of a succeeded optimisation's plan. Strict, with its `pvc`,
        `disturbances` and torque pulses (docs/api.md, "Strict objects"): an unknown member (a
        misspelt `max_deviation` for `max_deviation_m`, say) is 422 naming it and the known
        ones, checked before anything else, so nothing is queued and nothing moves.
      required: [optimisation_id]
      additionalProperties: false
      properties:
        optimisation_id: {type: string, description: A succeeded optimisation (404 or 409 otherwise).}
        pace: {type: string, enum: [fast, realtime], description: "fast (default): faster than real time; realtime: one control period per period."}
        max_deviation_m: {type: number, minimum: 0, maximum: 1, description: "Path supervision [m]: the session stops (status stopped, robot_fault says why) when the tip is farther than this from the planned tip path; 0 = none. Default: 0.002 on a robot driven over EGM, none on the simulated robot."}
        ring_inner_radius_m: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 0.1, description: "The ring of the paper's path check, as the radial gap between the ring and the bar (the session does not know the bar: ring_min_clearance_m = this - max deviation)."}
        pvc:
          type: object
          description: Path Velocity Control settings (docs/tracking.md).
          additionalProperties: false
          properties:
            alpha: {type: number, exclusiveMinimum: 0, maximum: 1000, description: Path-velocity feedback gain.}
            torque_reserve: {type: number, minimum: 0, exclusiveMaximum: 0.5, description: Share of the torque range kept for feedback.}
            period_s: {type: number, minimum: 0.001, maximum: 0.02, description: "Control period [s], a whole number of milliseconds (the robot's 1 ms physics step)."}
            lambda_law:
              type: string
              enum: [ratio, rate, none]
              description: adaptive path-velocity scaling (engine/include/optrack/engine/pvc.hpp, LambdaLaw); default ratio
            lambda_min: {type: number, exclusiveMinimum: 0, maximum: 1, description: Lowest scaling.}
            disturbance_compensation:
              type: boolean
              description: feed the filtered model-residual torque forward inside the torque bounds (default true)
        disturbances:
          type: object
          description: How the simulated robot differs from the plan's model.
          additionalProperties: false
          properties:
            payload_kg: {type: number, minimum: 0, maximum: 20, description: Unmodelled payload.}
            payload_com_m: {type: array, items: {type: number}, minItems: 3, maxItems: 3, description: Its centre of mass.}
            inertia_error: {type: number, exclusiveMinimum: -0.9, maximum: 5, description: Relative inertia error.}
            friction_error: {type: number, minimum: -1, maximum: 5, description: Relative friction error.}
            servo_time_constant_error: {type: number, minimum: -0.9, maximum: 5, description: "Velocity-reference plans only (422 for a torque plan, whose session bypasses the servo): the robot servo's time constant is (1 + e) times its 4 ms."}
            torque_pulses:
              type: array
              maxItems: 100
              description: External torque pulses.
              items:
                type: object
                description: One pulse.
                required: [start_s, duration_s, torque_N_m]
                additionalProperties: false
                properties:
                  start_s: {type: number, minimum: 0, maximum: 3600, description: Start time.}
                  duration_s: {type: number, exclusiveMinimum: 0, maximum: 3600, description: Duration.}
                  torque_N_m: {type: array, items: {type: number, minimum: -10000, maximum: 10000}, minItems: 6, maxItems: 6, description: One torque per joint.}
    Slowdown:
      type: object
      description: A stretch of the path where the session lost time against the plan.
      required: [reason, joint, sigma_begin, sigma_end, time_lost_s]
      properties:
        reason: {type: string, enum: [start_hold, crossed_bounds, end_creep, torque_limit, braking_limit, kinematic_limit, braking_margin, scaled_reference, other], description: Why.}
        joint: {type: [integer, "null"], minimum: 1, description: "The joint at fault (1-based), if one."}
        sigma_begin: {type: number, description: Start (path coordinate 0..1).}
        sigma_end: {type: number, description: End.}
        time_lost_s: {type: number, description: Time lost there.}
    TrackingEstop:
      type: object
      description: The e-stop's effect on a session it stopped.
      properties:
        poll_time_s: {type: number, description: Robot time the latch was seen.}
        effect_time_s: {type: number, description: Robot time the stop took effect.}
        sigma: {type: number, description: Path coordinate at the stop.}
        speed_at_estop_rad_s: {type: number, description: Fastest joint speed at the stop.}
        time_to_rest_s: {type: [number, "null"], description: Time to standstill.}
        motion_after_rad: {type: number, description: Joint motion after the stop.}
        latency_ms: {type: number, description: From the latch to the stop command.}
    TrackingFigures:
      type: object
      description: A tracking session's figures (docs/tracking.md); numbers that are not finite are null.
      required: [status, reached_end, planned_time_s]
      properties:
        status: {type: string, enum: [reached_end, stopped, estopped, timeout, diverged, error], description: How the session ended.}
        message: {type: string, description: One-line account.}
        robot_fault: {type: [string, "null"], description: "What stopped the session on the robot's side (status stopped): the robot's own fault or the path supervision's (docs/tracking.md); null if none."}
        optimisation_id: {type: string, description: The plan tracked.}
        reached_end: {type: boolean, description: Reached the end of the path.}
        traverse_time_s: {type: [number, "null"], description: Time to the end.}
        planned_time_s: {type: number, description: The plan's time.}
        pure_time_s: {type: [number, "null"], description: The unweighted optimum's time.}
        time_vs_planned: {type: [number, "null"], description: traverse / planned - 1.}
        time_vs_pure: {type: [number, "null"], description: traverse / pure - 1.}
        true_model_time_s:
          type: [number, "null"]
          description: time-optimal traverse time of the true (mismatched) robot of a session with disturbances (inertia, friction, payload), solved before the session starts; null without a mismatch or if that solve failed
        time_vs_true_model: {type: [number, "null"], description: traverse / true_model - 1.}
        settle_time_s: {type: [number, "null"], description: Time until at rest at the end.}
        end_speed: {type: number, description: Path speed when the end was reached.}
        tip_in_tool_m: {type: [array, "null"], items: {type: number}, minItems: 3, maxItems: 3, description: "The point measured, in the robot's tool frame (the identification probe's tip) [m]; null without Cartesian figures."}
        max_deviation_m: {type: [number, "null"], description: "Largest distance of the measured tip from the identified path (the polyline through the plan's samples' tips) [m]."}
        rms_deviation_m: {type: [number, "null"], description: "RMS of the same distance [m]."}
        spline_deviation_max_m: {type: [number, "null"], description: "Largest distance of the planned (spline) tip path from the identified path: the spline approximation's part [m]."}
        spline_deviation_rms_m: {type: [number, "null"], description: "RMS of the same distance [m]."}
        tracking_deviation_max_m: {type: [number, "null"], description: "Largest distance of the measured tip from the planned tip path: the tracking's part [m]."}
        tracking_deviation_rms_m: {type: [number, "null"], description: "RMS of the same distance [m]."}
        flange_deviation_max_m: {type: [number, "null"], description: "Largest distance of the measured flange from the planned flange path, for comparison [m]."}
        flange_deviation_rms_m: {type: [number, "null"], description: "RMS of the same distance [m]."}
        max_end_overshoot_m: {type: [number, "null"], description: Overshoot past the end.}
        ring_min_clearance_m: {type: [number, "null"], description: Smallest clearance in the ring.}
        saturation_fraction: {type: number, description: Share of periods with a saturated torque.}
        limit_fraction:
          type: number
          description: share of the periods before the end with a joint at its torque limit or the reference at a joint velocity limit
        planned_limit_fraction:
          type: number
          description: the plan's own share of time on a torque or velocity limit (derivative weighting lowers it on purpose)
        max_tracking_error_rad: {type: array, items: {type: number}, description: Largest joint error per joint.}
        lambda_min: {type: number, description: Lowest path-velocity scaling.}
        torque_violations: {type: integer, description: "Periods over a torque limit (velocity-reference mode: over the bound on u)."}
        control: {type: string, enum: [torque, velocity_reference], description: "What the session commanded (the plan's control signal)."}
        control_violations: {type: integer, description: "Periods whose commanded signal (torque or u) left its limits."}
        servo_saturated_steps: {type: integer, description: "Velocity-reference mode: 1 ms servo steps with a joint torque at its limit, summed over joints (0 in torque mode)."}
        max_torque_ratio: {type: number, description: Largest |tau| / limit.}
        max_velocity_ratio: {type: number, description: "Largest joint speed / its velocity limit, speeds as each period's mean from the measured positions (0 without velocity limits; above 1 a joint ran too fast)."}
        velocity_excess_periods: {type: integer, description: Periods in which some joint ran faster than its velocity limit (period means).}
        realtime_factor: {type: number, description: Robot time / wall time.}
        wall_time_s: {type: number, description: Wall time.}
        sim_time_s: {type: number, description: Robot time.}
        slowdown_summary: {type: string, description: The biggest losses in words.}
        time_lost_per_joint_s: {type: array, items: {type: number}, description: Time lost to each joint's limits.}
        slowdowns: {type: array, maxItems: 10, items: {$ref: "#/components/schemas/Slowdown"}, description: "Where time was lost, biggest first."}
        estop: {$ref: "#/components/schemas/TrackingEstop"}
        egm: {$ref: "#/components/schemas/EgmLinkFigures"}
    TrackingLinks:
      type: object
      description: Where the session's parts are; only those that can be followed now.
      required: [events]
      properties:
        log: {type: string, description: "The log (JSON; `.csv` for CSV); once the session has ended with one."}
        events: {type: string, description: Live telemetry.}
        stop: {type: string, description: "Controlled stop; while the session is queued or running."}
        speed_svg: {type: string, description: "Path speed figure (SVG); once the session has a log."}
        tcp_svg: {type: string, description: "TCP path figure (SVG); once the session has a log."}
        controls_svg: {type: string, description: "Torques figure (SVG); once the session has a log."}
        errors_svg: {type: string, description: "Joint errors figure (SVG); once the session has a log."}
        lambda_svg: {type: string, description: "λ figure (SVG); once the session has a log."}
    TrackingSession:
      type: object
      description: A tracking job's request and figures.
      required: [id, job, request, links]
      properties:
        id: {$ref: "#/components/schemas/Uuid"}
        job: {$ref: "#/components/schemas/Job"}
        request: {$ref: "#/components/schemas/TrackingRequest"}
        figures: {$ref: "#/components/schemas/TrackingFigures"}
        links: {$ref: "#/components/schemas/TrackingLinks"}
    NumberSeries:
      type: array
      description: One number per control period (null where not finite).
      items: {type: [number, "null"]}
    VectorSeries:
      type: array
      description: One vector per control period.
      items: {type: array, items: {type: number}}
    TrackingLog:
      type: object
      description: The per-period log (docs/formats.md), each member one entry per control period.
      required: [t, sigma, sigma_dot, sigma_ddot, sigma_ddot_min, sigma_ddot_max, lambda, q, q_ref, tau, deviation_m, tcp_m]
      properties:
        t: {$ref: "#/components/schemas/NumberSeries"}
        t_nominal: {$ref: "#/components/schemas/NumberSeries"}
        sigma: {$ref: "#/components/schemas/NumberSeries"}
        sigma_dot: {$ref: "#/components/schemas/NumberSeries"}
        sigma_ddot: {$ref: "#/components/schemas/NumberSeries"}
        sigma_ddot_min: {$ref: "#/components/schemas/NumberSeries"}
        sigma_ddot_max: {$ref: "#/components/schemas/NumberSeries"}
        lambda: {$ref: "#/components/schemas/NumberSeries"}
        command: {$ref: "#/components/schemas/NumberSeries"}
        x_ref: {$ref: "#/components/schemas/NumberSeries"}
        model_residual: {$ref: "#/components/schemas/NumberSeries"}
        deviation_m: {$ref: "#/components/schemas/NumberSeries"}
        q: {$ref: "#/components/schemas/VectorSeries"}
        q_ref: {$ref: "#/components/schemas/VectorSeries"}
        tau: {$ref: "#/components/schemas/VectorSeries"}
        tcp_m: {$ref: "#/components/schemas/VectorSeries"}
        at_limit: {$ref: "#/components/schemas/VectorSeries"}
    Telemetry:
      type: object
      description: One control period of a running session (SSE `telemetry`).
      required: [t_s, sigma, sigma_dot, sigma_ddot, bound_min, bound_max, lambda, q, q_ref, tau, deviation_m, tcp_m]
      properties:
        t_s: {type: number, description: Robot time.}
        sigma: {type: number, description: Path coordinate (0..1).}
        sigma_dot: {type: number, description: Its speed.}
        sigma_ddot: {type: number, description: Its acceleration.}
        bound_min: {type: [number, "null"], description: Lowest feasible sigma_ddot.}
        bound_max: {type: [number, "null"], description: Highest feasible sigma_ddot.}
        lambda: {type: number, description: Path-velocity scaling.}
        q: {type: array, items: {type: number}, description: Joint positions.}
        q_ref: {type: array, items: {type: number}, description: Reference joint positions.}
        tau: {type: array, items: {type: number}, description: Joint torques.}
        deviation_m: {type: [number, "null"], description: Tool distance from the path.}
        tcp_m: {type: array, items: {type: number}, minItems: 3, maxItems: 3, description: Tool position.}
    TrackingSnapshot:
      type: object
      description: The first event of a tracking stream (SSE `snapshot`).
      required: [job]
      properties:
        job: {$ref: "#/components/schemas/Job"}
        telemetry: {$ref: "#/components/schemas/Telemetry"}
    StreamEnd:
      type: object
      description: The last event of both streams (SSE `end`).
      required: [state]
      properties:
        state:
          description: The job's final state (or the state when the server began draining), `gone` if it was deleted.
          anyOf:
            - {$ref: "#/components/schemas/JobState"}
            - {type: string, enum: [gone]}
        figures: {$ref: "#/components/schemas/TrackingFigures"}
    JobStreamEvent:
      description: One event of a job's stream, parsed (`id`, `event`, `data` as JSON).
      oneOf:
        - type: object
          description: The job when the stream opens.
          required: [id, event, data]
          properties:
            id: {type: integer, minimum: 1, description: Increases by one per event.}
            event: {type: string, const: snapshot, description: First event.}
            data: {$ref: "#/components/schemas/Job"}
        - type: object
          description: The job after a change.
          required: [id, event, data]
          properties:
            id: {type: integer, minimum: 1, description: Increases by one per event.}
            event: {type: string, const: update, description: On every change.}
            data: {$ref: "#/components/schemas/Job"}
        - {$ref: "#/components/schemas/StreamEndEvent"}
    TrackingStreamEvent:
      description: One event of a tracking session's stream, parsed (`id`, `event`, `data` as JSON).
      oneOf:
        - type: object
          description: The job and the latest telemetry when the stream opens.
          required: [id, event, data]
          properties:
            id: {type: integer, minimum: 1, description: Increases by one per event.}
            event: {type: string, const: snapshot, description: First event.}
            data: {$ref: "#/components/schemas/TrackingSnapshot"}
        - type: object
          description: One control period.
          required: [id, event, data]
          properties:
            id: {type: integer, minimum: 1, description: Increases by one per event.}
            event: {type: string, const: telemetry, description: About 50 per second while the session runs.}
            data: {$ref: "#/components/schemas/Telemetry"}
        - {$ref: "#/components/schemas/StreamEndEvent"}
    StreamEndEvent:
      type: object
      description: The last event of both streams; the stream closes after it.
      required: [id, event, data]
      properties:
        id: {type: integer, minimum: 1, description: Increases by one per event.}
        event: {type: string, const: end, description: Last event.}
        data: {$ref: "#/components/schemas/StreamEnd"}
    RobotInfo:
      type: object
      description: The simulated robot.
      required: [robot, control_period_s, servo_period_s, sensor, simulation]
      properties:
        robot: {$ref: "#/components/schemas/RobotDescription"}
        control_period_s: {type: number, description: Controller period.}
        servo_period_s: {type: number, description: Servo (and physics) period.}
        sensor:
          type: object
          description: The force sensor.
          required: [model, sample_rate_hz]
          properties:
            model: {type: string, description: Sensor model.}
            sample_rate_hz: {type: number, description: Sample rate.}
        simulation: {type: string, description: The physics engine.}
    RobotSession:
      type: object
      description: The job using the robot.
      required: [id, kind, job]
      properties:
        id: {$ref: "#/components/schemas/Uuid"}
        kind: {type: string, enum: [identification, tracking], description: Its kind.}
        job: {type: string, description: The job's URL.}
    RobotOwner:
      type: object
      description: The node that owns the robot.
      required: [node, url, here]
      properties:
        node: {type: string, description: "The owner's node id (optrackd-...), new at every start."}
        url: {type: string, description: "Where the owner listens, as it bound at start-up."}
        here: {type: boolean, description: The node answering is the owner.}
    RobotTarget:
      type: object
      description: >-
        Which robot this node's sessions drive (its configuration, docs/egm.md §9): the embedded
        simulated IRB140, or a controller over ABB's Externally Guided Motion, optrackd listening
        for its messages on host:port (UDP).
      required: [kind]
      properties:
        kind: {type: string, enum: [embedded, egm], description: The embedded simulated robot or one over EGM.}
        host: {type: string, description: "(egm) The address optrackd listens on."}
        port: {type: integer, minimum: 1, maximum: 65535, description: "(egm) The UDP port the controller sends to."}
        max_missed: {type: integer, minimum: 0, description: "(egm) Missed feedback periods in a row held; one more stops the session."}
        slack_s: {type: number, description: "(egm) A period is missed when its feedback is this late [s]."}
        connect_timeout_s: {type: number, description: "(egm) How long a session waits for the controller's first message [s]."}
    EgmLinkFigures:
      type: object
      description: >-
        A tracking or identification session over EGM (docs/egm.md §3, §9, §10): the link's
        configuration and counters. Every
        speed reference is checked against the joint velocity limits before it is sent;
        `clipped_commands` counts those that were not within them (0 for a plan within its bounds).
      required: [host, port, received, accepted, sent, missed_periods, clipped_commands, max_command_ratio, fault]
      properties:
        host: {type: string, description: The address listened on.}
        port: {type: integer, description: The UDP port listened on.}
        max_missed: {type: integer, description: Missed periods in a row held.}
        slack_s: {type: number, description: "Feedback slack per period [s]."}
        connect_timeout_s: {type: number, description: "Wait for the first message [s]."}
        received: {type: integer, description: Datagrams read.}
        accepted: {type: integer, description: Fresh EgmRobot messages.}
        duplicates: {type: integer, description: Same sequence number as the last accepted.}
        stale: {type: integer, description: Older than the last accepted.}
        malformed: {type: integer, description: Not an EgmRobot with header and joints.}
        lost: {type: integer, description: Sequence numbers skipped.}
        superseded: {type: integer, description: Accepted but followed by a newer one already queued.}
        foreign: {type: integer, description: From another address than the controller's.}
        sent: {type: integer, description: EgmSensor datagrams sent.}
        send_failed: {type: integer, description: Sends the system refused.}
        missed_periods: {type: integer, description: Periods without feedback in time.}
        max_consecutive_missed: {type: integer, description: The longest run of them.}
        clipped_commands: {type: integer, description: Speed references beyond a velocity limit (clipped).}
        max_command_ratio: {type: number, description: "Largest |u| / velocity limit sent."}
        fault: {type: [string, "null"], description: "The robot's fault that stopped the session, or null."}
    RobotState:
      type: object
      description: The robot's mode and last joint state.
      required: [mode, estop_latched, session, q, qd, sim_time_s, robot]
      properties:
        mode: {type: string, enum: [idle, busy, estop], description: "busy: a session runs; estop: latched."}
        robot: {$ref: "#/components/schemas/RobotTarget"}
        estop_latched: {type: boolean, description: The e-stop is latched.}
        session:
          description: The running session, or null.
          oneOf:
            - {type: "null"}
            - {$ref: "#/components/schemas/RobotSession"}
        q: {type: array, items: {type: number}, description: Joint positions.}
        qd: {type: array, items: {type: number}, description: Joint speeds.}
        sim_time_s: {type: number, description: Robot time.}
        owner:
          description: >-
            The node that owns the robot and runs its sessions (`--robot-owner`), or null when
            none is running; `here` is true on that node. Absent from a server without storage.
          oneOf:
            - {type: "null"}
            - {$ref: "#/components/schemas/RobotOwner"}
        canceled_queued_jobs:
          type: [integer, "null"]
          description: "(`:estop` only) queued robot sessions the latch canceled: none may start after a reset. Null when the sweep, made once the latch is stored, was not made within the e-stop's wait for the database (0.3 s)."
        estop_stored:
          type: string
          enum: [database, local, none]
          description: "(`:estop` only) where this node keeps the latch: `database` (every node reads it), `local` (this node's latch file, fsync'd; the database retried until it takes it), `none` (in memory only: the latch file could not be written; answered 503 `estop_not_stored`)."
    JobKind:
      type: string
      description: What a job does.
      enum: [optimisation, identification, tracking]
    JobState:
      type: string
      description: "queued → running → succeeded | failed; a cancel: queued → canceled, running → canceling → canceled."
      enum: [queued, running, canceling, succeeded, failed, canceled]
    JobProgress:
      type: object
      description: How far a job is.
      required: [fraction, phase, iteration]
      properties:
        fraction: {type: number, minimum: 0, maximum: 1, description: 1 when succeeded.}
        phase: {type: string, description: "The kind's phase (solving; measure_load, search, settle, slide, retract; tracking) or the state."}
        iteration: {type: integer, minimum: 0, description: Iterations or control periods so far.}
    JobLinks:
      type: object
      description: Where the job's parts are.
      required: [self, resource, events]
      properties:
        self: {type: string, description: This job.}
        resource: {type: string, description: The kind's own view.}
        events: {type: string, description: Its progress events.}
        cancel: {type: string, description: Cancel it (only while not finished).}
        result: {type: string, description: Its result (only when succeeded).}
    JobBase:
      type: object
      description: What every job has.
      required: [id, kind, state, done, attempt, max_attempts, cancel_requested, progress, created_at, updated_at, started_at, finished_at, links]
      properties:
        id: {$ref: "#/components/schemas/Uuid"}
        kind: {$ref: "#/components/schemas/JobKind"}
        state: {$ref: "#/components/schemas/JobState"}
        done: {type: boolean, description: "In a final state (succeeded, failed, canceled)."}
        attempt: {type: integer, minimum: 0, description: Attempts started.}
        max_attempts: {type: integer, minimum: 1, description: Attempts allowed (infrastructure faults are retried).}
        cancel_requested: {type: boolean, description: A cancel was asked for.}
        progress: {$ref: "#/components/schemas/JobProgress"}
        created_at: {$ref: "#/components/schemas/Timestamp"}
        updated_at: {$ref: "#/components/schemas/Timestamp"}
        started_at: {type: [string, "null"], format: date-time, description: First start.}
        finished_at: {type: [string, "null"], format: date-time, description: When it finished.}
        path_id: {type: string, description: The path an optimisation uses.}
        error: {$ref: "#/components/schemas/Problem"}
        links: {$ref: "#/components/schemas/JobLinks"}
    OptimisationJob:
      description: An optimisation job.
      allOf:
        - {$ref: "#/components/schemas/JobBase"}
        - type: object
          properties:
            kind: {type: string, const: optimisation, description: This kind.}
            summary: {$ref: "#/components/schemas/OptimisationSummary"}
    IdentificationJob:
      description: An identification job.
      allOf:
        - {$ref: "#/components/schemas/JobBase"}
        - type: object
          properties:
            kind: {type: string, const: identification, description: This kind.}
            summary: {$ref: "#/components/schemas/IdentificationSummary"}
    TrackingJob:
      description: A tracking job.
      allOf:
        - {$ref: "#/components/schemas/JobBase"}
        - type: object
          properties:
            kind: {type: string, const: tracking, description: This kind.}
            summary: {$ref: "#/components/schemas/TrackingFigures"}
    Job:
      description: A job of any kind; `summary` (when there is one) is the kind's own.
      oneOf:
        - {$ref: "#/components/schemas/OptimisationJob"}
        - {$ref: "#/components/schemas/IdentificationJob"}
        - {$ref: "#/components/schemas/TrackingJob"}
      discriminator:
        propertyName: kind
        mapping:
          optimisation: "#/components/schemas/OptimisationJob"
          identification: "#/components/schemas/IdentificationJob"
          tracking: "#/components/schemas/TrackingJob"
    JobPage:
      type: object
      description: One page of jobs.
      required: [jobs, next_page_token]
      properties:
        jobs: {type: array, items: {$ref: "#/components/schemas/Job"}, description: In the order asked for (`order`).}
        next_page_token: {type: string, description: Empty on the last page.}
paths:
  /:
    get:
      operationId: getDashboard
      tags: [dashboard]
      summary: The dashboard page (paths, jobs live, plots, the pipeline's steps, the e-stop).
      security: []
      responses:
        "200":
          description: "The file (sent with `Cache-Control: no-cache`: revalidate with If-None-Match)."
          headers:
            ETag: {$ref: "#/components/headers/ETagRequired"}
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            text/html:
              schema: {type: string}
              example: "<!doctype html>"
        "304": {$ref: "#/components/responses/NotModified"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
  /ui/app.js:
    get:
      operationId: getDashboardScript
      tags: [dashboard]
      summary: The dashboard's script (an ES module).
      security: []
      responses:
        "200":
          description: "The file (sent with `Cache-Control: no-cache`: revalidate with If-None-Match)."
          headers:
            ETag: {$ref: "#/components/headers/ETagRequired"}
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            text/javascript:
              schema: {type: string}
              example: "// optrack dashboard"
        "304": {$ref: "#/components/responses/NotModified"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
  /ui/app.css:
    get:
      operationId: getDashboardStyle
      tags: [dashboard]
      summary: The dashboard's style sheet.
      security: []
      responses:
        "200":
          description: "The file (sent with `Cache-Control: no-cache`: revalidate with If-None-Match)."
          headers:
            ETag: {$ref: "#/components/headers/ETagRequired"}
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            text/css:
              schema: {type: string}
              example: "body { margin: 0; }"
        "304": {$ref: "#/components/responses/NotModified"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
  /livez:
    get:
      operationId: getLiveness
      tags: [health]
      summary: The process is alive.
      security: []
      responses:
        "200":
          description: Alive.
          headers:
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Liveness"}
              example: {status: alive}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
  /readyz:
    get:
      operationId: getReadiness
      tags: [health]
      summary: Database open and migrated, workers running, not draining.
      security: []
      responses:
        "200":
          description: Ready.
          headers:
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Readiness"}
              example: {status: ready}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "503":
          description: Not ready (starting, the database failing, or draining before a stop).
          headers:
            Retry-After: {$ref: "#/components/headers/RetryAfterRequired"}
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Readiness"}
              example: {status: draining}
  /metrics:
    get:
      operationId: getMetrics
      tags: [health]
      summary: Prometheus text exposition (requests, latencies, jobs by state, run times).
      security: []
      responses:
        "200":
          description: Metrics in the Prometheus text format 0.0.4.
          headers:
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            text/plain:
              schema: {type: string}
              example: |
                # HELP optrack_jobs Jobs by state.
                # TYPE optrack_jobs gauge
                optrack_jobs{state="queued"} 0
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/openapi.yaml:
    get:
      operationId: getOpenApiDocument
      tags: [health]
      summary: This document.
      responses:
        "200":
          description: The OpenAPI document, as served by this build.
          headers:
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/yaml:
              schema: {type: string}
              example: "openapi: 3.1.0\n"
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
  /v1/paths:
    post:
      operationId: createPath
      tags: [paths]
      summary: Store a joint path (JSON or CSV).
      parameters:
        - {$ref: "#/components/parameters/IdempotencyKey"}
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/PathSamples"}
            example: {name: arc, q: [[0, 0], [0.1, 0.2], [0.2, 0.3], [0.3, 0.5]]}
          text/csv:
            schema:
              type: string
              description: >-
                Header `t,q1,...,qn` (time stamps), `s,q1,...` (path coordinate) or `q1,...`,
                then one row per sample of exactly as many finite decimal numbers as the header
                has columns (no hex, `inf` or `nan`; a cell that is not is 422
                `validation_failed` at `/line/<n>`, naming the column; a row or header ending in
                a comma, an empty last field, likewise); 1 to 12 joint columns, at least 4 rows;
                a path that does not move (below) is refused at `/`.
            example: "t,q1,q2\n0,0,0\n0.1,0.1,0.2\n0.2,0.3,0.3\n0.3,0.4,0.5\n"
      responses:
        "201":
          description: Stored; the body is the path's metadata.
          headers:
            Location: {$ref: "#/components/headers/LocationRequired"}
            ETag: {$ref: "#/components/headers/ETagRequired"}
            Idempotent-Replayed: {$ref: "#/components/headers/IdempotentReplayed"}
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Path"}
              examples:
                path: {$ref: "#/components/examples/Path"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "409": {$ref: "#/components/responses/Conflict"}
        "413": {$ref: "#/components/responses/TooLarge"}
        "415": {$ref: "#/components/responses/UnsupportedMediaType"}
        "422": {$ref: "#/components/responses/Invalid"}
        "507": {$ref: "#/components/responses/StorageFull"}
        "5XX": {$ref: "#/components/responses/ServerError"}
    get:
      operationId: listPaths
      tags: [paths]
      summary: List stored paths (oldest first, or newest first with `order=newest`).
      parameters:
        - {$ref: "#/components/parameters/PageSize"}
        - {$ref: "#/components/parameters/PageToken"}
        - {$ref: "#/components/parameters/Order"}
      responses:
        "200":
          description: One page.
          headers:
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/PathPage"}
              example:
                paths: [*Path]
                next_page_token: ""
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/paths/{id}:
    parameters:
      - {$ref: "#/components/parameters/Id"}
    get:
      operationId: getPath
      tags: [paths]
      summary: Path metadata (and its samples with ?include=samples).
      parameters:
        - name: include
          in: query
          description: "`samples` adds the samples to the metadata; any other value is 400 `invalid_include`."
          schema: {type: string, enum: [samples]}
        - {$ref: "#/components/parameters/IfNoneMatch"}
      responses:
        "200":
          description: The path.
          headers:
            ETag: {$ref: "#/components/headers/ETagRequired"}
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Path"}
              examples:
                path: {$ref: "#/components/examples/Path"}
        "304": {$ref: "#/components/responses/NotModified"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "5XX": {$ref: "#/components/responses/ServerError"}
    delete:
      operationId: deletePath
      tags: [paths]
      summary: Delete a path (409 while a queued or running job uses it).
      parameters:
        - name: If-Match
          in: header
          description: Delete only if the path's ETag is this one (412 `precondition_failed` otherwise).
          schema: {type: string}
          example: '"d566888097de7205"'
      responses:
        "204":
          description: Deleted.
          headers:
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "409": {$ref: "#/components/responses/Conflict"}
        "412": {$ref: "#/components/responses/PreconditionFailed"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/paths/{id}/samples:
    parameters:
      - {$ref: "#/components/parameters/Id"}
    get:
      operationId: getPathSamples
      tags: [paths]
      summary: The path's samples as JSON (CSV at /samples.csv).
      parameters:
        - {$ref: "#/components/parameters/FormatJson"}
        - {$ref: "#/components/parameters/IfNoneMatch"}
      responses:
        "200":
          description: Samples.
          headers:
            ETag: {$ref: "#/components/headers/ETagRequired"}
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/PathSamples"}
              example: {name: arc, source: upload, q: [[0, 0], [0.1, 0.2], [0.2, 0.3], [0.3, 0.5]]}
        "304": {$ref: "#/components/responses/NotModified"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/paths/{id}/samples.csv:
    parameters:
      - {$ref: "#/components/parameters/Id"}
    get:
      operationId: getPathSamplesCsv
      tags: [paths]
      summary: The path's samples as CSV.
      parameters:
        - {$ref: "#/components/parameters/FormatCsv"}
        - {$ref: "#/components/parameters/IfNoneMatch"}
      responses:
        "200":
          description: "Samples: a header `t,q1,...`, `s,q1,...` or `q1,...` and one row per sample."
          headers:
            ETag: {$ref: "#/components/headers/ETagRequired"}
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            text/csv:
              schema: {type: string}
              example: "q1,q2\n0,0\n0.1,0.2\n0.2,0.3\n0.3,0.5\n"
        "304": {$ref: "#/components/responses/NotModified"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/optimisations:
    post:
      operationId: createOptimisation
      tags: [optimisations]
      summary: Submit a time-optimal optimisation job.
      description: |
        The body has the field names of the problem file (docs/formats.md §2) with either
        `path_id` (a stored path) or the samples inline (`q`, optional `s`/`t`), never both,
        so a problem file is itself a valid body. Without `model` and `limits` the built-in
        IRB140 and its own limits are used.
      parameters:
        - {$ref: "#/components/parameters/IdempotencyKey"}
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/OptimisationRequest"}
            examples:
              storedPath:
                summary: A stored path on the built-in IRB140 with derivative weighting
                value: {path_id: c3cf7f4c-8a08-42c2-98af-2fd35d1b44c9, options: {derivative_weight: 1.0e-8}}
              inline:
                summary: Inline samples with a constant model and torque limits
                value:
                  q: [[0, 0], [0.1, 0.2], [0.2, 0.3], [0.3, 0.5]]
                  model: {inertia: [[1, 0], [0, 0.5]], viscous: null}
                  limits: {torque_min: [-2, -1], torque_max: [2, 1.5]}
      responses:
        "202":
          description: Accepted; the body is the job.
          headers:
            Location: {$ref: "#/components/headers/LocationRequired"}
            Retry-After: {$ref: "#/components/headers/RetryAfterRequired"}
            Idempotent-Replayed: {$ref: "#/components/headers/IdempotentReplayed"}
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
              examples:
                queuedOptimisationJob: {$ref: "#/components/examples/QueuedOptimisationJob"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "409": {$ref: "#/components/responses/Conflict"}
        "413": {$ref: "#/components/responses/TooLarge"}
        "415": {$ref: "#/components/responses/UnsupportedMediaType"}
        "422": {$ref: "#/components/responses/Invalid"}
        "503": {$ref: "#/components/responses/Unavailable"}
        "507": {$ref: "#/components/responses/StorageFull"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/optimisations/{id}:
    parameters:
      - {$ref: "#/components/parameters/Id"}
    get:
      operationId: getOptimisation
      tags: [optimisations]
      summary: The request and, when done, the result summary.
      responses:
        "200":
          description: The optimisation.
          headers:
            Retry-After: {$ref: "#/components/headers/RetryAfterWhileRunning"}
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Optimisation"}
              example:
                id: f839592b-80ec-4cee-bf3f-fa352b10d088
                request: {path_id: c3cf7f4c-8a08-42c2-98af-2fd35d1b44c9, options: {derivative_weight: 1.0e-8}}
                job: *SucceededOptimisationJob
                result: *OptimisationSummary
                links:
                  job: /v1/jobs/f839592b-80ec-4cee-bf3f-fa352b10d088
                  profile: /v1/optimisations/f839592b-80ec-4cee-bf3f-fa352b10d088/profile
                  trajectory: /v1/optimisations/f839592b-80ec-4cee-bf3f-fa352b10d088/trajectory
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/optimisations/{id}/profile:
    parameters:
      - {$ref: "#/components/parameters/Id"}
      - {$ref: "#/components/parameters/FormatJson"}
    get:
      operationId: getOptimisationProfile
      tags: [optimisations]
      summary: The s-domain profile as JSON (CSV at /profile.csv).
      responses:
        "200":
          description: Profile.
          headers:
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Profile"}
              example:
                representation: linear_sddot
                s: [0, 0.5, 1]
                x: [0, 1.2, 0]
                sdot: [0, 1.0954, 0]
                sddot: [2.4, 0, -2.4]
                t: [0, 0.4564, 0.9129]
                tau: [[1.2, 0.3], [0.1, 0.05], [-1.2, -0.3]]
                active: [{kind: torque, joint: 0}, null, {kind: torque, joint: 0}]
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "409": {$ref: "#/components/responses/ResultNotReady"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/optimisations/{id}/profile.csv:
    parameters:
      - {$ref: "#/components/parameters/Id"}
      - {$ref: "#/components/parameters/FormatCsv"}
    get:
      operationId: getOptimisationProfileCsv
      tags: [optimisations]
      summary: The s-domain profile as CSV.
      responses:
        "200":
          description: "Profile: `s,x,sdot,sddot,t,tau1..n,active_kind,active_joint` (with `u1..n` after the torques for a velocity-reference problem), one row per node."
          headers:
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            text/csv:
              schema: {type: string}
              example: "s,x,sdot,sddot,t,tau1,tau2,active_kind,active_joint\n0,0,0,2.4,0,1.2,0.3,torque,1\n"
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "409": {$ref: "#/components/responses/ResultNotReady"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/optimisations/{id}/trajectory:
    parameters:
      - {$ref: "#/components/parameters/Id"}
      - {$ref: "#/components/parameters/FormatJson"}
      - {$ref: "#/components/parameters/Dt"}
    get:
      operationId: getOptimisationTrajectory
      tags: [optimisations]
      summary: The time-sampled trajectory as JSON (CSV at /trajectory.csv).
      responses:
        "200":
          description: Trajectory (streamed in chunks).
          headers:
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Trajectory"}
              example:
                dt: 0.1
                t: [0, 0.1]
                q: [[-0.7, 0.19], [-0.69, 0.2]]
                qd: [[0, 0], [0.21, 0.1]]
                qdd: [[2.1, 1.0], [0.3, 0.2]]
                tau: [[12.0, -3.1], [11.2, -2.8]]
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "409": {$ref: "#/components/responses/ResultNotReady"}
        "422": {$ref: "#/components/responses/TooManySamples"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/optimisations/{id}/trajectory.csv:
    parameters:
      - {$ref: "#/components/parameters/Id"}
      - {$ref: "#/components/parameters/FormatCsv"}
      - {$ref: "#/components/parameters/Dt"}
    get:
      operationId: getOptimisationTrajectoryCsv
      tags: [optimisations]
      summary: The time-sampled trajectory as CSV.
      responses:
        "200":
          description: "Trajectory: `t,q1..n,qd1..n,qdd1..n,tau1..n`, one row per sample (streamed)."
          headers:
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            text/csv:
              schema: {type: string}
              example: "t,q1,q2,qd1,qd2,qdd1,qdd2,tau1,tau2\n0,-0.7,0.19,0,0,2.1,1,12,-3.1\n"
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "409": {$ref: "#/components/responses/ResultNotReady"}
        "422": {$ref: "#/components/responses/TooManySamples"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/optimisations/{id}/profile.svg:
    parameters:
      - {$ref: "#/components/parameters/Id"}
      - {$ref: "#/components/parameters/FormatSvg"}
    get:
      operationId: getOptimisationProfileSvg
      tags: [optimisations]
      summary: "The speed profile as an SVG figure (paper Fig. 7)."
      description: "Two panels over s: the path speed ṡ with the maximum velocity curve (the largest ṡ the limits allow at each s, dashed) and s̈; with derivative weighting also the pure time-optimal profile. 409 `result_not_ready` until the optimisation has succeeded."
      responses:
        "200": {$ref: "#/components/responses/SvgFigure"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "409": {$ref: "#/components/responses/ResultNotReady"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/optimisations/{id}/limits.svg:
    parameters:
      - {$ref: "#/components/parameters/Id"}
      - {$ref: "#/components/parameters/FormatSvg"}
    get:
      operationId: getOptimisationLimitsSvg
      tags: [optimisations]
      summary: "The joint signals against their limits as an SVG figure."
      description: "One panel per joint and limit kind over s: torques (with a torque model), joint velocities f′(s)ṡ and accelerations f″(s)ṡ² + f′(s)s̈ (for the limits the problem has; without a model, velocities and accelerations), each with its limits dashed. 409 `result_not_ready` until the optimisation has succeeded."
      responses:
        "200": {$ref: "#/components/responses/SvgFigure"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "409": {$ref: "#/components/responses/ResultNotReady"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/robot:
    get:
      operationId: getRobot
      tags: [robot]
      summary: The simulated robot (description, limits, model parameters, sensor, rates).
      responses:
        "200":
          description: The robot.
          headers:
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/RobotInfo"}
              example:
                robot:
                  name: pendulum
                  gravity_m_s2: [0, 0, -9.81]
                  joints:
                    - name: joint_1
                      axis: [0, 1, 0]
                      origin_xyz_m: [0, 0, 0]
                      origin_rpy_rad: [0, 0, 0]
                      limits: {lower_rad: -3.14, upper_rad: 3.14, velocity_rad_s: 3.49, torque_min_N_m: -250, torque_max_N_m: 250}
                      friction: {coulomb_N_m: 6.3, viscous_N_m_s_rad: 3.1}
                      armature_kg_m2: 1
                      link: {mass_kg: 34.56, com_m: [0.0281, 0.0438, 0.2634], inertia_kg_m2: [[0.5087, -0.0014, -0.0524], [-0.0014, 0.4612, -0.0688], [-0.0524, -0.0688, 0.4567]]}
                  tool: {origin_xyz_m: [0, 0, 0], origin_rpy_rad: [0, 1.5707963267948966, 0]}
                control_period_s: 0.004
                servo_period_s: 0.001
                sensor: {model: JR3 100M40A, sample_rate_hz: 250}
                simulation: Bullet 3.24 btMultiBody, double precision
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
  /v1/robot/state:
    get:
      operationId: getRobotState
      tags: [robot]
      summary: "idle | busy (a session) | estop (latched), and the last joint state."
      responses:
        "200":
          description: The state.
          headers:
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/RobotState"}
              examples:
                robotStateBusy: {$ref: "#/components/examples/RobotStateBusy"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
  /v1/robot/state:estop:
    post:
      operationId: latchEstop
      tags: [robot]
      summary: Stop any running session within one control period; latched until reset.
      description: >-
        Latches whatever the request carries: no body, any content type, malformed JSON, any
        Accept (the body is not even read). Queued robot sessions are canceled; while latched,
        new ones are refused with 409 `estop_latched`. Any node takes it: the latch is set in
        memory at once, written to the node's latch file (fsync'd), and stored in the database,
        and every node, the robot's owner first of all, latches when notified. The answer waits
        at most 0.3 s for the database and says where the latch is kept (`estop_stored`): 200
        when it is in the database, or (on the node that owns the robot) in the latch file, the
        database retried until it takes it; 503 `estop_not_stored`, with the same members,
        on a node that does not own the robot while the database has not taken it (the owner
        may not have it: e-stop on the owner), and on any node whose latch file could not be
        written either. It needs no API token, nor does a wrong one stop it (its reset needs the
        token).
      security: []
      requestBody:
        required: false
        description: Anything (or nothing); it is not read.
        content:
          "*/*":
            schema: {description: Any body of any media type; ignored.}
            example: {}
      responses:
        "200":
          description: Latched; the body is the state.
          headers:
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/RobotState"}
              example:
                mode: estop
                estop_latched: true
                session: null
                q: [0.40, 0.10, 0.31, 0.0, 1.16, 2.94]
                qd: [0, 0, 0, 0, 0, 0]
                sim_time_s: 0.324
                robot: {kind: embedded}
                estop_stored: database
                canceled_queued_jobs: 0
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/robot/state:reset:
    post:
      operationId: resetEstop
      tags: [robot]
      summary: Clear a latched e-stop (never restarts motion).
      requestBody:
        required: false
        content:
          application/json:
            schema: {$ref: "#/components/schemas/EmptyObject"}
            example: {}
      responses:
        "200":
          description: Cleared; the body is the state.
          headers:
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/RobotState"}
              examples:
                robotStateIdle: {$ref: "#/components/examples/RobotStateIdle"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "409": {$ref: "#/components/responses/Conflict"}
        "413": {$ref: "#/components/responses/TooLarge"}
        "415": {$ref: "#/components/responses/UnsupportedMediaType"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/identifications:
    post:
      operationId: createIdentification
      tags: [identifications]
      summary: Identify a path by contact-force control along a bar (a job on the robot).
      parameters:
        - {$ref: "#/components/parameters/IdempotencyKey"}
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/IdentificationRequest"}
            example: {bar: "preset:paper", force_N: 10, speed_m_s: 0.02, seed: 1}
      responses:
        "202":
          description: Accepted; the body is the job.
          headers:
            Location: {$ref: "#/components/headers/LocationRequired"}
            Retry-After: {$ref: "#/components/headers/RetryAfterRequired"}
            Idempotent-Replayed: {$ref: "#/components/headers/IdempotentReplayed"}
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
              examples:
                queuedIdentificationJob: {$ref: "#/components/examples/QueuedIdentificationJob"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "409": {$ref: "#/components/responses/Conflict"}
        "413": {$ref: "#/components/responses/TooLarge"}
        "415": {$ref: "#/components/responses/UnsupportedMediaType"}
        "422": {$ref: "#/components/responses/Invalid"}
        "503": {$ref: "#/components/responses/Unavailable"}
        "507": {$ref: "#/components/responses/StorageFull"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/identifications/{id}:
    parameters:
      - {$ref: "#/components/parameters/Id"}
    get:
      operationId: getIdentification
      tags: [identifications]
      summary: Request, figures against the true bar, and the identified path's link.
      responses:
        "200":
          description: The identification.
          headers:
            Retry-After: {$ref: "#/components/headers/RetryAfterWhileRunning"}
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Identification"}
              example:
                id: c3cf7f4c-8a08-42c2-98af-2fd35d1b44c9
                request: {bar: "preset:paper", force_N: 10, speed_m_s: 0.02, seed: 1}
                job: *SucceededIdentificationJob
                result: *IdentificationSummary
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/identifications/{id}/path.svg:
    parameters:
      - {$ref: "#/components/parameters/Id"}
      - {$ref: "#/components/parameters/FormatSvg"}
    get:
      operationId: getIdentificationPathSvg
      tags: [identifications]
      summary: "The identified path against the bar as an SVG figure (paper Fig. 6)."
      description: "The identified TCP path in the horizontal plane [mm] against the true bar (axis, surface, and the TCP reference line at bar + stick radius), the measured planar force directions along the slide (arrows), and the lateral deviation over the bar's arc length. 409 `result_not_ready` unless the identification completed (only then is there a path)."
      responses:
        "200": {$ref: "#/components/responses/SvgFigure"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "409": {$ref: "#/components/responses/ResultNotReady"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/tracking-sessions:
    post:
      operationId: createTrackingSession
      tags: [tracking]
      summary: Track a succeeded optimisation's plan with PVC on the simulated robot (a job).
      parameters:
        - {$ref: "#/components/parameters/IdempotencyKey"}
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/TrackingRequest"}
            example: {optimisation_id: f839592b-80ec-4cee-bf3f-fa352b10d088, pace: fast}
      responses:
        "202":
          description: Accepted; the body is the job.
          headers:
            Location: {$ref: "#/components/headers/LocationRequired"}
            Retry-After: {$ref: "#/components/headers/RetryAfterRequired"}
            Idempotent-Replayed: {$ref: "#/components/headers/IdempotentReplayed"}
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
              examples:
                queuedTrackingJob: {$ref: "#/components/examples/QueuedTrackingJob"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "409": {$ref: "#/components/responses/Conflict"}
        "413": {$ref: "#/components/responses/TooLarge"}
        "415": {$ref: "#/components/responses/UnsupportedMediaType"}
        "422": {$ref: "#/components/responses/Invalid"}
        "503": {$ref: "#/components/responses/Unavailable"}
        "507": {$ref: "#/components/responses/StorageFull"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/tracking-sessions/{id}:
    parameters:
      - {$ref: "#/components/parameters/Id"}
    get:
      operationId: getTrackingSession
      tags: [tracking]
      summary: "Figures: traverse time vs plan, path deviation, ring clearance, saturation, lambda min."
      responses:
        "200":
          description: The session.
          headers:
            Retry-After: {$ref: "#/components/headers/RetryAfterWhileRunning"}
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/TrackingSession"}
              example:
                id: c441e3ed-29b8-41c5-abe7-323f590b5162
                request: {optimisation_id: f839592b-80ec-4cee-bf3f-fa352b10d088, pace: fast}
                job: *SucceededTrackingJob
                figures: *TrackingFigures
                links:
                  log: /v1/tracking-sessions/c441e3ed-29b8-41c5-abe7-323f590b5162/log
                  events: /v1/tracking-sessions/c441e3ed-29b8-41c5-abe7-323f590b5162/events
                  stop: /v1/tracking-sessions/c441e3ed-29b8-41c5-abe7-323f590b5162:stop
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/tracking-sessions/{id}/log:
    parameters:
      - {$ref: "#/components/parameters/Id"}
      - {$ref: "#/components/parameters/FormatJson"}
    get:
      operationId: getTrackingLog
      tags: [tracking]
      summary: The per-period log as JSON (CSV at /log.csv).
      responses:
        "200":
          description: The log, one array entry per control period.
          headers:
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/TrackingLog"}
              examples:
                trackingLog: {$ref: "#/components/examples/TrackingLog"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "409": {$ref: "#/components/responses/ResultNotReady"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/tracking-sessions/{id}/log.csv:
    parameters:
      - {$ref: "#/components/parameters/Id"}
      - {$ref: "#/components/parameters/FormatCsv"}
    get:
      operationId: getTrackingLogCsv
      tags: [tracking]
      summary: The per-period log as CSV.
      responses:
        "200":
          description: The log, one row per control period (columns in docs/formats.md).
          headers:
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            text/csv:
              schema: {type: string}
              example: "t,sigma,sigma_dot,sigma_ddot,sigma_ddot_min,sigma_ddot_max,lambda\n0,0,0,94.1,0,212.7,1\n"
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "409": {$ref: "#/components/responses/ResultNotReady"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/tracking-sessions/{id}/speed.svg:
    parameters:
      - {$ref: "#/components/parameters/Id"}
      - {$ref: "#/components/parameters/FormatSvg"}
    get:
      operationId: getTrackingSpeedSvg
      tags: [tracking]
      summary: "Planned and tracked path speed as an SVG figure (paper Fig. 7 form)."
      description: "σ̇ and σ̈ of the session against σ with the plan's ṡ and s̈, and the σ̈ bounds the controller used. Drawn from the stored log: any finished session that moved has one (also one stopped, e-stopped or aborted by its watchdog); 409 `result_not_ready` while it runs or when it has no log."
      responses:
        "200": {$ref: "#/components/responses/SvgFigure"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "409": {$ref: "#/components/responses/ResultNotReady"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/tracking-sessions/{id}/tcp.svg:
    parameters:
      - {$ref: "#/components/parameters/Id"}
      - {$ref: "#/components/parameters/FormatSvg"}
    get:
      operationId: getTrackingTcpSvg
      tags: [tracking]
      summary: "Planned and tracked TCP path as an SVG figure (paper Fig. 8)."
      description: "The TCP in the horizontal plane [mm], planned (the plan's path through the robot's kinematics) and measured, and the TCP deviation from the planned path over σ [mm]. Drawn from the stored log: any finished session that moved has one (also one stopped, e-stopped or aborted by its watchdog); 409 `result_not_ready` while it runs or when it has no log."
      responses:
        "200": {$ref: "#/components/responses/SvgFigure"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "409": {$ref: "#/components/responses/ResultNotReady"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/tracking-sessions/{id}/controls.svg:
    parameters:
      - {$ref: "#/components/parameters/Id"}
      - {$ref: "#/components/parameters/FormatSvg"}
    get:
      operationId: getTrackingControlsSvg
      tags: [tracking]
      summary: "Commanded torques against their limits as an SVG figure (paper Fig. 9)."
      description: "One panel per joint over σ: the commanded torque, the plan's torque and the torque limits. Drawn from the stored log: any finished session that moved has one (also one stopped, e-stopped or aborted by its watchdog); 409 `result_not_ready` while it runs or when it has no log."
      responses:
        "200": {$ref: "#/components/responses/SvgFigure"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "409": {$ref: "#/components/responses/ResultNotReady"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/tracking-sessions/{id}/errors.svg:
    parameters:
      - {$ref: "#/components/parameters/Id"}
      - {$ref: "#/components/parameters/FormatSvg"}
    get:
      operationId: getTrackingErrorsSvg
      tags: [tracking]
      summary: "Joint tracking errors as an SVG figure (paper Fig. 10)."
      description: "One panel per joint over time: q − q_ref [mrad]. Drawn from the stored log: any finished session that moved has one (also one stopped, e-stopped or aborted by its watchdog); 409 `result_not_ready` while it runs or when it has no log."
      responses:
        "200": {$ref: "#/components/responses/SvgFigure"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "409": {$ref: "#/components/responses/ResultNotReady"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/tracking-sessions/{id}/lambda.svg:
    parameters:
      - {$ref: "#/components/parameters/Id"}
      - {$ref: "#/components/parameters/FormatSvg"}
    get:
      operationId: getTrackingLambdaSvg
      tags: [tracking]
      summary: "The path-velocity scaling λ as an SVG figure."
      description: "λ over time with its floor `pvc.lambda_min`. Drawn from the stored log: any finished session that moved has one (also one stopped, e-stopped or aborted by its watchdog); 409 `result_not_ready` while it runs or when it has no log."
      responses:
        "200": {$ref: "#/components/responses/SvgFigure"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "409": {$ref: "#/components/responses/ResultNotReady"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/tracking-sessions/{id}/events:
    parameters:
      - {$ref: "#/components/parameters/Id"}
    get:
      operationId: streamTrackingEvents
      tags: [tracking]
      summary: "Live telemetry (SSE, about 50 Hz): a snapshot, telemetry events, then end with the figures."
      description: |
        Server-Sent Events (`id:` increasing from 1, `event:`, one `data:` line of JSON):

        | event | data | when |
        | --- | --- | --- |
        | `snapshot` | `TrackingSnapshot`: the job and the latest telemetry sample, if any | first |
        | `telemetry` | `Telemetry`: one control period | while the session runs |
        | `end` | `StreamEnd`: the final state and the figures | last; the stream closes |

        The schema's `contentSchema` (`TrackingStreamEvent`) types each event with its payload.
      responses:
        "200":
          description: Event stream.
          headers:
            Cache-Control: {$ref: "#/components/headers/CacheControlNoStore"}
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            text/event-stream:
              schema:
                type: string
                description: "SSE frames (`id:`, `event:`, one `data:` line of JSON); contentSchema gives them parsed, in order."
                contentMediaType: text/event-stream
                contentSchema:
                  type: array
                  description: The stream's events in order, as an EventSource client parses them.
                  items: {$ref: "#/components/schemas/TrackingStreamEvent"}
              example: |
                id: 1
                event: snapshot
                data: {"job":{"id":"c441e3ed-29b8-41c5-abe7-323f590b5162","kind":"tracking","state":"running"}}

                id: 2
                event: telemetry
                data: {"t_s":0.0,"sigma":0.0,"sigma_dot":0.0,"sigma_ddot":94.1,"bound_min":0.0,"bound_max":212.7,"lambda":1.0,"q":[-0.49,0.1,0.31,0.0,1.16,3.02],"q_ref":[-0.49,0.1,0.31,0.0,1.16,3.02],"tau":[110.6,-49.8,-12.6,-0.6,-0.1,-0.3],"deviation_m":0.0,"tcp_m":[0.40,-0.21,0.49]}

                id: 3
                event: end
                data: {"state":"succeeded","figures":{"status":"reached_end","reached_end":true}}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "503": {$ref: "#/components/responses/Unavailable"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/tracking-sessions/{id}:stop:
    parameters:
      - {$ref: "#/components/parameters/Id"}
    post:
      operationId: stopTrackingSession
      tags: [tracking]
      summary: Controlled stop along the path (a queued session is canceled).
      requestBody:
        required: false
        content:
          application/json:
            schema: {$ref: "#/components/schemas/EmptyObject"}
            example: {}
      responses:
        "202":
          description: Stop requested; the body is the job.
          headers:
            Location: {$ref: "#/components/headers/LocationRequired"}
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
              examples:
                runningTrackingJob: {$ref: "#/components/examples/RunningTrackingJob"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "409": {$ref: "#/components/responses/Conflict"}
        "413": {$ref: "#/components/responses/TooLarge"}
        "415": {$ref: "#/components/responses/UnsupportedMediaType"}
        "507": {$ref: "#/components/responses/StorageFull"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/jobs:
    get:
      operationId: listJobs
      tags: [jobs]
      summary: All jobs (oldest first, or newest first with `order=newest`), filtered by kind and state.
      parameters:
        - name: kind
          in: query
          description: Only jobs of this kind (any other value is 400 `invalid_filter`).
          schema: {$ref: "#/components/schemas/JobKind"}
        - name: state
          in: query
          description: Only jobs in this state (any other value is 400 `invalid_filter`).
          schema: {$ref: "#/components/schemas/JobState"}
        - {$ref: "#/components/parameters/PageSize"}
        - {$ref: "#/components/parameters/PageToken"}
        - {$ref: "#/components/parameters/Order"}
      responses:
        "200":
          description: One page.
          headers:
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/JobPage"}
              example:
                jobs: [*SucceededOptimisationJob]
                next_page_token: c12
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/jobs/{id}:
    parameters:
      - {$ref: "#/components/parameters/Id"}
    get:
      operationId: getJob
      tags: [jobs]
      summary: The generic job view (a long poll with ?wait).
      parameters:
        - name: wait
          in: query
          description: >-
            Long-poll up to this many seconds for the job to finish (values above the server's
            limit, 30 by default, are coerced to it); a negative or non-number is 400 `invalid_wait`.
          schema: {type: number, minimum: 0}
          example: 30
      responses:
        "200":
          description: The job.
          headers:
            Retry-After: {$ref: "#/components/headers/RetryAfterWhileRunning"}
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
              examples:
                optimisation: {$ref: "#/components/examples/SucceededOptimisationJob"}
                identification: {$ref: "#/components/examples/SucceededIdentificationJob"}
                tracking: {$ref: "#/components/examples/SucceededTrackingJob"}
                failed: {$ref: "#/components/examples/FailedOptimisationJob"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/jobs/{id}:cancel:
    parameters:
      - {$ref: "#/components/parameters/Id"}
    post:
      operationId: cancelJob
      tags: [jobs]
      summary: Cancel (queued → canceled at once; running → canceling → canceled).
      requestBody:
        required: false
        content:
          application/json:
            schema: {$ref: "#/components/schemas/EmptyObject"}
            example: {}
      responses:
        "202":
          description: Cancellation accepted; the body is the job.
          headers:
            Location: {$ref: "#/components/headers/LocationRequired"}
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
              examples:
                cancelingOptimisationJob: {$ref: "#/components/examples/CancelingOptimisationJob"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "409": {$ref: "#/components/responses/Conflict"}
        "413": {$ref: "#/components/responses/TooLarge"}
        "415": {$ref: "#/components/responses/UnsupportedMediaType"}
        "507": {$ref: "#/components/responses/StorageFull"}
        "5XX": {$ref: "#/components/responses/ServerError"}
  /v1/jobs/{id}/events:
    parameters:
      - {$ref: "#/components/parameters/Id"}
    get:
      operationId: streamJobEvents
      tags: [jobs]
      summary: "Server-Sent Events: a snapshot of the job, an update per change, then end."
      description: |
        Server-Sent Events (`id:` increasing from 1, `event:`, one `data:` line of JSON), and a
        `: keep-alive` comment about every 15 s without a change:

        | event | data | when |
        | --- | --- | --- |
        | `snapshot` | `Job` | first |
        | `update` | `Job` | on every change of state or progress |
        | `end` | `StreamEnd` (`state`; `gone` if the job was deleted) | last; the stream closes |

        The tracking stream (`/v1/tracking-sessions/{id}/events`) ends with the same `end`. The
        schema's `contentSchema` (`JobStreamEvent`) types each event with its payload.
      responses:
        "200":
          description: Event stream.
          headers:
            Cache-Control: {$ref: "#/components/headers/CacheControlNoStore"}
            X-Request-Id: {$ref: "#/components/headers/XRequestId"}
          content:
            text/event-stream:
              schema:
                type: string
                description: "SSE frames (`id:`, `event:`, one `data:` line of JSON); contentSchema gives them parsed, in order."
                contentMediaType: text/event-stream
                contentSchema:
                  type: array
                  description: The stream's events in order, as an EventSource client parses them.
                  items: {$ref: "#/components/schemas/JobStreamEvent"}
              example: |
                id: 1
                event: snapshot
                data: {"id":"f839592b-80ec-4cee-bf3f-fa352b10d088","kind":"optimisation","state":"running"}

                id: 2
                event: update
                data: {"id":"f839592b-80ec-4cee-bf3f-fa352b10d088","kind":"optimisation","state":"succeeded"}

                id: 3
                event: end
                data: {"state":"succeeded"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "414": {$ref: "#/components/responses/UriTooLong"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "406": {$ref: "#/components/responses/NotAcceptable"}
        "503": {$ref: "#/components/responses/Unavailable"}
        "5XX": {$ref: "#/components/responses/ServerError"}
