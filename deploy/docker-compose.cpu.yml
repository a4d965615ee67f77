# CPU-only variant of docker-compose.yml (the CPU image, no GPU reservations, the demo's lighter settings).
# A file of its own rather than an override, because Compose merges device lists and cannot drop the GPU
# reservations of the base file:
#   HISLAM_TOKEN=... docker-compose -f deploy/docker-compose.cpu.yml up
version: "3.8"

x-service: &service
  image: hislam:cpu
  build:
    context: ..
    dockerfile: docker/Dockerfile.cpu
  restart: unless-stopped
  stop_signal: SIGTERM
  stop_grace_period: 30s
  environment:
    HISLAM_TOKEN: ${HISLAM_TOKEN:?set HISLAM_TOKEN to the deployment's bearer token}
    OMP_NUM_THREADS: "2"

services:
  mapper:
    <<: *service
    command: hislam_mapper --listen 0.0.0.0:50052 --device cpu --config /etc/hislam/demo_cpu.yaml
    healthcheck:
      test: ["CMD", "hislam_healthcheck", "127.0.0.1:50052"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 30s

  backend:
    <<: *service
    command: hislam_backend --listen 0.0.0.0:50053 --device cpu --config /etc/hislam/demo_cpu.yaml
    healthcheck:
      test: ["CMD", "hislam_healthcheck", "127.0.0.1:50053"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 30s

  tracker:
    <<: *service
    command: >
      hislam_tracker --listen 0.0.0.0:50051 --device cpu --mapper mapper:50052 --backend backend:50053
      --config /etc/hislam/demo_cpu.yaml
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
