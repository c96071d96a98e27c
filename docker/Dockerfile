# astc-swarm in a container: one image for the Zenoh router, the coordinator
# and the agents (compose.yaml runs each as a container of its own).
#
#   docker build -f docker/Dockerfile -t astc-swarm:local .      # from the repo root
#   docker run --rm astc-swarm:local maps
#
# The build context is the repository root; only the packages, pyproject.toml,
# README.md (the package's readme) and the router script are copied in.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_ROOT_USER_ACTION=ignore \
    MPLBACKEND=Agg

WORKDIR /src
COPY pyproject.toml README.md ./
COPY stc ./stc
COPY agents ./agents
COPY protocol ./protocol
COPY coordinator ./coordinator
COPY outputs ./outputs
COPY sim ./sim
COPY bench ./bench
COPY cli ./cli
# A regular (not editable) install: the source tree can go afterwards.
RUN pip install . \
 && cd / && rm -rf /src \
 && astc-swarm maps > /dev/null

COPY docker/router.py /opt/astc/router.py

# Run as an unprivileged user; /out is where the coordinator writes plan.json
# (compose mounts a named volume there, which takes this ownership).
RUN useradd --create-home --uid 10001 --shell /usr/sbin/nologin astc \
 && mkdir /out && chown astc:astc /out
USER astc
WORKDIR /home/astc

# Zenoh's default port; the router listens there (see compose.yaml).
EXPOSE 7447

ENTRYPOINT ["astc-swarm"]
CMD ["--help"]
