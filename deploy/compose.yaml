# Three skyhold replicas sharing their sessions through Redis, behind nginx
# routing by x-skyhold-route (deploy/nginx/skyhold.conf). The image is the
# one `make image` builds (localhost/skyhold:latest); nothing here is pulled
# but nginx and Redis. From this directory: `podman-compose up -d` or
# `docker compose up -d`, then clients connect to 127.0.0.1:50051.
# docs/deployment.md says what a replica's failure costs.
name: skyhold

# What every replica is; each names itself below. The sessions are in
# Redis, so a replica has no volume: any replica serves any session.
x-replica: &replica
  image: localhost/skyhold:latest
  read_only: true
  user: "65534:65534"
  restart: unless-stopped
  depends_on: [redis]
  # The image's grace period (5 s) after a 2 s drain delay, inside this.
  stop_grace_period: 15s

services:
  skyhold-0:
    <<: *replica
    environment:
      SKYHOLD_REPLICA_NAME: skyhold-0
      SKYHOLD_STATE_URL: redis://redis:6379/0
      SKYHOLD_DRAIN_DELAY: 2s
  skyhold-1:
    <<: *replica
    environment:
      SKYHOLD_REPLICA_NAME: skyhold-1
      SKYHOLD_STATE_URL: redis://redis:6379/0
      SKYHOLD_DRAIN_DELAY: 2s
  skyhold-2:
    <<: *replica
    environment:
      SKYHOLD_REPLICA_NAME: skyhold-2
      SKYHOLD_STATE_URL: redis://redis:6379/0
      SKYHOLD_DRAIN_DELAY: 2s
  redis:
    image: docker.io/library/redis:7
    restart: unless-stopped
    # An append-only file fsynced every second: a Redis crash loses about
    # a second of commits (clients that replay re-send them).
    command: ["redis-server", "--appendonly", "yes", "--appendfsync", "everysec"]
    volumes:
      - redis:/data
  nginx:
    image: docker.io/library/nginx:1.26
    restart: unless-stopped
    depends_on: [skyhold-0, skyhold-1, skyhold-2]
    ports:
      - "127.0.0.1:50051:50051"
    volumes:
      # In place of the image's default server.
      - ./nginx/skyhold.conf:/etc/nginx/conf.d/default.conf:ro

volumes:
  redis:
