# docker compose -f docker/compose.yaml up                      one daemon, SQLite on a volume
# docker compose -f docker/compose.yaml --profile fleet up      two daemons sharing PostgreSQL
#
# The daemons listen on 0.0.0.0, so they start only protected: create a key first,
#   docker compose -f docker/compose.yaml run --rm roomrec \
#       roomrec keys create --db /data/roomrec.db --role admin --name ops
# (the fleet: --db-url postgresql+psycopg://roomrec:roomrec@postgres:5432/roomrec), or set
# ROOMREC_ADMIN_TOKEN in the environment of `docker compose up`. Otherwise they exit saying so.
services:
  roomrec:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    ports:
      - "8080:8080"
    environment:
      ROOMREC_ADMIN_TOKEN: ${ROOMREC_ADMIN_TOKEN:-}
    volumes:
      - roomrec-data:/data
    restart: unless-stopped

  postgres:
    image: postgres:16
    profiles: ["fleet"]
    environment:
      POSTGRES_USER: roomrec
      POSTGRES_PASSWORD: roomrec
      POSTGRES_DB: roomrec
    volumes:
      - postgres-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U roomrec -d roomrec"]
      interval: 5s
      timeout: 3s
      retries: 10

  roomrec-fleet-a: &fleet
    build:
      context: ..
      dockerfile: docker/Dockerfile
    profiles: ["fleet"]
    command: ["roomrec", "serve", "--db-url",
              "postgresql+psycopg://roomrec:roomrec@postgres:5432/roomrec",
              "--host", "0.0.0.0", "--port", "8080"]
    environment:
      ROOMREC_ADMIN_TOKEN: ${ROOMREC_ADMIN_TOKEN:-}
    ports:
      - "8081:8080"
    depends_on:
      postgres:
        condition: service_healthy
    restart: unless-stopped

  roomrec-fleet-b:
    <<: *fleet
    ports:
      - "8082:8080"

volumes:
  roomrec-data:
  postgres-data:
