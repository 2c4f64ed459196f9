# gaiarel job service: API under /api (docs at /docs), runs persisted in the /data volume.
#
# The server binds 0.0.0.0 inside the container. Protect writes with a token and name the hosts you serve:
#   docker run -p 8000:8000 -v gaiarel-data:/data \
#     -e GAIAREL_API_TOKEN="$(openssl rand -hex 32)" \
#     -e GAIAREL_TRUSTED_HOSTS=localhost,127.0.0.1,gaiarel.example.org gaiarel
# Without GAIAREL_API_TOKEN anyone reaching the port may submit and delete runs (reads are always open) and
# the server logs a warning at start-up. Run limits: GAIAREL_MAX_SOURCES, GAIAREL_MAX_OBSERVATIONS,
# GAIAREL_MAX_MEMORY_GIB, GAIAREL_RUN_TIME_LIMIT_S, GAIAREL_MAX_QUEUED_RUNS (README, "Running it for others").
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1

WORKDIR /opt/gaiarel
COPY pyproject.toml README.md ./
COPY core ./core
COPY app ./app
# The shipped runs and study are package data of app (app/data/runs): `pip install .` installs them and the
# server lists them by default (GAIAREL_STATIC_RUNS_DIR overrides the folder).
RUN pip install . \
    && useradd --create-home --uid 10001 gaiarel \
    && mkdir -p /data \
    && chown gaiarel /data

ENV GAIAREL_DATA_DIR=/data
VOLUME ["/data"]
USER gaiarel
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s \
    CMD python -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/health', timeout=4)"
CMD ["gaiarel", "serve", "--host", "0.0.0.0"]
