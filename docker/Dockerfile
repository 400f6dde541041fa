# multicover: one image for every process (router, simulator, agents, ground station).
FROM python:3.11-slim
WORKDIR /opt/multicover
COPY pyproject.toml README.md ./
COPY protocol protocol
COPY ground_station ground_station
COPY uav_agent uav_agent
COPY simulator simulator
COPY scenes scenes
RUN pip install --no-cache-dir . && useradd --create-home multicover
USER multicover
ENV MC_DATA=/home/multicover/data
CMD ["mc-demo", "--lockstep", "--out", "/home/multicover/runs/demo"]
