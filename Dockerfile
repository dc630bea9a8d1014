# VMAST service image: the API (`vmast serve`) and the workers (`vmast worker`) share it.
# Build: docker build -t vmast .      Run everything: docker-compose up -d (see docs/operations.md)
FROM python:3.11-slim

ENV PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    VMAST_DATA_DIR=/data

# curl for the API health check
RUN apt-get update \
 && apt-get install -y --no-install-recommends curl \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /app
# dependencies first (cached while only the sources change)
COPY pyproject.toml README.md ./
RUN mkdir -p vmast backend worker && touch vmast/__init__.py backend/__init__.py worker/__init__.py \
 && pip install ".[scale]" \
 && pip uninstall -y vmast
COPY vmast ./vmast
COPY backend ./backend
COPY worker ./worker
COPY frontend ./frontend
COPY examples ./examples
# editable, so that the dashboard (frontend/) and the demo's examples/ are found beside the code
RUN pip install --no-deps -e . \
 && useradd --create-home --uid 10001 vmast \
 && mkdir -p /data && chown vmast:vmast /data

USER vmast
VOLUME ["/data"]
EXPOSE 8000
CMD ["vmast", "serve", "--host", "0.0.0.0", "--port", "8000", "--workers", "0"]
