# deploy/compose.yaml -- a whole farm on one host: redis, one api node,
# two workers, nginx in front (TLS off here: plain HTTP on port 8080).
#   mkdir -p secrets && openssl rand -hex 24 > secrets/redis-password
#   printf 'admin submit %s\n' "$(openssl rand -hex 24)" > secrets/tokens
#   docker compose -f deploy/compose.yaml up -d --build
# Not run by the tests (no container engine where they were written).
name: lumatrix

secrets:
  redis-password:
    file: ../secrets/redis-password
  tokens:
    file: ../secrets/tokens

x-node: &node
  build:
    context: ..
    dockerfile: deploy/Containerfile
  image: lumatrix
  restart: on-failure
  stop_grace_period: 30s
  secrets: [redis-password]
  depends_on: [redis]

services:
  redis:
    image: redis:7
    # the committed conf, but listening on the compose network, with the
    # password from the secret
    command: >
      sh -c 'sed -e "s|^bind .*|bind 0.0.0.0|" -e "s|^dir .*|dir /data|"
             -e "s|CHANGE-ME-redis-password|$$(cat /run/secrets/redis-password)|"
             /etc/lumatrix/redis.conf > /tmp/redis.conf && exec redis-server /tmp/redis.conf'
    volumes:
      - ./redis/lumatrix.conf:/etc/lumatrix/redis.conf:ro
      - redis-data:/data
    secrets: [redis-password]
    restart: on-failure

  api:
    <<: *node
    command: [--role, api, --listen, "0.0.0.0:8080", --metrics-listen, "0.0.0.0:9100",
              --redis, "redis://lumatrix:@redis:6379",
              --redis-password-file, /run/secrets/redis-password,
              --token-file, /run/secrets/tokens]
    secrets: [redis-password, tokens]

  worker1: &worker
    <<: *node
    command: [--role, worker, --listen, "127.0.0.1:8080", --redis, "redis://lumatrix:@redis:6379",
              --redis-password-file, /run/secrets/redis-password]
  worker2: *worker

  nginx:
    image: nginx:1.22
    depends_on: [api]
    ports: ["8080:8000"]
    # the committed conf, its upstream pointed at the api service, and
    # plain HTTP on 8000 instead of TLS on 443
    command: >
      sh -c 'sed -e "s|server 127.0.0.1:8080;|server api:8080;|" -e "/server 127.0.0.1:8081;/d"
             -e "/ssl_/d" -e "/listen \\[::\\]/d" -e "s|listen 443 ssl http2;|listen 8000;|"
             /etc/lumatrix/nginx.conf > /etc/nginx/conf.d/default.conf && exec nginx -g "daemon off;"'
    volumes:
      - ./nginx/lumatrix.conf:/etc/lumatrix/nginx.conf:ro

volumes:
  redis-data:
