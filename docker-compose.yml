# Production layout: the same code as `clothlayer serve`, on PostgreSQL and Redis by settings.
# Scale out with more workers (on this or other machines) against the same Redis, database and
# shared store volume:  docker compose up -d --scale worker=4
# With object storage instead of the shared volumes (MinIO here; any S3 endpoint by settings):
#   CLOTHLAYER_S3_BUCKET=clothlayer CLOTHLAYER_S3_ENDPOINT_URL=http://minio:9000 \
#   MINIO_ROOT_PASSWORD=<secret> docker compose --profile s3 up -d --scale worker=4
# The data and store volumes then hold only each container's caches (docs/operations.md).
x-clothlayer-env: &clothlayer-env
  CLOTHLAYER_ENVIRONMENT: production
  CLOTHLAYER_DATABASE_URL: postgresql+psycopg2://clothlayer:${POSTGRES_PASSWORD:-change-me}@postgres:5432/clothlayer
  CLOTHLAYER_BROKER_URL: redis://redis:6379/0
  CLOTHLAYER_SECRET_KEY: ${CLOTHLAYER_SECRET_KEY:?set CLOTHLAYER_SECRET_KEY to a long random string}
  CLOTHLAYER_DATA_DIR: /data
  CLOTHLAYER_STORE_DIR: /store
  CLOTHLAYER_MAX_UPLOAD_BYTES: "17179869184"
  # Longer than the longest training step between two heartbeats; re-delivery after a worker
  # death comes from the lease + reaper, so this only bounds Redis' own re-delivery.
  CLOTHLAYER_BROKER_VISIBILITY_TIMEOUT: "7200"
  CLOTHLAYER_JOB_LEASE_SECONDS: "120"
  CLOTHLAYER_JOB_HEARTBEAT_SECONDS: "15"
  # Empty (the default): the local volumes. Set the bucket and endpoint to use object storage.
  CLOTHLAYER_S3_BUCKET: ${CLOTHLAYER_S3_BUCKET:-}
  CLOTHLAYER_S3_ENDPOINT_URL: ${CLOTHLAYER_S3_ENDPOINT_URL:-}
  CLOTHLAYER_S3_ACCESS_KEY_ID: ${CLOTHLAYER_S3_ACCESS_KEY_ID:-${MINIO_ROOT_USER:-}}
  CLOTHLAYER_S3_SECRET_ACCESS_KEY: ${CLOTHLAYER_S3_SECRET_ACCESS_KEY:-${MINIO_ROOT_PASSWORD:-}}

services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: clothlayer
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-change-me}
      POSTGRES_DB: clothlayer
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U clothlayer -d clothlayer"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  redis:
    image: redis:7
    # The job rows are the truth; the reaper re-sends what a Redis restart loses, so Redis
    # needs no persistence. Keep AOF on anyway to shorten recovery.
    command: ["redis-server", "--appendonly", "yes"]
    volumes:
      - redisdata:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  # S3-compatible object storage for uploads, canonical arrays, results and the model store
  # (profile "s3"); minio-bucket creates the bucket once MinIO is up.
  minio:
    image: minio/minio:RELEASE.2025-09-07T16-13-09Z
    profiles: ["s3"]
    command: ["server", "/data", "--console-address", ":9001"]
    environment:
      MINIO_ROOT_USER: ${MINIO_ROOT_USER:-clothlayer}
      MINIO_ROOT_PASSWORD: ${MINIO_ROOT_PASSWORD:?set MINIO_ROOT_PASSWORD with the s3 profile}
    volumes:
      - miniodata:/data
    healthcheck:
      test: ["CMD", "mc", "ready", "local"]
      interval: 5s
      timeout: 5s
      retries: 20
    restart: unless-stopped

  minio-bucket:
    image: minio/mc:RELEASE.2025-08-13T08-35-41Z
    profiles: ["s3"]
    environment:
      MINIO_ROOT_USER: ${MINIO_ROOT_USER:-clothlayer}
      MINIO_ROOT_PASSWORD: ${MINIO_ROOT_PASSWORD:-}
      BUCKET: ${CLOTHLAYER_S3_BUCKET:-clothlayer}
    entrypoint: ["/bin/sh", "-c"]
    command:
      - >-
        mc alias set local http://minio:9000 "$$MINIO_ROOT_USER" "$$MINIO_ROOT_PASSWORD" &&
        mc mb --ignore-existing "local/$$BUCKET"
    depends_on:
      minio: {condition: service_healthy}

  api:
    build: .
    image: clothlayer:latest
    environment: *clothlayer-env
    ports:
      - "8000:8000"
    volumes:
      - data:/data
      - store:/store
    depends_on:
      postgres: {condition: service_healthy}
      redis: {condition: service_healthy}
      minio-bucket: {condition: service_completed_successfully, required: false}
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8000/readyz"]
      interval: 10s
      timeout: 5s
      retries: 6
      start_period: 30s
    restart: unless-stopped

  worker:
    image: clothlayer:latest
    environment: *clothlayer-env
    command: ["celery", "-A", "workers.celery_app", "worker", "--concurrency=1",
              "-Q", "default,synthesis,simulation", "--without-gossip", "--loglevel=INFO"]
    volumes:
      - data:/data
      - store:/store
      - corecache:/cache
    depends_on:
      api: {condition: service_healthy}
    healthcheck:
      test: ["CMD-SHELL", "celery -A workers.celery_app inspect ping -d celery@$$HOSTNAME -t 5"]
      interval: 30s
      timeout: 15s
      retries: 3
      start_period: 60s
    stop_grace_period: 60s
    restart: unless-stopped

volumes:
  pgdata:
  redisdata:
  data:
  store:
  corecache:
  miniodata:
