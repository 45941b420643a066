# cp docker/.env.example docker/.env, set its secrets, then:
# docker compose -f docker/compose.yaml up                      one daemon, SQLite on a volume
# docker compose -f docker/compose.yaml --profile fleet up      two daemons sharing PostgreSQL
#
# The daemons listen on 0.0.0.0, so they start only protected: set ROOMREC_ADMIN_TOKEN in
# docker/.env, or create a key first,
#   docker compose -f docker/compose.yaml run --rm roomrec \
#       roomrec keys create --db /data/roomrec.db --role admin --name ops
# (the fleet: --db-url with the ROOMREC_DB_URL of docker/.env). Otherwise they exit saying so.
# Secrets (the admin token, API keys, the PostgreSQL password) come from docker/.env only.
services:
  roomrec:
    image: roomrec:1
    build:
      context: ..
      dockerfile: docker/Dockerfile
      args:
        GIT_SHA: ${GIT_SHA:-}  # GIT_SHA=$(git rev-parse HEAD) docker compose ... build
    env_file: .env
    ports:
      - "8080:8080"
    volumes:
      - roomrec-data:/data
    stop_grace_period: 10s
    restart: unless-stopped

  postgres:
    image: postgres:16.6-bookworm
    profiles: ["fleet"]
    env_file: .env
    volumes:
      - postgres-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U \"$$POSTGRES_USER\" -d \"$$POSTGRES_DB\""]
      interval: 5s
      timeout: 3s
      retries: 10

  roomrec-fleet-a: &fleet
    image: roomrec:1
    build:
      context: ..
      dockerfile: docker/Dockerfile
      args:
        GIT_SHA: ${GIT_SHA:-}  # GIT_SHA=$(git rev-parse HEAD) docker compose ... build
    profiles: ["fleet"]
    env_file: .env  # ROOMREC_DB_URL: the shared PostgreSQL database
    command: ["roomrec", "serve", "--host", "0.0.0.0", "--port", "8080"]
    ports:
      - "8081:8080"
    depends_on:
      postgres:
        condition: service_healthy
    stop_grace_period: 10s
    restart: unless-stopped

  roomrec-fleet-b:
    <<: *fleet
    ports:
      - "8082:8080"

volumes:
  roomrec-data:
  postgres-data:
