#!/usr/bin/env bash
# A fleet of `skybrick serve` replicas behind HAProxy on one machine, for tests and for trying the
# cluster setup of docs/scale-out.md. Everything lives under --run-dir (no system config touched,
# nothing written outside it); replicas and the balancer listen on loopback only.
#
#   deploy/local-fleet.sh start STORES... --replicas N --port P --run-dir DIR [--bin PATH] [-- SERVE_OPTS...]
#       Starts N replicas on free loopback ports and HAProxy on 127.0.0.1:P; returns once P answers
#       /healthz. Writes DIR/replica-I.pid, DIR/replica-I.port (the port alone), DIR/replica-I.log
#       for I = 1..N, DIR/balancer.pid, DIR/haproxy.cfg, DIR/balancer.log.
#   deploy/local-fleet.sh restart I --run-dir DIR
#       Starts replica I again on its port (after it died or was killed); the balancer's health
#       check takes it back within about a second.
#   deploy/local-fleet.sh stop --run-dir DIR
#       Stops the balancer and every replica (SIGTERM, then SIGKILL after 5 s).
# Exit codes: 0 done, 2 bad usage, 1 anything else (one line on stderr says what).
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
started=()  # pids this `start` launched: stopped again if it fails half-way
die() {
  echo "local-fleet: $*" >&2
  for p in "${started[@]}"; do kill -KILL "$p" 2>/dev/null || true; done
  exit 1
}
usage() { echo "local-fleet: $*" >&2; echo "usage: $0 start STORES... --replicas N --port P --run-dir DIR [--bin PATH] [-- SERVE_OPTS...] | restart I --run-dir DIR | stop --run-dir DIR" >&2; exit 2; }

# Whether process $1 runs: a killed process stays a zombie until its parent (init, or whatever
# reaper adopted it) collects it, and that one is as dead as it gets.
alive() {
  local st
  st="$(ps -o stat= -p "$1" 2>/dev/null)" || return 1
  [[ -n "$st" && "$st" != Z* ]]
}

# Whether process $1 runs and is this fleet's: its executable is the fleet's skybrick binary
# (DIR/bin) or haproxy. A pid file can outlive its process (a crash, a reboot) and its number be
# reused by an unrelated process, which must never be signalled or taken for a replica.
ours() {
  alive "$1" || return 1
  local exe
  exe="$(readlink -f "/proc/$1/exe" 2>/dev/null)" || return 1
  [ "$(basename "$exe")" = haproxy ] && return 0
  [ -f "$run_dir/bin" ] && [ "$exe" = "$(readlink -f "$(cat "$run_dir/bin")")" ]
}

# Waits up to $2 seconds for http://127.0.0.1:$1/healthz to answer 200 (and gives up early when
# process $3, if given, has exited).
wait_healthy() {
  local port=$1 limit=$2 pid=${3:-} i
  for ((i = 0; i < limit * 20; ++i)); do
    if curl -fsS -o /dev/null --max-time 1 "http://127.0.0.1:$port/healthz" 2>/dev/null; then return 0; fi
    [ -n "$pid" ] && ! alive "$pid" && return 1
    sleep 0.05
  done
  return 1
}

# Starts replica $1 (port $2, 0 = any free one) from DIR/replica.args; records pid and port.
start_replica() {
  local i=$1 port=$2 log bin
  log="$run_dir/replica-$i.log"
  bin="$(cat "$run_dir/bin")"
  local -a args
  mapfile -t args <"$run_dir/replica.args"
  : >"$log"
  # Behind HAProxy every connection comes from the balancer's address: the per-client cap (half
  # the threads by default) would send its connections past that to the reserved lane.
  setsid "$bin" serve --max-connections-per-client 100000 "${args[@]}" --bind 127.0.0.1 --port "$port" </dev/null >>"$log" 2>&1 &
  local pid=$!
  started+=("$pid")
  echo "$pid" >"$run_dir/replica-$i.pid"
  # serve says "skybrick serve: N cubes on http://127.0.0.1:PORT/" once it listens.
  local k got=""
  for ((k = 0; k < 400; ++k)); do
    got="$(sed -n 's|.* on http://127\.0\.0\.1:\([0-9][0-9]*\)/.*|\1|p' "$log" | head -n 1)"
    [ -n "$got" ] && break
    alive "$pid" || die "replica $i exited: $(tail -n 1 "$log")"
    sleep 0.05
  done
  [ -n "$got" ] || die "replica $i did not start listening in 20 s (see $log)"
  echo "$got" >"$run_dir/replica-$i.port"
}

cmd="${1:-}"
[ -n "$cmd" ] || usage "no command"
shift
run_dir="" replicas="" port="" bin="" stores=() serve_opts=() index=""
while [ $# -gt 0 ]; do
  case "$1" in
    --run-dir) run_dir="${2:-}"; shift 2 || usage "--run-dir needs a value" ;;
    --replicas) replicas="${2:-}"; shift 2 || usage "--replicas needs a value" ;;
    --port) port="${2:-}"; shift 2 || usage "--port needs a value" ;;
    --bin) bin="${2:-}"; shift 2 || usage "--bin needs a value" ;;
    --) shift; serve_opts=("$@"); break ;;
    -*) usage "unknown option $1" ;;
    *) if [ "$cmd" = restart ] && [ -z "$index" ]; then index="$1"; else stores+=("$1"); fi; shift ;;
  esac
done
[ -n "$run_dir" ] || usage "--run-dir is required"

case "$cmd" in
  start)
    [ ${#stores[@]} -gt 0 ] || usage "start needs at least one store or folder"
    [[ "$replicas" =~ ^[1-9][0-9]*$ ]] || usage "--replicas '$replicas' is not a positive number"
    [[ "$port" =~ ^[1-9][0-9]*$ ]] && [ "$port" -le 65535 ] || usage "--port '$port' is not a port number"
    command -v haproxy >/dev/null || die "haproxy is not installed (scripts/install-deps.sh installs it)"
    command -v curl >/dev/null || die "curl is not installed"
    if [ -z "$bin" ]; then
      for b in "$here/../build/release/cmd/skybrick" "$(command -v skybrick || true)"; do
        [ -n "$b" ] && [ -x "$b" ] && { bin="$b"; break; }
      done
    fi
    [ -n "$bin" ] && [ -x "$bin" ] || die "no skybrick binary (give --bin PATH)"
    mkdir -p "$run_dir"
    run_dir="$(cd "$run_dir" && pwd)"
    [ -e "$run_dir/balancer.pid" ] && ours "$(cat "$run_dir/balancer.pid")" &&
      die "a fleet already runs from $run_dir (stop it first)"
    # Replicas left running by a fleet whose balancer died: `stop` first, or their pid files
    # would be overwritten and they would never be stopped.
    for f in "$run_dir"/replica-*.pid; do
      [ -e "$f" ] && ours "$(cat "$f")" && die "replica $(basename "$f" .pid | sed 's/replica-//') of an earlier fleet still runs from $run_dir (stop it first)"
    done
    if curl -fsS -o /dev/null --max-time 1 "http://127.0.0.1:$port/healthz" 2>/dev/null; then
      die "port $port already answers"
    fi
    bin="$(cd "$(dirname "$bin")" && pwd)/$(basename "$bin")"
    echo "$bin" >"$run_dir/bin"
    abs_stores=()
    for s in "${stores[@]}"; do
      [ -e "$s" ] || die "$s does not exist"
      abs_stores+=("$(cd "$(dirname "$s")" && pwd)/$(basename "$s")")
    done
    printf '%s\n' "${abs_stores[@]}" "-q" "${serve_opts[@]}" >"$run_dir/replica.args"
    echo "$replicas" >"$run_dir/replicas"
    servers=""
    for ((i = 1; i <= replicas; ++i)); do
      start_replica "$i" 0
      servers+="    server r$i 127.0.0.1:$(cat "$run_dir/replica-$i.port")"$'\n'
    done
    for ((i = 1; i <= replicas; ++i)); do
      wait_healthy "$(cat "$run_dir/replica-$i.port")" 20 || die "replica $i does not answer /healthz"
    done
    sed -e "s|@BIND@|127.0.0.1:$port|" -e "s|@RUN_DIR@|$run_dir|" "$here/haproxy.cfg.in" |
      awk -v servers="$servers" '{ if ($0 == "@SERVERS@") printf "%s", servers; else print }' >"$run_dir/haproxy.cfg"
    haproxy -c -q -f "$run_dir/haproxy.cfg" >/dev/null || die "haproxy rejects $run_dir/haproxy.cfg"
    # -db: stay in the foreground (we keep its pid); its log goes to stderr.
    setsid haproxy -db -f "$run_dir/haproxy.cfg" </dev/null >"$run_dir/balancer.log" 2>&1 &
    echo $! >"$run_dir/balancer.pid"
    started+=("$!")
    wait_healthy "$port" 20 "$(cat "$run_dir/balancer.pid")" || die "the balancer on port $port does not answer /healthz (see $run_dir/balancer.log)"
    echo "$port" >"$run_dir/balancer.port"
    started=()
    echo "local-fleet: $replicas replicas behind http://127.0.0.1:$port/ (state in $run_dir)" >&2
    ;;
  restart)
    [[ "$index" =~ ^[1-9][0-9]*$ ]] || usage "restart needs a replica number"
    [ -f "$run_dir/replica-$index.port" ] || die "no replica $index in $run_dir"
    [ -e "$run_dir/balancer.pid" ] && ours "$(cat "$run_dir/balancer.pid")" ||
      die "no fleet runs from $run_dir (its balancer is not running): start one"
    if [ -f "$run_dir/replica-$index.pid" ] && ours "$(cat "$run_dir/replica-$index.pid")"; then
      die "replica $index is still running"
    fi
    p="$(cat "$run_dir/replica-$index.port")"
    start_replica "$index" "$p"
    wait_healthy "$p" 20 || die "replica $index does not answer /healthz"
    started=()
    ;;
  stop)
    [ -d "$run_dir" ] || die "$run_dir does not exist"
    pids=()
    for f in "$run_dir"/balancer.pid "$run_dir"/replica-*.pid; do
      [ -f "$f" ] || continue
      p="$(cat "$f")"
      if [[ "$p" =~ ^[0-9]+$ ]] && ours "$p"; then
        kill -TERM "$p" 2>/dev/null || true
        pids+=("$p")
      fi
    done
    for ((k = 0; k < 100; ++k)); do
      left=0
      for p in "${pids[@]}"; do alive "$p" && left=1; done
      [ $left -eq 0 ] && break
      sleep 0.05
    done
    for p in "${pids[@]}"; do alive "$p" && kill -KILL "$p" 2>/dev/null || true; done
    rm -f "$run_dir"/balancer.pid "$run_dir"/replica-*.pid "$run_dir/haproxy.sock"
    ;;
  *) usage "unknown command '$cmd'" ;;
esac
