# clothlayer: one image for the API and the workers (the command differs).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    CLOTHLAYER_DATA_DIR=/data \
    CLOTHLAYER_STORE_DIR=/store \
    CLOTHLAYER_ANNY_CACHE_DIR=/cache/anny \
    CLOTHLAYER_WARP_CACHE_PATH=/cache/warp \
    ANNY_CACHE_DIR=/cache/anny \
    WARP_CACHE_PATH=/cache/warp

RUN apt-get update && apt-get install -y --no-install-recommends curl libgomp1 \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /srv/clothlayer
# The CPU build of torch first (a bare "torch" would pull the multi-gigabyte CUDA build).
RUN pip install --index-url https://download.pytorch.org/whl/cpu torch==2.13.0
COPY pyproject.toml README.md ./
COPY clothlayer ./clothlayer
COPY app ./app
COPY workers ./workers
COPY models_store ./models_store
COPY alembic.ini openapi.yaml ./
RUN pip install ".[sim]"

RUN useradd --system --uid 1000 clothlayer && mkdir -p /data /store /cache \
    && chown -R clothlayer /data /store /cache
USER clothlayer
EXPOSE 8000

HEALTHCHECK --interval=15s --timeout=5s --start-period=30s --retries=3 \
    CMD curl -fsS http://127.0.0.1:8000/healthz || exit 1

# Migrate, then serve. Workers override the command (see docker-compose.yml).
CMD ["sh", "-c", "alembic upgrade head && uvicorn 'app.main:create_app' --factory --host 0.0.0.0 --port 8000 --workers ${API_PROCESSES:-2} --proxy-headers"]
