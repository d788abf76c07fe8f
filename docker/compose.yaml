services:
  optrack:
    image: localhost/optrack:latest
    build:
      context: ..
      dockerfile: docker/Dockerfile
    init: true                      # forwards SIGTERM to optrackd (PID 1 otherwise)
    ports:
      - "127.0.0.1:8080:8080"
    environment:
      OPTRACK_API_TOKEN: ${OPTRACK_API_TOKEN:?set OPTRACK_API_TOKEN}
      OPTRACK_WORKERS: "2"
    volumes:
      - optrack-data:/var/lib/optrack
    read_only: true
    cap_drop: [ALL]
    security_opt: [no-new-privileges:true]
    stop_grace_period: 10s
volumes:
  optrack-data:
