#!/usr/bin/env bash
# catchds across machines, on one Linux host: the zenoh router, the physics service and
# the controller service each run in their own network namespace, and `catchds demo
# --attach` drives them from a fourth (the client). The four namespaces are joined by veth
# pairs to a Linux bridge that lives in a fifth namespace (the switch), on 10.47.0.0/24:
#
#     router 10.47.0.1 ─┐
#    physics 10.47.0.2 ─┤
# controller 10.47.0.3 ─┼─ br0 (switch namespace)
#     client 10.47.0.4 ─┘
#
# Nothing is added to the host's own network: the namespaces see only each other. The
# router runs deploy/router.json5, the services deploy/peer.json5 (they connect to the
# router and find each other by scouting across the bridge), the demo deploy/client.json5.
# The in-process demo runs the same seeds first (it also trains the models if they are
# missing); both caught rates and success rates are printed, and the script fails if they
# differ by more than 5 points (the tolerance the netns run is held to).
#
# Usage: deploy/netns_demo.sh [--bin PATH] [--trials N] [--seed S] [--scenario NAME]
#                             [--models DIR] [--logs DIR]
#   --bin       the catchds binary (default: target/release/catchds, else target/debug/catchds)
#   --trials    trials of the scene (default 30)     --seed      first seed (default 1)
#   --scenario  throw, slope or wire (default throw)  --models    model dir (default target/models)
#   (relative paths are taken from the repository root)
#   --logs      where the logs go (default: a temporary directory, kept only on failure)
# Needs root and iproute2 (`ip netns`). Without them it fails, unless
# CATCHDS_NETNS_OPTIONAL=1 is set: then it prints "skipped: …" and exits 0.
# Exit status: 0 the rates agree, 1 they do not, 2 it could not run (usage, set-up, a demo
# that failed). Everything it created (namespaces, processes) is removed on exit, however
# it exits.
set -euo pipefail

REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
BIN=""
TRIALS=30
SEED=1
SCENARIO=throw
MODELS=target/models
LOGS=""
TOLERANCE_POINTS=5
# Longest a demo may run before it counts as hung [s].
DEMO_TIMEOUT=600

die() {
    echo "netns_demo: $*" >&2
    exit 2
}

while [[ $# -gt 0 ]]; do
    case "$1" in
        --bin) BIN=${2:?--bin needs a path}; shift 2 ;;
        --trials) TRIALS=${2:?--trials needs a number}; shift 2 ;;
        --seed) SEED=${2:?--seed needs a number}; shift 2 ;;
        --scenario) SCENARIO=${2:?--scenario needs a name}; shift 2 ;;
        --models) MODELS=${2:?--models needs a directory}; shift 2 ;;
        --logs) LOGS=${2:?--logs needs a directory}; shift 2 ;;
        -h | --help) sed -n '2,/^set -euo/p' "${BASH_SOURCE[0]}" | sed '$d; s/^# \{0,1\}//'; exit 0 ;;
        *) die "unknown option $1 (see --help)" ;;
    esac
done
[[ $TRIALS =~ ^[0-9]+$ && $TRIALS -gt 0 ]] || die "--trials $TRIALS: give a positive integer"
[[ $SEED =~ ^[0-9]+$ ]] || die "--seed $SEED: give a non-negative integer"
[[ $SCENARIO != all && $SCENARIO != *,* ]] || die "--scenario $SCENARIO: give one scene"

# Root and `ip netns`, or skip when allowed to.
why=""
if [[ $EUID -ne 0 ]]; then
    why="not root"
elif ! command -v ip >/dev/null; then
    why="no ip command (iproute2)"
elif ! ip netns list >/dev/null 2>&1; then
    why="ip netns does not work here"
fi
if [[ -n $why ]]; then
    if [[ ${CATCHDS_NETNS_OPTIONAL:-0} == 1 ]]; then
        echo "netns_demo: skipped: needs root and ip netns ($why)"
        exit 0
    fi
    die "needs root and ip netns ($why); set CATCHDS_NETNS_OPTIONAL=1 to skip instead"
fi

# The binary, as an absolute path (the script runs from the repository root).
if [[ -z $BIN ]]; then
    for b in target/release/catchds target/debug/catchds; do
        if [[ -x $REPO/$b ]]; then BIN=$REPO/$b; break; fi
    done
    [[ -n $BIN ]] || die "no catchds binary in target/: build one (cargo build --release) or give --bin"
fi
[[ -x $BIN ]] || die "--bin $BIN is not an executable"
BIN=$(cd "$(dirname "$BIN")" && pwd)/$(basename "$BIN")
cd "$REPO"
OWN_LOGS=0
if [[ -z $LOGS ]]; then
    LOGS=$(mktemp -d "${TMPDIR:-/tmp}/catchds-netns.XXXXXX")
    OWN_LOGS=1
fi
mkdir -p "$LOGS"

# Names unique to this run, so two runs (or a crashed earlier one) never collide.
ID="cds$$"
NS_SW="$ID-switch"
ROLES=(router physics controller client)
declare -A ADDR=([router]=10.47.0.1 [physics]=10.47.0.2 [controller]=10.47.0.3 [client]=10.47.0.4)
ROUTER="tcp/${ADDR[router]}:7447"

cleanup() {
    local status=$?
    trap - EXIT INT TERM
    # Our own background processes still running (services, a demo) first: SIGTERM, then
    # SIGKILL after 5 s; then anything left inside our namespaces; then the namespaces
    # (which takes their veths and the bridge with them).
    local pid
    for pid in $(jobs -pr); do kill -TERM "$pid" 2>/dev/null || true; done
    for _ in $(seq 50); do
        [[ -z $(jobs -pr) ]] && break
        sleep 0.1
    done
    for pid in $(jobs -pr); do kill -KILL "$pid" 2>/dev/null || true; done
    for ns in "${ROLES[@]/#/$ID-}" "$NS_SW"; do
        if [[ -e /run/netns/$ns ]]; then
            for pid in $(ip netns pids "$ns" 2>/dev/null); do kill -KILL "$pid" 2>/dev/null || true; done
            ip netns del "$ns" 2>/dev/null || echo "netns_demo: could not delete namespace $ns" >&2
        fi
    done
    wait 2>/dev/null || true
    if [[ $status -ne 0 ]]; then
        for f in "$LOGS"/*.log; do
            [[ -s $f ]] || continue
            echo "--- $f (last 15 lines)" >&2
            tail -n 15 "$f" >&2
        done
    elif [[ $OWN_LOGS == 1 ]]; then
        rm -rf -- "$LOGS"
    fi
    exit "$status"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

# The switch: one bridge, multicast snooping off so zenoh's scouting floods to every port.
ip netns add "$NS_SW"
ip -n "$NS_SW" link set lo up
ip -n "$NS_SW" link add br0 type bridge mcast_snooping 0
ip -n "$NS_SW" link set br0 up
for role in "${ROLES[@]}"; do
    ns="$ID-$role"
    ip netns add "$ns"
    ip -n "$ns" link set lo up
    # eth0 in the role's namespace, its peer a port of the bridge.
    ip -n "$ns" link add eth0 type veth peer name "p-$role" netns "$NS_SW"
    ip -n "$NS_SW" link set "p-$role" master br0 up
    ip -n "$ns" addr add "${ADDR[$role]}/24" dev eth0
    ip -n "$ns" link set eth0 up
    # zenoh scouting multicasts to 224.0.0.224: route it onto the bridge.
    ip -n "$ns" route add 224.0.0.0/4 dev eth0
done

# Runs the binary in a role's namespace, in the background, logging to $LOGS/NAME.log.
start() {
    local role=$1 name=$2
    shift 2
    NO_COLOR=1 ip netns exec "$ID-$role" "$BIN" "$@" >"$LOGS/$name.log" 2>&1 &
}

# Pulls "field":value out of the demo's one-line JSON summary.
field() {
    sed -n "s/.*\"$2\":\([^,}]*\).*/\1/p" <<<"$1"
}

# Runs a demo (in-process, or with --attach from the client namespace) to the end; its
# JSON goes to $LOGS/NAME.json. In the background and waited for, so that a signal to this
# script is handled at once (bash runs traps only between foreground commands).
demo() {
    local where=$1 name=$2
    shift 2
    local cmd=(timeout "$DEMO_TIMEOUT" "$BIN" demo --scenario "$SCENARIO" --trials "$TRIALS" --seed "$SEED"
        --json --log warn "$@")
    if [[ $where == client ]]; then cmd=(ip netns exec "$ID-client" "${cmd[@]}"); fi
    NO_COLOR=1 "${cmd[@]}" >"$LOGS/$name.json" 2>"$LOGS/$name.log" &
    wait "$!" || die "the $name demo failed (log: $LOGS/$name.log)"
}

echo "netns_demo: $BIN, scene $SCENARIO, trials $TRIALS from seed $SEED; logs in $LOGS"

# The in-process run first: it also trains the models into $MODELS if they are missing,
# before a controller needs them.
t0=$(date +%s.%N)
demo host in-process --models "$MODELS"
local_json=$(<"$LOGS/in-process.json")
t1=$(date +%s.%N)

start router router router --zenoh-config deploy/router.json5 --log info
# Wait until the router accepts connections from the client namespace.
for i in $(seq 300); do
    if ip netns exec "$ID-client" bash -c "exec 3<>/dev/tcp/${ADDR[router]}/7447" 2>/dev/null; then break; fi
    [[ $i == 300 ]] && die "the router never listened on $ROUTER"
    sleep 0.1
done
start physics physics physics --robot icubSim --clock lockstep --scenario "$SCENARIO" \
    --zenoh-config deploy/peer.json5 --connect "$ROUTER" --log info
start controller controller controller --robot icubSim --models "$MODELS" \
    --zenoh-config deploy/peer.json5 --connect "$ROUTER" --log info
# The attached demo waits (10 s) for both services' liveliness tokens itself.
t2=$(date +%s.%N)
demo client attached --attach --zenoh-config deploy/client.json5 --connect "$ROUTER"
netns_json=$(<"$LOGS/attached.json")
t3=$(date +%s.%N)

status=0
report() {
    local what=$1 json=$2 secs=$3
    local trials caught catchable success
    trials=$(field "$json" trials)
    caught=$(field "$json" caught)
    catchable=$(field "$json" catchable)
    success=$(field "$json" success_rate)
    [[ -n $trials && -n $caught && $success != "" && $success != null ]] ||
        die "$what: no success rate in its summary: $json"
    printf '%-16s caught %3d/%-3d (%5.1f %%)  success %3s/%-3d catchable (%5.1f %%)  %6.1f s\n' \
        "$what" "$caught" "$trials" "$(awk -v c="$caught" -v t="$trials" 'BEGIN{print 100*c/t}')" \
        "$(awk -v s="$success" -v n="$catchable" 'BEGIN{printf "%d", s*n + 0.5}')" "$catchable" \
        "$(awk -v s="$success" 'BEGIN{print 100*s}')" "$secs"
}
report in-process "$local_json" "$(awk -v a="$t0" -v b="$t1" 'BEGIN{print b-a}')"
report "netns (attached)" "$netns_json" "$(awk -v a="$t2" -v b="$t3" 'BEGIN{print b-a}')"

# |Δ| in points of the caught rate and of the success rate, against the tolerance.
for f in caught success_rate; do
    a=$(field "$local_json" "$f")
    b=$(field "$netns_json" "$f")
    if [[ $f == caught ]]; then
        a=$(awk -v c="$a" -v t="$TRIALS" 'BEGIN{print c/t}')
        b=$(awk -v c="$b" -v t="$TRIALS" 'BEGIN{print c/t}')
    fi
    d=$(awk -v a="$a" -v b="$b" 'BEGIN{d=100*(b-a); if (d<0) d=-d; printf "%.1f", d}')
    if awk -v d="$d" -v t="$TOLERANCE_POINTS" 'BEGIN{exit !(d > t)}'; then
        echo "netns_demo: FAIL: $f differs by $d points (more than $TOLERANCE_POINTS)"
        status=1
    else
        echo "netns_demo: $f within $d points of the in-process run (tolerance $TOLERANCE_POINTS)"
    fi
done
# A lockstep step without the controller's answer makes a run irreproducible: say so.
if grep -q "not reproducible" "$LOGS/attached.log"; then
    echo "netns_demo: note: some steps ran without the controller's answer (see $LOGS/attached.log)"
fi
exit "$status"
