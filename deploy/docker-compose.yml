# One container per service, from the CUDA image (docker/Dockerfile.cuda); each service takes one GPU.
#   HISLAM_TOKEN=$(head -c 24 /dev/urandom | od -An -tx1 | tr -d ' \n') docker-compose -f deploy/docker-compose.yml up
# CPU only (docker/Dockerfile.cpu, no GPU reservations; a file of its own):
#   docker-compose -f deploy/docker-compose.cpu.yml up
# Clients connect to the tracker on port 50051 with the same token:
#   HISLAM_TOKEN=... hislam_client --server HOST:50051 run --dataset SEQUENCE
# Health checks use the project's hislam_healthcheck (grpc.health.v1; NOT_SERVING until ready and while
# draining).
version: "3.8"

x-service: &service
  image: hislam:cuda
  build:
    context: ..
    dockerfile: docker/Dockerfile.cuda
  restart: unless-stopped
  stop_signal: SIGTERM
  stop_grace_period: 30s  # the services drain calls in flight for --drain-seconds (10) on SIGTERM
  environment:
    HISLAM_TOKEN: ${HISLAM_TOKEN:?set HISLAM_TOKEN to the deployment's bearer token}

services:
  mapper:
    <<: *service
    command: >
      hislam_mapper --listen 0.0.0.0:50052 --device cuda:0
      --config /etc/hislam/tracker_default.yaml --config /etc/hislam/mapper_default.yaml
    healthcheck:
      test: ["CMD", "hislam_healthcheck", "127.0.0.1:50052"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 30s
    deploy:
      resources:
        reservations:
          devices:
            - driver: nvidia
              count: 1
              capabilities: [gpu]

  backend:
    <<: *service
    command: >
      hislam_backend --listen 0.0.0.0:50053 --device cuda:0
      --config /etc/hislam/tracker_default.yaml --config /etc/hislam/mapper_default.yaml
    healthcheck:
      test: ["CMD", "hislam_healthcheck", "127.0.0.1:50053"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 30s
    deploy:
      resources:
        reservations:
          devices:
            - driver: nvidia
              count: 1
              capabilities: [gpu]

  tracker:
    <<: *service
    command: >
      hislam_tracker --listen 0.0.0.0:50051 --device cuda:0 --mapper mapper:50052 --backend backend:50053
      --config /etc/hislam/tracker_default.yaml --config /etc/hislam/mapper_default.yaml
    ports:
      - "50051:50051"
    depends_on:
      mapper:
        condition: service_healthy
      backend:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "hislam_healthcheck", "127.0.0.1:50051"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 30s
    deploy:
      resources:
        reservations:
          devices:
            - driver: nvidia
              count: 1
              capabilities: [gpu]
