# VMAST at scale on one host: PostgreSQL, Redis, MinIO (S3-compatible object storage for
# results and event arrays), the API and two workers (one process each).
#
#   VMAST_API_TOKEN=$(openssl rand -hex 24) docker-compose up -d --build
#   curl -H "Authorization: Bearer $VMAST_API_TOKEN" http://127.0.0.1:8000/api/health
#
# The API binds 0.0.0.0 inside its container, so it refuses to start without VMAST_API_TOKEN.
# More workers: `docker-compose up -d --scale worker-2=4`, or `vmast worker` on other
# machines with the same VMAST_DATABASE_URL / VMAST_BROKER_URL / VMAST_STORAGE_URL (+ S3
# credentials): results live in MinIO, so no shared file system is needed.
# See docs/operations.md.
version: "3.8"

x-vmast-env: &vmast-env
  VMAST_DATA_DIR: /data
  VMAST_DATABASE_URL: postgresql+psycopg://vmast:${POSTGRES_PASSWORD:-vmast}@postgres:5432/vmast
  VMAST_BROKER_URL: redis://redis:6379/0
  VMAST_API_TOKEN: ${VMAST_API_TOKEN:-}
  VMAST_HEARTBEAT_S: "2"
  VMAST_STALE_AFTER_S: "30"
  VMAST_MAX_ATTEMPTS: "3"
  VMAST_STORAGE_URL: s3://vmast/data
  VMAST_S3_ENDPOINT_URL: http://minio:9000
  AWS_ACCESS_KEY_ID: ${MINIO_ROOT_USER:-vmast}
  AWS_SECRET_ACCESS_KEY: ${MINIO_ROOT_PASSWORD:-vmast-minio-secret}
  # VMAST_RETENTION_DAYS: "90"      # finished jobs older than this lose their arrays
  # VMAST_RETENTION_MODE: arrays    # or "jobs" to delete them altogether

x-vmast-worker: &vmast-worker
  image: vmast:latest
  command: ["vmast", "worker"]
  environment:
    <<: *vmast-env
    # one job per worker process, computed on one thread (scale with more workers, not threads)
    OMP_NUM_THREADS: "1"
    OPENBLAS_NUM_THREADS: "1"
    MKL_NUM_THREADS: "1"
    NUMBA_NUM_THREADS: "1"
  # no shared volume: results and events are in MinIO, the queue in Redis, rows in PostgreSQL
  depends_on:
    postgres:
      condition: service_healthy
    redis:
      condition: service_healthy
    minio:
      condition: service_healthy
    api:
      condition: service_started
  healthcheck:
    # this container's worker process wrote a heartbeat within stale_after_s
    test: ["CMD", "python", "-m", "worker.health"]
    interval: 15s
    timeout: 10s
    retries: 3
    start_period: 30s
  stop_grace_period: 60s   # SIGTERM lets the worker finish its current job
  restart: unless-stopped

services:
  postgres:
    image: postgres:16-alpine
    environment:
      POSTGRES_USER: vmast
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-vmast}
      POSTGRES_DB: vmast
    volumes:
      - pg-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U vmast -d vmast"]
      interval: 5s
      timeout: 5s
      retries: 20
    restart: unless-stopped

  redis:
    image: redis:7-alpine
    command: ["redis-server", "--appendonly", "yes"]
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 5s
      retries: 20
    restart: unless-stopped

  minio:
    image: minio/minio:latest
    command: ["server", "/data", "--address", ":9000", "--console-address", ":9001"]
    environment:
      MINIO_ROOT_USER: ${MINIO_ROOT_USER:-vmast}
      MINIO_ROOT_PASSWORD: ${MINIO_ROOT_PASSWORD:-vmast-minio-secret}
    volumes:
      - minio-data:/data
    healthcheck:
      test: ["CMD", "mc", "ready", "local"]
      interval: 5s
      timeout: 5s
      retries: 20
    restart: unless-stopped

  api:
    build: .
    image: vmast:latest
    command: ["vmast", "serve", "--host", "0.0.0.0", "--port", "8000", "--workers", "0"]
    environment: *vmast-env
    ports:
      - "${VMAST_PORT:-8000}:8000"
    volumes:
      - vmast-data:/data
    depends_on:
      postgres:
        condition: service_healthy
      redis:
        condition: service_healthy
      minio:
        condition: service_healthy
    healthcheck:
      test: ["CMD-SHELL", "curl -fsS -H \"Authorization: Bearer $$VMAST_API_TOKEN\" http://127.0.0.1:8000/api/health"]
      interval: 10s
      timeout: 5s
      retries: 5
      start_period: 20s
    restart: unless-stopped

  worker-1:
    <<: *vmast-worker

  worker-2:
    <<: *vmast-worker

volumes:
  vmast-data:
  pg-data:
  redis-data:
  minio-data:
