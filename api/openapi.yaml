openapi: 3.1.0
info:
  title: optrack
  version: 0.1.0
  summary: Time-optimal path tracking for industrial robots.
  description: |
    optrack stores robot joint paths, runs time-optimal speed-profile optimisations as
    durable jobs, and serves the resulting trajectories. Errors are RFC 9457
    problem+json documents with a stable `code`. Long work is a job: POST answers
    202 with `Location` and `Retry-After`; poll `GET /v1/jobs/{id}` (optionally with
    `?wait=SECONDS`) or stream `GET /v1/jobs/{id}/events`.
servers:
  - url: http://127.0.0.1:8080
security:
  - {}
  - bearer: []
tags:
  - name: health
  - name: paths
  - name: optimisations
  - name: jobs
  - name: robot
  - name: identifications
  - name: tracking
paths:
  /livez:
    get:
      tags: [health]
      summary: The process is alive.
      security: []
      responses:
        "200":
          description: Alive.
          content:
            application/json:
              schema: {type: object, properties: {status: {const: alive}}, required: [status]}
  /readyz:
    get:
      tags: [health]
      summary: Database open and migrated, workers running, not draining.
      security: []
      responses:
        "200":
          description: Ready.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Readiness"}
        "503":
          description: Not ready (starting or draining).
          headers:
            Retry-After: {$ref: "#/components/headers/RetryAfter"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Readiness"}
  /metrics:
    get:
      tags: [health]
      summary: Prometheus text exposition (requests, latencies, jobs by state, run times).
      security: []
      responses:
        "200":
          description: Metrics.
          content:
            text/plain:
              schema: {type: string}
  /v1/openapi.yaml:
    get:
      tags: [health]
      summary: This document.
      responses:
        "200":
          description: The OpenAPI document.
          content:
            application/yaml:
              schema: {type: string}
        "401": {$ref: "#/components/responses/Unauthorized"}
  /v1/paths:
    post:
      tags: [paths]
      summary: Store a joint path (JSON or CSV).
      parameters:
        - {$ref: "#/components/parameters/IdempotencyKey"}
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/PathSamples"}
          text/csv:
            schema:
              type: string
              description: Header `t,q1,...,qn`, `s,q1,...` or `q1,...`, then one row per sample.
      responses:
        "201":
          description: Stored.
          headers:
            Location: {$ref: "#/components/headers/Location"}
            ETag: {$ref: "#/components/headers/ETag"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Path"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "409": {$ref: "#/components/responses/Conflict"}
        "413": {$ref: "#/components/responses/TooLarge"}
        "415": {$ref: "#/components/responses/Problem"}
        "422": {$ref: "#/components/responses/Invalid"}
        "507": {$ref: "#/components/responses/StorageFull"}
    get:
      tags: [paths]
      summary: List stored paths (oldest first).
      parameters:
        - {$ref: "#/components/parameters/PageSize"}
        - {$ref: "#/components/parameters/PageToken"}
      responses:
        "200":
          description: One page.
          content:
            application/json:
              schema:
                type: object
                required: [paths, next_page_token]
                properties:
                  paths: {type: array, items: {$ref: "#/components/schemas/Path"}}
                  next_page_token: {type: string, description: Empty on the last page.}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
  /v1/paths/{id}:
    parameters:
      - {$ref: "#/components/parameters/Id"}
    get:
      tags: [paths]
      summary: Path metadata (and its samples with ?include=samples).
      parameters:
        - name: include
          in: query
          schema: {type: string, enum: [samples]}
        - name: If-None-Match
          in: header
          schema: {type: string}
      responses:
        "200":
          description: The path.
          headers:
            ETag: {$ref: "#/components/headers/ETag"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Path"}
        "304": {description: Not modified.}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
    delete:
      tags: [paths]
      summary: Delete a path (409 while a queued or running job uses it).
      parameters:
        - name: If-Match
          in: header
          schema: {type: string}
      responses:
        "204": {description: Deleted.}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "409": {$ref: "#/components/responses/Conflict"}
        "412": {$ref: "#/components/responses/Problem"}
  /v1/paths/{id}/samples:
    parameters:
      - {$ref: "#/components/parameters/Id"}
    get:
      tags: [paths]
      summary: The path's samples as JSON or CSV.
      parameters:
        - {$ref: "#/components/parameters/Format"}
      responses:
        "200":
          description: Samples.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/PathSamples"}
            text/csv:
              schema: {type: string}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
  /v1/optimisations:
    post:
      tags: [optimisations]
      summary: Submit a time-optimal optimisation job.
      description: |
        The body has the field names of the problem file (docs/formats.md §2) with either
        `path_id` (a stored path) or the samples inline (`q`, optional `s`/`t`), so a
        problem file is itself a valid body. Without `model` and `limits` the built-in
        IRB140 and its own limits are used.
      parameters:
        - {$ref: "#/components/parameters/IdempotencyKey"}
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/OptimisationRequest"}
      responses:
        "202":
          description: Accepted; the body is the job.
          headers:
            Location: {$ref: "#/components/headers/Location"}
            Retry-After: {$ref: "#/components/headers/RetryAfter"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "409": {$ref: "#/components/responses/Conflict"}
        "413": {$ref: "#/components/responses/TooLarge"}
        "422": {$ref: "#/components/responses/Invalid"}
        "503": {$ref: "#/components/responses/Unavailable"}
        "507": {$ref: "#/components/responses/StorageFull"}
  /v1/optimisations/{id}:
    parameters:
      - {$ref: "#/components/parameters/Id"}
    get:
      tags: [optimisations]
      summary: The request and, when done, the result summary.
      responses:
        "200":
          description: The optimisation.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Optimisation"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
  /v1/optimisations/{id}/profile:
    parameters:
      - {$ref: "#/components/parameters/Id"}
      - {$ref: "#/components/parameters/Format"}
    get:
      tags: [optimisations]
      summary: The s-domain profile (s, x, sdot, sddot, t, tau per joint).
      responses:
        "200":
          description: Profile.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Profile"}
            text/csv:
              schema: {type: string}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "409": {$ref: "#/components/responses/Conflict"}
  /v1/optimisations/{id}/trajectory:
    parameters:
      - {$ref: "#/components/parameters/Id"}
      - {$ref: "#/components/parameters/Format"}
      - name: dt
        in: query
        description: Sample period [s] (default the request's sample_period_s, else 0.004).
        schema: {type: number, exclusiveMinimum: 0, maximum: 1}
    get:
      tags: [optimisations]
      summary: The time-sampled trajectory (t, q, qd, qdd, tau).
      responses:
        "200":
          description: Trajectory.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Trajectory"}
            text/csv:
              schema: {type: string}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "409": {$ref: "#/components/responses/Conflict"}
        "422":
          description: "`too_many_samples`: dt is so small that the download would exceed 100,000 samples (the detail gives the smallest dt that fits)."
          content:
            application/problem+json:
              schema: {$ref: "#/components/schemas/Problem"}
  /v1/robot:
    get:
      tags: [robot]
      summary: The simulated robot (description, limits, model parameters, sensor, rates).
      responses:
        "200":
          description: The robot.
          content:
            application/json:
              schema:
                type: object
                required: [robot, control_period_s]
                properties:
                  robot: {type: object, description: "Robot description (docs/robot-format.md)."}
                  control_period_s: {type: number}
                  servo_period_s: {type: number}
                  sensor: {type: object}
                  simulation: {type: string}
        "401": {$ref: "#/components/responses/Unauthorized"}
  /v1/robot/state:
    get:
      tags: [robot]
      summary: "idle | busy (a session) | estop (latched), and the last joint state."
      responses:
        "200":
          description: The state.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/RobotState"}
        "401": {$ref: "#/components/responses/Unauthorized"}
  /v1/robot/state:estop:
    post:
      tags: [robot]
      summary: Stop any running session within one control period; latched until reset.
      description: >-
        Latches whatever the request carries: no body, any content type, malformed JSON (the body
        is ignored). Queued robot sessions are canceled; while latched, new ones are refused with
        409 `estop_latched`.
      requestBody:
        required: false
        content:
          application/json:
            schema: {type: object}
          text/plain:
            schema: {type: string}
      responses:
        "200":
          description: Latched; the body is the state.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/RobotState"}
        "401": {$ref: "#/components/responses/Unauthorized"}
  /v1/robot/state:reset:
    post:
      tags: [robot]
      summary: Clear a latched e-stop (never restarts motion).
      requestBody:
        required: false
        content:
          application/json:
            schema: {type: object}
      responses:
        "200":
          description: Cleared; the body is the state.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/RobotState"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "409": {$ref: "#/components/responses/Conflict"}
  /v1/identifications:
    post:
      tags: [identifications]
      summary: Identify a path by contact-force control along a bar (a job on the robot).
      parameters:
        - {$ref: "#/components/parameters/IdempotencyKey"}
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/IdentificationRequest"}
      responses:
        "202":
          description: Accepted; the body is the job.
          headers:
            Location: {$ref: "#/components/headers/Location"}
            Retry-After: {$ref: "#/components/headers/RetryAfter"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "409": {$ref: "#/components/responses/Conflict"}
        "422": {$ref: "#/components/responses/Invalid"}
        "503": {$ref: "#/components/responses/Unavailable"}
        "507": {$ref: "#/components/responses/StorageFull"}
  /v1/identifications/{id}:
    parameters:
      - {$ref: "#/components/parameters/Id"}
    get:
      tags: [identifications]
      summary: Request, figures against the true bar, and the identified path's link.
      responses:
        "200":
          description: The identification.
          content:
            application/json:
              schema:
                type: object
                required: [id, job, request]
                properties:
                  id: {type: string}
                  job: {$ref: "#/components/schemas/Job"}
                  request: {type: object}
                  result: {type: object}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
  /v1/tracking-sessions:
    post:
      tags: [tracking]
      summary: Track a succeeded optimisation's plan with PVC on the simulated robot (a job).
      parameters:
        - {$ref: "#/components/parameters/IdempotencyKey"}
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/TrackingRequest"}
      responses:
        "202":
          description: Accepted; the body is the job.
          headers:
            Location: {$ref: "#/components/headers/Location"}
            Retry-After: {$ref: "#/components/headers/RetryAfter"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "409": {$ref: "#/components/responses/Conflict"}
        "422": {$ref: "#/components/responses/Invalid"}
        "503": {$ref: "#/components/responses/Unavailable"}
        "507": {$ref: "#/components/responses/StorageFull"}
  /v1/tracking-sessions/{id}:
    parameters:
      - {$ref: "#/components/parameters/Id"}
    get:
      tags: [tracking]
      summary: "Figures: traverse time vs plan, path deviation, ring clearance, saturation, lambda min."
      responses:
        "200":
          description: The session.
          content:
            application/json:
              schema:
                type: object
                required: [id, job, request]
                properties:
                  id: {type: string}
                  job: {$ref: "#/components/schemas/Job"}
                  request: {type: object}
                  figures: {$ref: "#/components/schemas/TrackingFigures"}
                  links: {type: object}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
  /v1/tracking-sessions/{id}/log:
    parameters:
      - {$ref: "#/components/parameters/Id"}
      - {$ref: "#/components/parameters/Format"}
    get:
      tags: [tracking]
      summary: The per-period log (t, sigma, sigma_dot, sigma_ddot and bounds, lambda, q, q_ref, tau, TCP, deviation).
      responses:
        "200":
          description: Log.
          content:
            application/json:
              schema: {type: object}
            text/csv:
              schema: {type: string}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "409": {$ref: "#/components/responses/Conflict"}
  /v1/tracking-sessions/{id}/events:
    parameters:
      - {$ref: "#/components/parameters/Id"}
    get:
      tags: [tracking]
      summary: "Live telemetry (SSE, about 50 Hz): a snapshot first, telemetry events, then end with the figures."
      responses:
        "200":
          description: Event stream.
          content:
            text/event-stream:
              schema: {type: string}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "503": {$ref: "#/components/responses/Unavailable"}
  /v1/tracking-sessions/{id}:stop:
    parameters:
      - {$ref: "#/components/parameters/Id"}
    post:
      tags: [tracking]
      summary: Controlled stop along the path (a queued session is cancelled).
      requestBody:
        required: false
        content:
          application/json:
            schema: {type: object}
      responses:
        "202":
          description: Stop requested; the body is the job.
          headers:
            Location: {$ref: "#/components/headers/Location"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "409": {$ref: "#/components/responses/Conflict"}
        "507": {$ref: "#/components/responses/StorageFull"}
  /v1/jobs:
    get:
      tags: [jobs]
      summary: All jobs (oldest first), filtered by kind and state.
      parameters:
        - name: kind
          in: query
          schema: {type: string, enum: [optimisation, identification, tracking]}
        - name: state
          in: query
          schema: {$ref: "#/components/schemas/JobState"}
        - {$ref: "#/components/parameters/PageSize"}
        - {$ref: "#/components/parameters/PageToken"}
      responses:
        "200":
          description: One page.
          content:
            application/json:
              schema:
                type: object
                required: [jobs, next_page_token]
                properties:
                  jobs: {type: array, items: {$ref: "#/components/schemas/Job"}}
                  next_page_token: {type: string}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
  /v1/jobs/{id}:
    parameters:
      - {$ref: "#/components/parameters/Id"}
    get:
      tags: [jobs]
      summary: The generic job view.
      parameters:
        - name: wait
          in: query
          description: Long-poll up to this many seconds (max 30) for the job to finish.
          schema: {type: number, minimum: 0}
      responses:
        "200":
          description: The job.
          headers:
            Retry-After: {$ref: "#/components/headers/RetryAfter"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
  /v1/jobs/{id}:cancel:
    parameters:
      - {$ref: "#/components/parameters/Id"}
    post:
      tags: [jobs]
      summary: Cancel (queued → canceled at once; running → canceling → canceled).
      requestBody:
        required: false
        content:
          application/json:
            schema: {type: object}
      responses:
        "202":
          description: Cancellation accepted; the body is the job.
          headers:
            Location: {$ref: "#/components/headers/Location"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "409": {$ref: "#/components/responses/Conflict"}
        "507": {$ref: "#/components/responses/StorageFull"}
  /v1/jobs/{id}/events:
    parameters:
      - {$ref: "#/components/parameters/Id"}
    get:
      tags: [jobs]
      summary: Server-Sent Events; a `snapshot` first, then `update` events, then `end`.
      responses:
        "200":
          description: Event stream (each data line is a Job).
          content:
            text/event-stream:
              schema: {type: string}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "503": {$ref: "#/components/responses/Unavailable"}
components:
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
      description: Required on /v1 when the server has an API token.
  headers:
    Location:
      description: URL of the created resource or job.
      schema: {type: string}
    RetryAfter:
      description: Seconds to wait before polling again.
      schema: {type: integer}
    ETag:
      description: Strong validator of the stored representation.
      schema: {type: string}
  parameters:
    Id:
      name: id
      in: path
      required: true
      schema: {type: string, pattern: "^[0-9a-f-]+$"}
    PageSize:
      name: page_size
      in: query
      schema: {type: integer, minimum: 1, default: 50, description: "Values above 500 are coerced to 500."}
    PageToken:
      name: page_token
      in: query
      schema: {type: string}
    Format:
      name: format
      in: query
      description: "`csv` for text/csv (also chosen by `Accept: text/csv`); any other value is 400 `invalid_format`."
      schema: {type: string, enum: [json, csv]}
    IdempotencyKey:
      name: Idempotency-Key
      in: header
      description: "Same key + same body replays the first response; other body gives 422; in flight gives 409. A request answered 4xx or 5xx keeps no key."
      schema: {type: string, minLength: 8, maxLength: 200, pattern: "^[\\x20-\\x7E]+$"}
  responses:
    Problem:
      description: An error.
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
    BadRequest:
      description: Malformed request (e.g. malformed JSON, bad query parameter).
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
    Unauthorized:
      description: Missing or wrong bearer token.
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
    NotFound:
      description: No such resource.
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
    Conflict:
      description: Conflicts with the resource's state (e.g. job already finished, path in use, idempotency key in flight).
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
    TooLarge:
      description: Body larger than the server's limit.
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
    Invalid:
      description: Validation failed; `errors` lists JSON pointers.
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
    StorageFull:
      description: >-
        No room in the database (a full disk or its `db_max_mb` limit): nothing of the request
        was stored (code `storage_full`). Deleting paths or finished jobs frees room.
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
    Unavailable:
      description: >-
        Queue full (`queue_full`), too many event streams (`too_many_streams`), too many
        connections from this client (`too_many_connections`, sent before the request is read),
        or the database failing (`storage_unavailable`); retry after `Retry-After`.
      headers:
        Retry-After: {$ref: "#/components/headers/RetryAfter"}
      content:
        application/problem+json:
          schema: {$ref: "#/components/schemas/Problem"}
  schemas:
    TrackingRequest:
      type: object
      required: [optimisation_id]
      properties:
        optimisation_id: {type: string}
        pace: {type: string, enum: [fast, realtime]}
        ring_inner_radius_m: {type: number}
        pvc:
          type: object
          properties:
            alpha: {type: number, exclusiveMinimum: 0}
            torque_reserve: {type: number, minimum: 0, maximum: 0.5}
            period_s: {type: number, minimum: 0.001, maximum: 0.02}
            lambda_law:
              type: string
              enum: [ratio, rate, none]
              description: adaptive path-velocity scaling (engine/include/optrack/engine/pvc.hpp, LambdaLaw); default ratio
            lambda_min: {type: number, exclusiveMinimum: 0, maximum: 1}
            disturbance_compensation:
              type: boolean
              description: feed the filtered model-residual torque forward inside the torque bounds (default true)
        disturbances:
          type: object
          properties:
            payload_kg: {type: number, minimum: 0}
            payload_com_m: {type: array, items: {type: number}}
            inertia_error: {type: number}
            friction_error: {type: number}
            torque_pulses:
              type: array
              items:
                type: object
                required: [start_s, duration_s, torque_N_m]
                properties:
                  start_s: {type: number}
                  duration_s: {type: number}
                  torque_N_m: {type: array, items: {type: number}}
    TrackingFigures:
      type: object
      properties:
        status: {type: string}
        reached_end: {type: boolean}
        traverse_time_s: {type: [number, "null"]}
        planned_time_s: {type: number}
        pure_time_s: {type: [number, "null"]}
        true_model_time_s:
          type: [number, "null"]
          description: time-optimal traverse time of the true (mismatched) robot of a session with disturbances (inertia, friction, payload), solved before the session starts; null without a mismatch or if that solve failed
        time_vs_true_model: {type: [number, "null"]}
        max_deviation_m: {type: [number, "null"]}
        rms_deviation_m: {type: [number, "null"]}
        ring_min_clearance_m: {type: [number, "null"]}
        saturation_fraction: {type: number}
        limit_fraction:
          type: number
          description: share of the periods before the end with a joint at its torque limit or the reference at a joint velocity limit
        planned_limit_fraction:
          type: number
          description: the plan's own share of time on a torque or velocity limit (derivative weighting lowers it on purpose)
        lambda_min: {type: number}
        torque_violations: {type: integer}
        slowdown_summary: {type: string}
        realtime_factor: {type: number}
    RobotState:
      type: object
      required: [mode, estop_latched, session]
      properties:
        mode: {type: string, enum: [idle, busy, estop]}
        estop_latched: {type: boolean}
        session: {type: [object, "null"]}
        q: {type: array, items: {type: number}}
        qd: {type: array, items: {type: number}}
        sim_time_s: {type: number}
        canceled_queued_jobs:
          type: integer
          description: "(`:estop` only) queued robot sessions the latch canceled: none may start after a reset."
    IdentificationRequest:
      type: object
      properties:
        name: {type: string}
        bar:
          oneOf:
            - {type: string, description: "preset:paper | preset:straight | preset:s-curve | preset:arc"}
            - type: object
              required: [centerline_m]
              properties:
                name: {type: string}
                centerline_m: {type: array, items: {type: array, items: {type: number}, minItems: 3, maxItems: 3}}
                radius_m: {type: number}
                friction: {type: number}
                approach:
                  type: object
                  properties:
                    start_m: {type: array, items: {type: number}}
                    search_direction: {type: array, items: {type: number}}
        force_N: {type: number, exclusiveMinimum: 0}
        vertical_force_N: {type: number, exclusiveMinimum: 0}
        speed_m_s: {type: number, exclusiveMinimum: 0}
        seed: {type: integer, minimum: 0}
    Readiness:
      type: object
      required: [status]
      properties:
        status: {type: string, enum: [ready, not_ready, draining]}
    Problem:
      type: object
      description: RFC 9457 problem details with a stable `code`.
      required: [type, title, status, code]
      properties:
        type: {type: string}
        title: {type: string}
        status: {type: integer}
        detail: {type: string}
        code: {type: string, examples: [path_not_found, validation_failed, queue_full]}
        errors:
          type: array
          items:
            type: object
            required: [pointer, message]
            properties:
              pointer: {type: string, examples: ["/limits/torque_max/3"]}
              message: {type: string}
    PathSamples:
      type: object
      required: [q]
      properties:
        name: {type: string}
        source: {type: string}
        q:
          type: array
          minItems: 4
          description: Joint positions [rad], one row per sample.
          items: {type: array, items: {type: number}, minItems: 1, maxItems: 12}
        s: {type: array, items: {type: number}, description: Strictly increasing path coordinate.}
        t: {type: array, items: {type: number}, description: "Strictly increasing time stamps [s]."}
    Path:
      type: object
      required: [id, name, source, dof, sample_count, etag, created_at, links]
      properties:
        id: {type: string}
        name: {type: string}
        source: {type: string}
        dof: {type: integer}
        sample_count: {type: integer}
        etag: {type: string}
        created_at: {type: string, format: date-time}
        links: {type: object}
        samples: {$ref: "#/components/schemas/PathSamples"}
    Limits:
      type: object
      description: Each entry an array of one number per joint, or null/absent for no limit. Without any of the four arrays (absent, or only the scales given) a rigid-body robot's own limits are used, times the scales.
      properties:
        velocity: {type: [array, "null"], items: {type: number, exclusiveMinimum: 0}}
        acceleration: {type: [array, "null"], items: {type: number, exclusiveMinimum: 0}}
        torque_min: {type: [array, "null"], items: {type: number}}
        torque_max: {type: [array, "null"], items: {type: number}}
        velocity_scale: {type: number, exclusiveMinimum: 0, maximum: 1}
        acceleration_scale: {type: number, exclusiveMinimum: 0, maximum: 1}
    Model:
      type: [object, "null"]
      description: Constant model (inertia, viscous) or rigid-body model (robot, payload, armature).
      properties:
        inertia: {type: [array, "null"], items: {type: array, items: {type: number}}}
        viscous: {type: [array, "null"], items: {type: array, items: {type: number}}}
        robot: {oneOf: [{type: string, enum: [irb140]}, {type: object}]}
        payload:
          type: object
          properties:
            mass_kg: {type: number, minimum: 0}
            com_m: {type: array, items: {type: number}, minItems: 3, maxItems: 3}
        armature:
          type: string
          enum: [link_inertia, reflected_rotor]
          description: how the joints' armature enters M(q); default link_inertia, the simulated robot's (docs/robot-format.md)
    Options:
      type: object
      properties:
        method: {type: string, enum: [auto, reachability, collocation]}
        grid_points: {type: integer, minimum: 10, maximum: 100000}
        derivative_weight: {type: number, minimum: 0}
        sample_period_s: {type: number, exclusiveMinimum: 0, maximum: 1}
        max_iterations: {type: integer, minimum: 1}
        max_cpu_time_s: {type: number, exclusiveMinimum: 0}
    OptimisationRequest:
      type: object
      properties:
        name: {type: string}
        path_id: {type: string}
        q: {type: array, items: {type: array, items: {type: number}}}
        s: {type: array, items: {type: number}}
        t: {type: array, items: {type: number}}
        limits: {$ref: "#/components/schemas/Limits"}
        model: {$ref: "#/components/schemas/Model"}
        boundary:
          type: object
          properties:
            sdot_start: {type: number, minimum: 0}
            sdot_end: {type: number, minimum: 0}
        options: {$ref: "#/components/schemas/Options"}
    JobState:
      type: string
      enum: [queued, running, canceling, succeeded, failed, canceled]
    Job:
      type: object
      required: [id, kind, state, done, attempt, progress, created_at, updated_at, links]
      properties:
        id: {type: string}
        kind: {type: string, examples: [optimisation]}
        state: {$ref: "#/components/schemas/JobState"}
        done: {type: boolean}
        attempt: {type: integer}
        max_attempts: {type: integer}
        cancel_requested: {type: boolean}
        progress:
          type: object
          required: [fraction, phase, iteration]
          properties:
            fraction: {type: number, minimum: 0, maximum: 1}
            phase: {type: string}
            iteration: {type: integer}
        created_at: {type: string, format: date-time}
        updated_at: {type: string, format: date-time}
        started_at: {type: [string, "null"], format: date-time}
        finished_at: {type: [string, "null"], format: date-time}
        path_id: {type: string}
        error: {$ref: "#/components/schemas/Problem"}
        summary: {$ref: "#/components/schemas/ResultSummary"}
        links:
          type: object
          required: [self, resource]
          properties:
            self: {type: string}
            resource: {type: string}
            events: {type: string}
            cancel: {type: string}
            result: {type: string}
    ResultSummary:
      type: object
      properties:
        status: {type: string, enum: [optimal, infeasible, iteration_limit, time_limit, cancelled, numerical_error, unsupported]}
        method: {type: string, enum: [reachability, collocation]}
        traverse_time_s: {type: number}
        pure_time_s: {type: number}
        pure_time_method: {type: string, enum: [reachability, collocation], description: "the method that computed pure_time_s"}
        solve_time_s: {type: number}
        grid_points: {type: integer}
        profile_nodes: {type: integer, description: "nodes of the served profile (the grid, zero-inertia points and refinements)"}
        iterations: {type: integer}
        message: {type: string}
        solver_detail: {type: string}
        max_limit_excess: {$ref: "#/components/schemas/LimitExcess"}
    LimitExcess:
      type: object
      description: >-
        The result's own check (docs/formats.md §6.2): the served profile re-evaluated densely
        (path, profile and the model's inverse dynamics) against the limits. relative is the worst
        (value - limit) / |limit|, <= 0 when every limit holds.
      required: [relative, at_nodes, s, t, kind, joint, points]
      properties:
        relative: {type: number}
        at_nodes: {type: number, description: "the worst relative excess at the profile's nodes alone"}
        kind: {type: [string, "null"], enum: [torque, velocity, acceleration, null]}
        joint: {type: [integer, "null"], description: "0-based"}
        s: {type: number, description: "path coordinate of the worst point"}
        t: {type: number, description: "time of the worst point [s]"}
        points: {type: integer, description: "points evaluated"}
    Optimisation:
      type: object
      required: [id, job, request]
      properties:
        id: {type: string}
        job: {$ref: "#/components/schemas/Job"}
        request: {type: object}
        result: {$ref: "#/components/schemas/ResultSummary"}
        links: {type: object}
    Profile:
      type: object
      required: [s, x, sdot, sddot, t]
      properties:
        representation: {type: string, enum: [linear_sddot, linear_x], description: "linear_sddot: sddot linear in s between nodes, x quadratic (every result of this version); linear_x: x linear, sddot the interval's constant (results stored before)"}
        s: {type: array, items: {type: number}}
        x: {type: array, items: {type: number}}
        sdot: {type: array, items: {type: number}}
        sddot: {type: array, items: {type: number}}
        t: {type: array, items: {type: number}}
        tau: {type: array, items: {type: array, items: {type: number}}}
    Trajectory:
      type: object
      required: [dt, t, q, qd, qdd]
      properties:
        dt: {type: number}
        t: {type: array, items: {type: number}}
        q: {type: array, items: {type: array, items: {type: number}}}
        qd: {type: array, items: {type: array, items: {type: number}}}
        qdd: {type: array, items: {type: array, items: {type: number}}}
        tau: {type: array, items: {type: array, items: {type: number}}}
