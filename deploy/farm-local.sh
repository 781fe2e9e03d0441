#!/bin/bash
# deploy/farm-local.sh -- a whole Lumatrix farm on this machine, in one
# command, from the committed files (README "Running a farm"):
#   Redis      deploy/redis/lumatrix.conf (its port, folder and the farm
#              user's password replaced: a fresh random password)
#   api node   lumatrixd --role api, with generated tokens (--token-file)
#   workers    N x lumatrixd --role worker --threads 1 (default N = 2)
#   nginx      deploy/nginx/lumatrix.conf in front of the api node, HTTPS
#              with a self-signed certificate made here (openssl)
# It prints the URLs and the tokens, writes them to DIR/farm.env, and
# stops everything on Ctrl-C (or SIGTERM).  Nothing is installed and
# nothing outside DIR is written; every process listens on 127.0.0.1.
#
#   deploy/farm-local.sh [--workers N] [--port P] [--dir DIR] [--build DIR]
#     --workers N  workers (default 2), each --threads 1 --render-threads 1
#     --port P     nginx's HTTPS port (default 8443); Redis, the api node,
#                  the workers and nginx's HTTP redirect take P+1 .. P+3+N
#     --dir DIR    scratch folder (default: a new one under /tmp, removed
#                  at the end); logs are DIR/*.log
#     --build DIR  where lumatrixd and lumatrix are (default: build/)
set -euo pipefail

here=$(cd "$(dirname "$0")/.." && pwd)
workers=2
port=8443
dir=""
build="$here/build"
usage() { sed -n '2,23p' "$0" | sed 's/^# \{0,1\}//'; }
while [ $# -gt 0 ]; do
	case "$1" in
	--workers) workers=${2:?--workers needs a count}; shift 2 ;;
	--port) port=${2:?--port needs a port}; shift 2 ;;
	--dir) dir=${2:?--dir needs a folder}; shift 2 ;;
	--build) build=${2:?--build needs a folder}; shift 2 ;;
	-h | --help) usage; exit 0 ;;
	*) echo "farm-local.sh: unknown argument '$1' (--help)" >&2; exit 2 ;;
	esac
done
case "$workers" in '' | *[!0-9]*) echo "farm-local.sh: --workers: expected a count, got '$workers'" >&2; exit 2 ;; esac
case "$port" in '' | *[!0-9]*) echo "farm-local.sh: --port: expected a port, got '$port'" >&2; exit 2 ;; esac
if [ "$workers" -lt 1 ] || [ "$workers" -gt 64 ]; then
	echo "farm-local.sh: --workers: expected 1..64, got $workers" >&2
	exit 2
fi
if [ "$port" -lt 1024 ] || [ $((port + 3 + workers)) -gt 65535 ]; then
	echo "farm-local.sh: --port: expected 1024..$((65535 - 3 - workers)), got $port" >&2
	exit 2
fi
for bin in "$build/lumatrixd" "$build/lumatrix"; do
	[ -x "$bin" ] || { echo "farm-local.sh: no $bin: run 'make build' first (or --build DIR)" >&2; exit 2; }
done
for tool in redis-server openssl nginx; do
	command -v "$tool" >/dev/null || [ -x "/usr/sbin/$tool" ] ||
		{ echo "farm-local.sh: no $tool: deploy/install-deps.sh installs it" >&2; exit 2; }
done
nginx_bin=$(command -v nginx || echo /usr/sbin/nginx)

redis_port=$((port + 1))
api_port=$((port + 2))
http_port=$((port + 3))
# a port something already listens on would make a node fail later, less clearly
for p in "$port" "$redis_port" "$api_port" "$http_port" $(seq $((port + 4)) $((port + 3 + workers))); do
	if (exec 3<>"/dev/tcp/127.0.0.1/$p") 2>/dev/null; then
		echo "farm-local.sh: port $p is taken (ports $port..$((port + 3 + workers)) are needed): try --port" >&2
		exit 2
	fi
done

remove_dir=0
if [ -z "$dir" ]; then
	dir=$(mktemp -d /tmp/lumatrix-farm.XXXXXX)
	remove_dir=1
fi
mkdir -p "$dir"
dir=$(cd "$dir" && pwd)
chmod 755 "$dir"

pids=()
names=()
stopping=0
stop_all() {
	[ "$stopping" = 1 ] && return
	stopping=1
	trap - INT TERM EXIT
	echo "farm-local.sh: stopping" >&2
	# nginx first (no new requests), then the workers and the api node
	# (SIGTERM: a job being rendered is left in Redis), Redis last
	for ((i = ${#pids[@]} - 1; i >= 0; i--)); do
		kill -TERM "${pids[$i]}" 2>/dev/null || true
	done
	for ((i = ${#pids[@]} - 1; i >= 0; i--)); do
		for _ in $(seq 50); do kill -0 "${pids[$i]}" 2>/dev/null || break; sleep 0.1; done
		kill -KILL "${pids[$i]}" 2>/dev/null || true
		wait "${pids[$i]}" 2>/dev/null || true
	done
	if [ "$remove_dir" = 1 ]; then rm -rf "$dir"; fi
	echo "farm-local.sh: stopped" >&2
}
trap 'stop_all; exit 130' INT
trap 'stop_all; exit 143' TERM
trap 'stop_all' EXIT

# each process dies with this script, even a SIGKILLed one (setpriv's
# parent-death signal), so nothing is ever left running
pdeath=()
if setpriv --help 2>&1 | grep -q -- --pdeathsig; then pdeath=(setpriv --pdeathsig TERM); fi
start() { # NAME LOG COMMAND...: in the background, remembered for stop_all
	local name=$1 log=$2
	shift 2
	"${pdeath[@]}" "$@" >"$log" 2>&1 &
	pids+=($!)
	names+=("$name")
}

http_status() { # PORT PATH: the status of a plain GET, or 000
	local reply
	reply=$( (exec 3<>"/dev/tcp/127.0.0.1/$1" &&
		printf 'GET %s HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n' "$2" >&3 &&
		head -c 12 <&3) 2>/dev/null || true)
	echo "${reply:9:3}" | grep -E '^[0-9]{3}$' || echo 000
}

wait_up() { # NAME PORT: until /healthz answers 200 (a minute at most)
	for _ in $(seq 600); do
		[ "$(http_status "$2" /healthz)" = 200 ] && return 0
		sleep 0.1
	done
	echo "farm-local.sh: $1 did not come up on port $2 (see $dir/$1.log)" >&2
	exit 1
}

# secrets: the farm user's Redis password and the two tokens
umask 077
openssl rand -hex 24 >"$dir/redis-password"
submit_token=$(openssl rand -hex 24)
read_token=$(openssl rand -hex 24)
printf 'operator submit %s\nviewer read %s\n' "$submit_token" "$read_token" >"$dir/tokens"
umask 022

# Redis from the committed config
sed -e "s|^port .*|port $redis_port|" -e "s|^dir .*|dir $dir|" \
	-e "s|CHANGE-ME-redis-password|$(cat "$dir/redis-password")|" \
	"$here/deploy/redis/lumatrix.conf" >"$dir/redis.conf"
chmod 600 "$dir/redis.conf"
start redis "$dir/redis.log" redis-server "$dir/redis.conf"

url="redis://lumatrix:@127.0.0.1:$redis_port"
start api "$dir/api.log" "$build/lumatrixd" --role api --listen "127.0.0.1:$api_port" \
	--redis "$url" --redis-password-file "$dir/redis-password" --token-file "$dir/tokens" \
	--web-dir "$here/server/web"
for ((k = 0; k < workers; k++)); do
	start "worker$k" "$dir/worker$k.log" "$build/lumatrixd" --role worker \
		--listen "127.0.0.1:$((port + 4 + k))" --redis "$url" \
		--redis-password-file "$dir/redis-password" --threads 1 --render-threads 1
done
wait_up api "$api_port"
for ((k = 0; k < workers; k++)); do wait_up "worker$k" $((port + 4 + k)); done

# nginx from the committed config: this api node upstream, the scratch
# folder for its logs, the self-signed certificate, loopback listeners
mkdir -p "$dir/nginx"
openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days 7 \
	-subj /CN=localhost -addext "subjectAltName=DNS:localhost,IP:127.0.0.1" \
	-keyout "$dir/nginx/key.pem" -out "$dir/cert.pem" 2>"$dir/openssl.log"
cp "$dir/cert.pem" "$dir/nginx/cert.pem"
sed -e "s|server 127.0.0.1:8080;|server 127.0.0.1:$api_port;|" -e '/server 127.0.0.1:8081;/d' \
	-e "s|/var/log/nginx|$dir/nginx|" -e '/listen \[::\]/d' \
	-e "s|listen 443 ssl[^;]*;|listen 127.0.0.1:$port ssl;|" \
	-e "s|listen 80;|listen 127.0.0.1:$http_port;|" \
	-e "s|ssl_certificate .*;|ssl_certificate $dir/nginx/cert.pem;|" \
	-e "s|ssl_certificate_key .*;|ssl_certificate_key $dir/nginx/key.pem;|" \
	"$here/deploy/nginx/lumatrix.conf" >"$dir/nginx/site.conf"
if ! grep -q "listen 127.0.0.1:$port ssl;" "$dir/nginx/site.conf"; then
	echo "farm-local.sh: deploy/nginx/lumatrix.conf has no 'listen 443 ssl' line to replace" >&2
	exit 1
fi
grep -q 'http2' "$dir/nginx/site.conf" || true
{
	echo 'daemon off;'
	echo 'master_process off;'
	echo "pid $dir/nginx/nginx.pid;"
	echo "error_log $dir/nginx/error.log info;"
	echo 'events { worker_connections 1024; }'
	echo 'http {'
	for t in client_body proxy fastcgi uwsgi scgi; do echo "${t}_temp_path $dir/nginx/$t;"; done
	echo "include $dir/nginx/site.conf;"
	echo '}'
} >"$dir/nginx/nginx.conf"
ngx=("$nginx_bin" -p "$dir/nginx" -c "$dir/nginx/nginx.conf" -e "$dir/nginx/error.log")
if [ "$(id -u)" = 0 ]; then # nginx as nobody, never as root
	chown -R nobody:nogroup "$dir/nginx"
	ngx=(setpriv --reuid=nobody --regid=nogroup --clear-groups --pdeathsig TERM "${ngx[@]}")
	pdeath_saved=("${pdeath[@]}")
	pdeath=()
fi
start nginx "$dir/nginx.log" "${ngx[@]}"
if [ -n "${pdeath_saved+x}" ]; then pdeath=("${pdeath_saved[@]}"); fi
for _ in $(seq 100); do
	[ "$(http_status "$http_port" /healthz)" = 301 ] && break
	kill -0 "${pids[-1]}" 2>/dev/null || { echo "farm-local.sh: nginx failed:" >&2; cat "$dir/nginx.log" "$dir/nginx/error.log" >&2 2>/dev/null; exit 1; }
	sleep 0.1
done

base="https://127.0.0.1:$port"
cat >"$dir/farm.env" <<EOF
LUMATRIX_SERVER=$base
LUMATRIX_CACERT=$dir/cert.pem
LUMATRIX_TOKEN=$submit_token
LUMATRIX_READ_TOKEN=$read_token
LUMATRIX_API=http://127.0.0.1:$api_port
EOF
cat <<EOF
Lumatrix farm on this machine: Redis, 1 api node, $workers worker(s), nginx (HTTPS)
  console  $base/   (self-signed certificate: $dir/cert.pem)
  API      $base/v1/jobs   $base/v1/workers
  tokens   operator (submit): $submit_token
           viewer (read):     $read_token
  try      export LUMATRIX_TOKEN=$submit_token
           $build/lumatrix submit --server $base --cacert $dir/cert.pem cornell -o cornell.png
           $build/lumatrix workers --server $base --cacert $dir/cert.pem
  logs     $dir/*.log, $dir/nginx/error.log   (settings: $dir/farm.env)
Ctrl-C stops everything.
EOF

# until Ctrl-C, or one of them exits
while :; do
	for ((i = 0; i < ${#pids[@]}; i++)); do
		if ! kill -0 "${pids[$i]}" 2>/dev/null; then
			echo "farm-local.sh: ${names[$i]} exited (see $dir/${names[$i]}.log)" >&2
			exit 1
		fi
	done
	sleep 1
done
