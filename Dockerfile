# ltdom service image: the learner, the reward service, a cell's actor and the Rerun viewer all run from it.
# It installs the project the way the README does (`make` creates .venv and pip-installs the project with its
# pinned dependencies); EXTRAS=hw adds the hardware drivers for a real cell (docker-compose.hardware.yml).
FROM python:3.11-slim-bookworm

ARG EXTRAS=""
# optional: a package index for the CPU build of torch (pip reads these as environment variables)
ARG PIP_INDEX_URL
ARG PIP_EXTRA_INDEX_URL
ENV PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    OMP_NUM_THREADS=1

RUN apt-get update \
    && apt-get install -y --no-install-recommends make libgl1 libglib2.0-0 \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /app
# dependencies first, so that a code change does not reinstall torch
COPY pyproject.toml Makefile README.md ./
RUN mkdir -p actor learner reward hardware shared ltdom \
    && make PY=python3 .venv/.installed \
    && if [ -n "$EXTRAS" ]; then .venv/bin/pip install -e ".[${EXTRAS}]"; fi
COPY . .
RUN .venv/bin/pip install --no-deps -e . \
    && .venv/bin/python -c "from shared.viz import disable_analytics; print('rerun analytics off:', disable_analytics())"

ENV PATH="/app/.venv/bin:${PATH}"
# 8000: learner HTTP API; 9090/9876: Rerun web viewer and its gRPC proxy
EXPOSE 8000 9090 9876
CMD ["ltdom", "--help"]
