#!/usr/bin/env bash
# yarp_robot.sh - run a YARP 3.5 test robot on loopback, in the foreground, until Ctrl-C/signal.
#
#   usage: scripts/yarp_robot.sh [--prefix /icub] [--port 10000] [--yarp DIR] [--logs DIR]
#                                [--tracker CMD...]
#
# It starts, in this order (each one under setsid, i.e. in its own session and process group;
# logs in --logs DIR, default a new temp dir, printed at start and kept at exit):
#   1. yarpserver --read --ip 127.0.0.1 --socket PORT        (the name server), and waits until
#      it answers "NAME_SERVER query /root";
#   2. yarpdev --device controlBoard_nws_yarp --subdevice fakeMotionControl
#              --name PREFIX/right_arm --GENERAL::Joints 16 --period 0.01 (100 Hz, as the
#      real boards) and the same for PREFIX/torso with 3
#      joints, and waits until PREFIX/right_arm/rpc:i and PREFIX/torso/rpc:i are registered;
#   3. if --tracker is given, everything after it as a command (e.g. a ball-tracker stand-in).
# Then it prints one line "yarp test robot ready: ..." and waits.  When any of these processes
# exits, or the script gets INT/TERM, or it exits for any other reason, an EXIT trap sends
# SIGTERM to every process group it started (tracker and boards first, name server last), waits
# up to 5 s, SIGKILLs what is left, waits for all of them, and removes its private config dir.
#
# YARP environment: LD_LIBRARY_PATH, YARP_DATA_DIRS and PATH point into --yarp DIR (default
# ~/.cache/catchds/yarp, built by /work/shared/yarp/build_yarp.sh), YARP_IP=127.0.0.1 (the
# address ports register with).  The config dir is a private temp dir: YARP 3.5 reads it from
# YARP_CONFIG_HOME (YARP_CONF is exported as well, but YARP 3.5 ignores it); it holds
# yarp.conf = "127.0.0.1 PORT yarp", which is also how children (the tracker) find the name
# server.  yarpserver gets --read so that it keeps 127.0.0.1 from that file: with only
# --ip 127.0.0.1 it prints "Overriding loopback address for name server", replaces the address by
# the first non-loopback interface address and rewrites yarp.conf with it.  Nothing is written
# to ~/.config.
#
# Network exposure: YARP_IP and --ip only choose the address that is *registered*; every TCP
# socket is bound to 0.0.0.0.  Checked with `ss -ltnup` on this machine: yarpserver listens on
# 0.0.0.0:PORT and also has UDP sockets 224.2.1.1:10000 (multicast fallback name server, always
# port 10000) and 0.0.0.0:<random>; every yarpdev data port (rpc:i, command:i, state:o,
# stateExt:o, quit, at PORT+2...) listens on 0.0.0.0.  Run inside `ip netns exec` (only lo up)
# the same sockets exist only in that namespace; `ss -ltnup` on the host shows none of them.
# To keep the robot off the network run it inside a network namespace that has only loopback:
#     ip netns add yarpbot && ip netns exec yarpbot ip link set lo up
#     ip netns exec yarpbot scripts/yarp_robot.sh --tracker CMD...
#     ip netns del yarpbot
# (or `unshare -rn sh -c 'ip link set lo up; exec scripts/yarp_robot.sh ...'`); clients must then
# run in the same namespace.
set -euo pipefail

prefix=/icub
port=10000
yarp_dir="$HOME/.cache/catchds/yarp"
logs=""
tracker=()
usage() { sed -n '2,5p' "$0" | sed 's/^# \{0,1\}//'; }
while [ $# -gt 0 ]; do
  case "$1" in
    --prefix) prefix=${2:?--prefix needs a value}; shift 2 ;;
    --port) port=${2:?--port needs a value}; shift 2 ;;
    --yarp) yarp_dir=${2:?--yarp needs a value}; shift 2 ;;
    --logs) logs=${2:?--logs needs a value}; shift 2 ;;
    --tracker) shift; [ $# -gt 0 ] || { echo "yarp_robot.sh: --tracker needs a command" >&2; exit 2; }
               tracker=("$@"); break ;;
    -h|--help) usage; exit 0 ;;
    *) echo "yarp_robot.sh: unknown argument '$1'" >&2; usage >&2; exit 2 ;;
  esac
done
case "$port" in ''|*[!0-9]*) echo "yarp_robot.sh: --port must be a number" >&2; exit 2 ;; esac
case "$prefix" in /*) prefix=${prefix%/} ;; *) echo "yarp_robot.sh: --prefix must start with /" >&2; exit 2 ;; esac
for b in yarpserver yarpdev; do
  [ -x "$yarp_dir/bin/$b" ] || { echo "yarp_robot.sh: no $yarp_dir/bin/$b (build it with /work/shared/yarp/build_yarp.sh $yarp_dir)" >&2; exit 1; }
done
if (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null; then
  echo "yarp_robot.sh: something already listens on 127.0.0.1:$port" >&2; exit 1
fi

export LD_LIBRARY_PATH="$yarp_dir/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
export YARP_DATA_DIRS="$yarp_dir/share/yarp"
export PATH="$yarp_dir/bin:$PATH"
export YARP_IP=127.0.0.1
export YARP_COLORED_OUTPUT=0
conf=$(mktemp -d "${TMPDIR:-/tmp}/yarp_robot_conf.XXXXXX")
export YARP_CONF="$conf" YARP_CONFIG_HOME="$conf"
printf '127.0.0.1 %s yarp\n' "$port" >"$conf/yarp.conf"
if [ -z "$logs" ]; then logs=$(mktemp -d "${TMPDIR:-/tmp}/yarp_robot_logs.XXXXXX"); fi
mkdir -p "$logs"

pids=()           # in start order: yarpserver, boards, tracker
names=()
cleaned=0
# shellcheck disable=SC2317  # (invoked by the EXIT trap)
cleanup() {
  local rc=$?
  [ "$cleaned" = 1 ] && return
  cleaned=1
  trap - INT TERM
  local i p _
  for ((i = ${#pids[@]} - 1; i >= 0; i--)); do   # reverse order: name server last
    p=${pids[$i]}
    kill -TERM -- "-$p" 2>/dev/null || true
    if [ "$i" -eq 1 ]; then sleep 0.2; fi         # let the boards unregister before the server goes
  done
  for _ in $(seq 50); do
    local alive=0
    for p in "${pids[@]}"; do kill -0 -- "-$p" 2>/dev/null && alive=1; done
    [ "$alive" = 0 ] && break
    sleep 0.1
  done
  for p in "${pids[@]}"; do kill -KILL -- "-$p" 2>/dev/null || true; done
  for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
  rm -rf "$conf"
  echo "yarp_robot.sh: stopped (logs in $logs)" >&2
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

start() {   # start NAME CMD... : background job in its own process group, log to $logs/NAME.log
  # (a background child of this script is no group leader, so setsid does not fork: $! is the
  # pid of the command and the id of its new process group)
  local name=$1; shift
  setsid "$@" </dev/null >"$logs/$name.log" 2>&1 &
  pids+=("$!"); names+=("$name")
}

# query NAME: 0 if the name server at 127.0.0.1:$port knows NAME (raw text protocol)
query() {
  # shellcheck disable=SC2016  # (expanded by the inner bash)
  timeout 2 bash -c '
    exec 3<>"/dev/tcp/127.0.0.1/$1" || exit 1
    printf "NAME_SERVER query %s\n" "$2" >&3
    while IFS= read -r l <&3; do
      case $l in "registration name "*) exit 0 ;; "*"*) exit 1 ;; esac
    done
    exit 1' _ "$port" "$1" 2>/dev/null
}

wait_for() {   # wait_for NAME SECONDS
  local i i2
  for ((i = 0; i < $2 * 10; i++)); do
    query "$1" && return 0
    for i2 in "${!pids[@]}"; do
      if ! kill -0 "${pids[$i2]}" 2>/dev/null; then
        echo "yarp_robot.sh: ${names[$i2]} exited early; its log ($logs/${names[$i2]}.log):" >&2
        tail -n 20 "$logs/${names[$i2]}.log" >&2
        exit 1
      fi
    done
    sleep 0.1
  done
  echo "yarp_robot.sh: $1 not registered after $2 s (logs in $logs)" >&2
  exit 1
}

echo "yarp_robot.sh: logs in $logs"
start yarpserver yarpserver --read --ip 127.0.0.1 --socket "$port"
wait_for /root 20
start right_arm yarpdev --device controlBoard_nws_yarp --subdevice fakeMotionControl \
  --name "$prefix/right_arm" --GENERAL::Joints 16 --period 0.01
start torso yarpdev --device controlBoard_nws_yarp --subdevice fakeMotionControl \
  --name "$prefix/torso" --GENERAL::Joints 3 --period 0.01
wait_for "$prefix/right_arm/rpc:i" 30
wait_for "$prefix/torso/rpc:i" 30
if [ ${#tracker[@]} -gt 0 ]; then
  start tracker "${tracker[@]}"
fi
echo "yarp test robot ready: name server 127.0.0.1:$port, $prefix/right_arm (16 joints)," \
     "$prefix/torso (3 joints)${tracker:+, tracker pid ${pids[-1]}};" \
     "YARP_CONFIG_HOME=$conf; logs in $logs"

# Run until a child exits or a signal arrives (wait -n returns early on a trapped signal).
set +e
wait -n "${pids[@]}"
rc=$?
set -e
for i in "${!pids[@]}"; do
  if ! kill -0 "${pids[$i]}" 2>/dev/null; then
    echo "yarp_robot.sh: ${names[$i]} exited (status $rc); stopping the robot" >&2
    break
  fi
done
exit "$rc"
