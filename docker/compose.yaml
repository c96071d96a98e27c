# astc-swarm across containers: a Zenoh router, the coordinator and 4 agents,
# each a container of its own on one bridge network.  Every process names its
# endpoint explicitly (tcp/...:7447) and none scouts by multicast.
#
#   docker compose -f docker/compose.yaml up --build
#
# The plan lands in the named volume `plan` (see README.md for getting it out).
# To change the number of robots, keep two things in step: the coordinator's
# --robots N, and one agentI service per robot, I = 0..N-1
# (tests/test_netns.py checks this file).  No top-level `name:`, so that
# docker-compose 1.x reads the file too: the project is named after this
# folder (`docker`) unless you pass `-p NAME`.

x-common: &common
  image: astc-swarm:local
  build:
    context: ..
    dockerfile: docker/Dockerfile
  init: true            # a real PID 1 that forwards SIGTERM and reaps
  networks: [swarm]

x-agent: &agent
  <<: *common
  depends_on:
    router:
      condition: service_healthy
  restart: "no"

services:
  router:
    <<: *common
    entrypoint: ["python", "/opt/astc/router.py"]
    command: ["--listen", "tcp/0.0.0.0:7447"]
    ports:
      - "7447:7447"     # agents on other machines connect to tcp/<this host>:7447
    healthcheck:
      test: ["CMD", "python", "-c",
             "import socket; socket.create_connection(('127.0.0.1', 7447), 2).close()"]
      interval: 2s
      timeout: 3s
      retries: 15
      start_period: 2s

  coordinator:
    <<: *common
    depends_on:
      router:
        condition: service_healthy
    command: ["run", "--map", "office", "--robots", "4", "--no-spawn",
              "--run-id", "compose", "--connect", "tcp/router:7447", "--out", "/out"]
    volumes:
      - plan:/out
    restart: "no"

  agent0:
    <<: *agent
    command: ["agent", "--connect", "tcp/router:7447", "--run", "compose", "--robot", "0"]

  agent1:
    <<: *agent
    command: ["agent", "--connect", "tcp/router:7447", "--run", "compose", "--robot", "1"]

  agent2:
    <<: *agent
    command: ["agent", "--connect", "tcp/router:7447", "--run", "compose", "--robot", "2"]

  agent3:
    <<: *agent
    command: ["agent", "--connect", "tcp/router:7447", "--run", "compose", "--robot", "3"]

volumes:
  plan:

networks:
  swarm:
