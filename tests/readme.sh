#!/usr/bin/env bash
# tests/readme.sh BUILD -- runs the shell examples of README.md and
# docs/http-api.md as a reader pastes them, against a daemon started for
# them (tests/test_first.c, first_readme_commands_run).
#
# Every ```sh block runs in its own bash (-e -o pipefail: a failing
# command fails the block), in a scratch folder whose build/ is BUILD,
# with the daemon's address for localhost:8080.  Not run: `make ...`
# lines (the build is there) and the lines that start the daemon at
# 8080/9000 (this script starts it), except in the access-control block,
# whose own daemon (token file, metrics address) runs on ports of its own
# and is stopped at the block's end.  Ids come from the commands
# themselves (id=$(curl ... | jq -r .id)), as a reader's would.
# Prints "block FILE:N ok" per block; exit 1 at the first failing block,
# with its script and output.
set -euo pipefail
B=$(cd "${1:-build}" && pwd)
SRC=$(cd "$(dirname "$0")/.." && pwd)
free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
P=$(free_port); P2=$(free_port); P3=$(free_port)
W=$(mktemp -d "${TMPDIR:-/tmp}/readme.XXXXXX")
ln -s "$B" "$W/build"
"$B/lumatrixd" --listen "127.0.0.1:$P" --log-level warn > "$W/daemon.log" 2>&1 &
DPID=$!
trap 'kill $DPID 2>/dev/null; wait $DPID 2>/dev/null; rm -rf "$W"' EXIT
for i in $(seq 300); do curl -s -o /dev/null "127.0.0.1:$P/healthz" && break; sleep 0.1; done
n=0
for f in README.md docs/http-api.md; do
  python3 - "$SRC/$f" "$W/$(basename "$f")" <<'PY'
import re, sys
text = open(sys.argv[1]).read()
for k, m in enumerate(re.finditer(r'^```sh\n(.*?)^```', text, re.S | re.M)):
    # a command continued with a backslash is one line here, so that a
    # skipped command is skipped whole
    open('%s.%d.sh' % (sys.argv[2], k + 1), 'w').write(m.group(1).replace('\\\n', ' '))
PY
  for blk in "$W/$(basename "$f")".*.sh; do
    [ -e "$blk" ] || continue
    k=${blk%.sh}; k=${k##*.}
    if grep -q -- '--token-file' "$blk"; then
      # the access-control block: its own daemon on ports of its own
      sed -e "s/0\.0\.0\.0:8080/127.0.0.1:$P2/g; s/localhost:8080/127.0.0.1:$P2/g" \
          -e "s/127\.0\.0\.1:9100/127.0.0.1:$P3/g" "$blk" > "$blk.run"
      echo 'kill $(jobs -p) 2>/dev/null; wait 2>/dev/null || true' >> "$blk.run"
    else
      { grep -v -E '^(make |build/lumatrixd |lumatrixd )' "$blk" || true; } |
        sed -e "s/localhost:8080/127.0.0.1:$P/g; s/127\.0\.0\.1:8080/127.0.0.1:$P/g" > "$blk.run"
    fi
    if ! (cd "$W" && timeout 300 bash -e -o pipefail "$blk.run" > "$blk.out" 2>&1); then
      echo "block $f:$k FAILED:"; cat "$blk.run"; echo "--- output:"; tail -c 3000 "$blk.out"
      echo "--- daemon log:"; tail -20 "$W/daemon.log"
      exit 1
    fi
    # jobs a block left running are cancelled, so the next block and the
    # test's time are not theirs
    for j in $(curl -s "127.0.0.1:$P/v1/jobs" | jq -r '.jobs[] | select(.state == "running" or .state == "queued") | .id'); do
      curl -s -o /dev/null -X DELETE "127.0.0.1:$P/v1/jobs/$j"
    done
    echo "block $f:$k ok"
    n=$((n + 1))
  done
done
echo "readme: $n blocks ran"
