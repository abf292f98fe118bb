# syntax=docker/dockerfile:1
# One image for every reachgate process; each compose service sets its own `command`.
# Build from the repository root:  docker build -f deploy/Dockerfile -t reachgate:dev .
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

# libglib2.0-0: opencv-python-headless loads it at import time on slim images.
RUN apt-get update \
    && apt-get install -y --no-install-recommends libglib2.0-0 \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /src
COPY pyproject.toml README.md ./
COPY contracts ./contracts
COPY services ./services
COPY shared ./shared
# The reach gate's compiled kernels (numba, ~10 s to compile) are compiled at build, from
# the installed package (`cd /`: not /src, whose paths the cache would be keyed to), into
# a cache the unprivileged user owns (it loads it at start, and rewrites it on another
# CPU): site-packages is read-only to it and it has no home for numba's default cache.
ENV NUMBA_CACHE_DIR=/var/cache/reachgate/numba
# The services' dependencies only (pyproject `dependencies`): no extras, so no plotting
# library, no rich, no scipy (tests/deploy/test_install.py reads this line).
RUN pip install . && rm -rf /src && cd / && python -m services.reach.warm

# Unprivileged: a gate needs the network and its config, nothing else.
RUN useradd --system --uid 10001 --no-create-home --shell /usr/sbin/nologin reachgate \
    && mkdir -p /etc/reachgate \
    && chown -R reachgate /var/cache/reachgate
USER reachgate
WORKDIR /tmp

CMD ["reachgate", "--help"]
