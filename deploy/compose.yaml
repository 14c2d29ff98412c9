# Three skyhold replicas, each on its own state volume, behind nginx routing
# by x-skyhold-route (deploy/nginx/skyhold.conf). The image is the one
# `make image` builds (localhost/skyhold:latest); nothing here is pulled but
# nginx. From this directory: `podman-compose up -d` or `docker compose up -d`,
# then clients connect to 127.0.0.1:50051. docs/deployment.md says what a
# replica's failure costs.
name: skyhold

# What every replica is; each names itself and has its own volume below.
x-replica: &replica
  image: localhost/skyhold:latest
  read_only: true
  user: "65534:65534"
  restart: unless-stopped
  # The image's grace period (5 s) after a 2 s drain delay, inside this.
  stop_grace_period: 15s

services:
  skyhold-0:
    <<: *replica
    environment:
      SKYHOLD_REPLICA_NAME: skyhold-0
      SKYHOLD_DRAIN_DELAY: 2s
    volumes:
      - skyhold-0:/var/lib/skyhold
  skyhold-1:
    <<: *replica
    environment:
      SKYHOLD_REPLICA_NAME: skyhold-1
      SKYHOLD_DRAIN_DELAY: 2s
    volumes:
      - skyhold-1:/var/lib/skyhold
  skyhold-2:
    <<: *replica
    environment:
      SKYHOLD_REPLICA_NAME: skyhold-2
      SKYHOLD_DRAIN_DELAY: 2s
    volumes:
      - skyhold-2:/var/lib/skyhold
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
  skyhold-0:
  skyhold-1:
  skyhold-2:
