# The stack as services on one host network: a zenoh router, the simulator, two
# agents and the ground station's live monitor. Plan and upload from the host (or
# `docker compose run gs mc-gs upload ...`), then `mc-gs start`.
name: multicover
x-common: &common
  image: multicover:latest
  build: {context: .., dockerfile: docker/Dockerfile}
  network_mode: host
  restart: unless-stopped
x-agent: &agent                 # the control loop in the real-time class: a user needs an rtprio limit for it
  <<: *common
  ulimits: {rtprio: 20}
  depends_on: [router, sim]
services:
  router:
    <<: *common
    command: ["mc-router", "--listen", "tcp/127.0.0.1:7447"]
  sim:
    <<: *common
    command: ["mc-sim", "--scene", "scenes/paper.yaml", "--vehicles", "2", "--out", "/home/multicover/runs/sim",
              "--connect", "tcp/127.0.0.1:7447"]
    depends_on: [router]
  leader:
    <<: *agent
    command: ["mc-agent", "--id", "1", "--role", "leader", "--rt-priority", "20", "--connect", "tcp/127.0.0.1:7447"]
  follower:
    <<: *agent
    command: ["mc-agent", "--id", "2", "--role", "follower", "--rt-priority", "20", "--connect",
              "tcp/127.0.0.1:7447"]
  gs:
    <<: *common
    command: ["mc-gs", "status", "--follow", "--connect", "tcp/127.0.0.1:7447"]
    depends_on: [router]
