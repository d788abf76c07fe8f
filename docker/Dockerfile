# optrack — multi-stage image on Debian bookworm.
# Build stage: -dev packages and the toolchain. Runtime stage: only the shared libraries,
# a non-root user, a data volume, and a HEALTHCHECK on /readyz (keep it with
# `podman build --format docker`; the OCI format drops HEALTHCHECK). See docker/README.md.
ARG BASE=debian:bookworm-slim

# The fleet of docker/compose.yaml (profile `fleet`): Debian's PostgreSQL and HAProxy on the same
# base, no other registry image. Stages before `runtime`, which stays the last (the default).
FROM ${BASE} AS postgres
RUN apt-get update && apt-get install -y --no-install-recommends postgresql-15 \
    && rm -rf /var/lib/apt/lists/* \
    && install -d -o postgres -g postgres -m 0700 /var/lib/optrack-pg
USER postgres
VOLUME ["/var/lib/optrack-pg"]
ENV PGDATA=/var/lib/optrack-pg/data
# First start: initdb (user optrack, its password from OPTRACK_PG_PASSWORD, scram-sha-256 over
# the network) and the database optrack; then the server in the foreground.
CMD ["/bin/sh", "-ec", "bin=/usr/lib/postgresql/15/bin; if [ ! -s \"$PGDATA/PG_VERSION\" ]; then : \"${OPTRACK_PG_PASSWORD:?set OPTRACK_PG_PASSWORD}\"; printf '%s\\n' \"$OPTRACK_PG_PASSWORD\" > /tmp/pw; $bin/initdb -D \"$PGDATA\" -U optrack --pwfile=/tmp/pw --auth-local=trust --auth-host=scram-sha-256 -E UTF8 --no-locale >/dev/null; rm -f /tmp/pw; echo 'host all all all scram-sha-256' >> \"$PGDATA/pg_hba.conf\"; echo 'CREATE DATABASE optrack' | $bin/postgres --single -D \"$PGDATA\" postgres >/dev/null; fi; exec $bin/postgres -D \"$PGDATA\" -c listen_addresses='*' -c unix_socket_directories=/tmp"]
HEALTHCHECK --interval=5s --timeout=3s --start-period=10s --retries=5 \
  CMD pg_isready -q -h 127.0.0.1 -U optrack -d optrack

FROM ${BASE} AS proxy
RUN apt-get update && apt-get install -y --no-install-recommends haproxy curl \
    && rm -rf /var/lib/apt/lists/*
USER haproxy
# The configuration is mounted (docker/haproxy.cfg); -db: in the foreground, logs on stdout.
ENTRYPOINT ["/usr/sbin/haproxy", "-W", "-db", "-f", "/usr/local/etc/haproxy/haproxy.cfg"]
HEALTHCHECK --interval=5s --timeout=3s --start-period=5s --retries=3 \
  CMD curl -fsS http://127.0.0.1:8080/readyz || exit 1

FROM ${BASE} AS build
# Labelled so that docker/smoke.sh (and you) can remove the 1.1 GB stage after a build:
#   podman image prune -f --filter label=optrack.stage=build
LABEL optrack.stage=build
RUN apt-get update && apt-get install -y --no-install-recommends \
      build-essential cmake ninja-build pkg-config \
      libeigen3-dev coinor-libipopt-dev libbullet-dev libcpp-httplib-dev nlohmann-json3-dev \
      libsqlite3-dev libpq-dev libssl-dev liblapack-dev libblas-dev \
      libprotobuf-dev protobuf-compiler \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
RUN cmake -S . -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release -DOPTRACK_BUILD_TESTS=OFF \
      -DOPTRACK_BUILD_BENCH=OFF \
    && cmake --build /build -j "$(nproc)" --target optrackd optrack optrack-solver optrack_ipopt optrack_bullet optrack_egm_codec

FROM ${BASE} AS runtime
RUN apt-get update && apt-get install -y --no-install-recommends \
      libcpp-httplib0.11 libsqlite3-0 libpq5 libprotobuf-lite32 coinor-libipopt1v5 liblapack3 libblas3 libbullet3.24 libssl3 curl ca-certificates \
    && rm -rf /var/lib/apt/lists/* \
    && groupadd --system --gid 10001 optrack \
    && useradd --system --uid 10001 --gid optrack --home-dir /nonexistent --no-create-home \
         --shell /usr/sbin/nologin optrack \
    && install -d -o optrack -g optrack -m 0750 /var/lib/optrack
# liboptrack_ipopt.so (Ipopt, loaded on the first collocation solve) and liboptrack_bullet.so
# (Bullet, loaded when the first simulated scene is built) and liboptrack_egm_codec.so
# (protobuf-lite, loaded by the first EGM message) are looked for next to them.
COPY --from=build /build/bin/optrackd /build/bin/optrack /build/bin/optrack-solver \
     /build/bin/liboptrack_ipopt.so /build/bin/liboptrack_bullet.so /build/bin/liboptrack_egm_codec.so \
     /usr/local/bin/
USER 10001
# The volume holds the SQLite database (and its -wal/-shm files) only: the user's HOME is
# elsewhere (/nonexistent, nothing is written there).
VOLUME ["/var/lib/optrack"]
ENV OPTRACK_HOST=0.0.0.0 OPTRACK_PORT=8080 OPTRACK_DB=/var/lib/optrack/optrack.db
EXPOSE 8080
HEALTHCHECK --interval=10s --timeout=3s --start-period=5s --retries=3 \
  CMD curl -fsS http://127.0.0.1:8080/readyz || exit 1
# Inside a container the server binds 0.0.0.0; it refuses to do so without an API token
# unless told explicitly (OPTRACK_API_TOKEN or OPTRACK_ALLOW_REMOTE_WITHOUT_TOKEN=true).
ENTRYPOINT ["/usr/local/bin/optrackd"]
