#!/usr/bin/env bash
# A multi-host run on one Linux machine: a ground host (task_allocator, the density servers,
# swarm_sim) and one host per robot (its coverage_controller), each a network namespace with its
# own address on a bridge (10.77.0.0/24) inside a namespace this script creates. Needs root, `ip`
# (iproute2) and, for loss and cuts, `nft` (nftables). Every namespace and process it makes is
# removed on exit, also on failure or Ctrl-C.
#
#   bash scripts/hosts.sh [options]
#     --mode lockstep|realtime   (lockstep)
#     --duration-s S             sim seconds (20)
#     --config FILE              (config/paper.yaml)
#     --scenario NAME --regions L --start S   (clustered-heterogeneous, 3, 0)
#     --every-step               record every step (positions; ζ as last received) in record.jsonl
#     --remote LIST              robots whose controller runs on its own host: all | 1,2,... (all)
#     --discovery multicast|unicast|none   multicast on the bridge (multicast); unicast only:
#                                multicast dropped on every host, ROS_STATIC_PEERS lists the other
#                                hosts; none: multicast dropped and no peers (nothing is found)
#     --startup-timeout-s S      swarm_sim's (60)
#     --loss PCT                 drop PCT % of the UDP frames on every robot host's link, each way,
#                                in the bridge (per Ethernet frame, as a radio link loses them) (0)
#     --cut R@T+S                cut robot R's host off the network T s after swarm_sim starts, for S s
#     --kill R@T[+S]             kill robot R's controller (SIGKILL) T s after the start; restart it S s later
#     --stop-density J@T         SIGSTOP region J's density server T s after the start
#     --stale-after-ms MS        controllers' staleness limit (2000 in lockstep, 500 in real time)
#     --cmd-timeout-ms MS        swarm_sim's command timeout (the staleness limit)
#     --lockstep-timeout-s S     (10)
#     --sync step|latest         controllers' step policy (step)
#     --robots N                 the scenario's team size (default: asked of `swarm allocate`)
#     --bin DIR                  node binaries (target/release; built if missing)
#     --out DIR                  logs, record.jsonl, events.log (out/hosts)
#     --prefix P                 namespace prefix (hs<pid>)
#     --domain D                 ROS_DOMAIN_ID inside the namespaces (0)
# Exit code: swarm_sim's (0 = the run completed). events.log has one line per fault, with the
# wall time (s since the epoch) at which it took effect.
set -euo pipefail
cd "$(dirname "$0")/.."

mode=lockstep duration=20 scenario=clustered-heterogeneous regions=3 start=0 remote=all
discovery=multicast loss=0 cut="" kill="" stopd="" stale="" cmdto="" lstimeout=10 sync=step
startup=60 bin=target/release out=out/hosts prefix="hs$$" domain=0 robots= config=config/paper.yaml every=
while [ $# -gt 0 ]; do
  case "$1" in
    --every-step) every=--record-every-step; shift; continue ;;
    --config) config=$2 ;;
    --mode) mode=$2 ;; --duration-s) duration=$2 ;; --scenario) scenario=$2 ;; --regions) regions=$2 ;;
    --start) start=$2 ;; --remote) remote=$2 ;; --discovery) discovery=$2 ;; --loss) loss=$2 ;;
    --cut) cut=$2 ;; --kill) kill=$2 ;; --stop-density) stopd=$2 ;; --stale-after-ms) stale=$2 ;;
    --cmd-timeout-ms) cmdto=$2 ;; --startup-timeout-s) startup=$2 ;; --lockstep-timeout-s) lstimeout=$2 ;; --sync) sync=$2 ;;
    --robots) robots=$2 ;; --bin) bin=$2 ;; --out) out=$2 ;; --prefix) prefix=$2 ;; --domain) domain=$2 ;;
    -h|--help) sed -n '2,/^set -euo/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 0 ;;
    *) echo "hosts.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift 2 || { echo "hosts.sh: $1 needs a value" >&2; exit 2; }
done
case "$mode" in lockstep|realtime) ;; *) echo "hosts.sh: --mode '$mode': lockstep or realtime" >&2; exit 2 ;; esac
case "$discovery" in multicast|unicast|none) ;; *) echo "hosts.sh: --discovery '$discovery': multicast, unicast or none" >&2; exit 2 ;; esac
[[ "$loss" =~ ^[0-9]+$ ]] && [ "$loss" -le 100 ] || { echo "hosts.sh: --loss '$loss': an integer percentage 0..100" >&2; exit 2; }
[ "$(id -u)" = 0 ] || { echo "hosts.sh: needs root (network namespaces)" >&2; exit 2; }
command -v ip >/dev/null || { echo "hosts.sh: needs 'ip' (iproute2)" >&2; exit 2; }
if [ "$loss" != 0 ] || [ -n "$cut" ] || [ "$discovery" != multicast ]; then
  command -v nft >/dev/null || { echo "hosts.sh: needs 'nft' (apt-get install nftables)" >&2; exit 2; }
fi
if [ -z "$stale" ]; then [ "$mode" = lockstep ] && stale=2000 || stale=500; fi
[ -n "$cmdto" ] || cmdto=$stale
for b in task_allocator density_server coverage_controller swarm_sim; do
  if [ ! -x "$bin/$b" ]; then
    [ "$bin" = target/release ] || { echo "hosts.sh: no $bin/$b" >&2; exit 2; }
    cargo build --release -p coverage-nodes --bins
    break
  fi
done
swarm="${SWARM_BIN:-target/release/swarm}"
if [ -z "$robots" ] && [ ! -x "$swarm" ]; then cargo build --release --bin swarm; fi
if [ -z "$robots" ]; then
  tmp=$(mktemp)
  "$swarm" allocate --config "$config" --scenario "$scenario" --regions "$regions" --start "$start" --json "$tmp" >/dev/null
  robots=$(python3 -c 'import json,sys; print(len(json.load(open(sys.argv[1]))["robots"]))' "$tmp")
  rm -f "$tmp"
fi
if [ "$remote" = all ]; then remote=$(seq -s, 1 "$robots"); fi
IFS=, read -r -a remote_list <<<"$remote"
is_remote() { local r; for r in "${remote_list[@]}"; do [ "$r" = "$1" ] && return 0; done; return 1; }

mkdir -p "$out"
rm -f "$out"/*.log "$out/record.jsonl"
br="$prefix-br" ground="$prefix-g"
made_ns=() pids=()
cleanup() {
  local rc=$?
  set +e
  trap - EXIT INT TERM
  for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  for ns in "${made_ns[@]}"; do
    for p in $(ip netns pids "$ns" 2>/dev/null); do kill -CONT "$p" 2>/dev/null || true; kill -TERM "$p" 2>/dev/null || true; done
  done
  for _ in $(seq 1 30); do # up to 3 s for a clean exit, then SIGKILL
    local left=0 ns
    for ns in "${made_ns[@]}"; do [ -z "$(ip netns pids "$ns" 2>/dev/null)" ] || left=1; done
    [ "$left" = 0 ] && break
    sleep 0.1
  done
  for ns in "${made_ns[@]}"; do
    for p in $(ip netns pids "$ns" 2>/dev/null); do kill -CONT "$p" 2>/dev/null || true; kill -KILL "$p" 2>/dev/null || true; done
  done
  for ns in "${made_ns[@]}"; do ip netns del "$ns" 2>/dev/null || true; done
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

# ---- the network: a bridge in its own namespace, one veth per host ----
ip netns add "$br"; made_ns+=("$br")
ip -n "$br" link add br0 type bridge
ip -n "$br" link set br0 type bridge mcast_snooping 0
ip -n "$br" link set br0 up
ip -n "$br" link set lo up
hosts=("$ground")
for r in "${remote_list[@]}"; do hosts+=("$prefix-r$r"); done
addr_of() { # host namespace -> address
  if [ "$1" = "$ground" ]; then echo 10.77.0.1; else echo "10.77.0.$((10 + ${1##*-r}))"; fi
}
i=0
for h in "${hosts[@]}"; do
  ip netns add "$h"; made_ns+=("$h")
  ip link add "v$$x$i" type veth peer name "v$$y$i"
  ip link set "v$$x$i" netns "$h"; ip link set "v$$y$i" netns "$br"
  ip -n "$h" link set "v$$x$i" name eth0
  ip -n "$h" addr add "$(addr_of "$h")/24" dev eth0
  ip -n "$h" link set lo up
  ip -n "$h" link set eth0 up multicast on
  ip -n "$br" link set "v$$y$i" master br0
  ip -n "$br" link set "v$$y$i" up
  if [ "$discovery" = multicast ]; then
    ip -n "$h" route add 224.0.0.0/4 dev eth0
  else
    ip netns exec "$h" nft -f - <<EOF
table inet nomc {
  chain egress {
    type filter hook output priority 0;
    ip daddr 224.0.0.0/4 drop
  }
}
EOF
  fi
  i=$((i + 1))
done
# Loss on every robot host's link, both ways: in the bridge, per Ethernet frame (an IP fragment
# of a large UDP datagram is a frame of its own, as on a radio link).
if [ "$loss" != 0 ]; then
  rules=""
  i=0
  for h in "${hosts[@]}"; do
    if [ "$h" != "$ground" ]; then
      rules="$rules
    iifname \"v$$y$i\" ip protocol udp numgen random mod 100 < $loss drop
    oifname \"v$$y$i\" ip protocol udp numgen random mod 100 < $loss drop"
    fi
    i=$((i + 1))
  done
  ip netns exec "$br" nft -f - <<EOF
table bridge loss {
  chain lossy {
    type filter hook forward priority 0;$rules
  }
}
EOF
fi
peers_of() { # the other hosts' addresses, ROS_STATIC_PEERS style
  local h=$1 o s=""
  for o in "${hosts[@]}"; do [ "$o" = "$h" ] || s="$s${s:+;}$(addr_of "$o")"; done
  echo "$s"
}
env_of() {
  local e="ROS_DOMAIN_ID=$domain RUST_LOG=${RUST_LOG:-info,rustdds=warn,ros2_client=warn,ros2_client::distributions=error,rustdds::discovery::discovery_db=off}"
  [ "$discovery" = unicast ] && e="$e ROS_STATIC_PEERS=$(peers_of "$1")"
  echo "$e"
}
start_node() { # host log binary args... ; sets $last_pid
  local h=$1 log=$2; shift 2
  # shellcheck disable=SC2046
  ip netns exec "$h" env $(env_of "$h") "$@" >"$out/$log.log" 2>&1 &
  disown -h "$!" 2>/dev/null || true
  last_pid=$!
  pids+=("$last_pid")
}
sel=(--config "$config" --scenario "$scenario" --regions "$regions" --start "$start")
start_node "$ground" task_allocator "$bin/task_allocator" "${sel[@]}"
declare -A density_pid controller_pid
for j in $(seq 1 "$regions"); do
  start_node "$ground" "density_server_$j" "$bin/density_server" --region "$j" --ros-args -r __ns:=/region_$j -r __node:=density_server
  density_pid[$j]=$last_pid
done
start_controller() {
  local r=$1 h=$ground
  is_remote "$r" && h="$prefix-r$r"
  start_node "$h" "coverage_controller_$r" "$bin/coverage_controller" --robot "$r" --stale-after-ms "$stale" --sync "$sync" \
    --ros-args -r __ns:=/robot_$r -r __node:=coverage_controller
  controller_pid[$r]=$last_pid
}
for r in $(seq 1 "$robots"); do start_controller "$r"; done
start_node "$ground" swarm_sim "$bin/swarm_sim" "${sel[@]}" --mode "$mode" --duration-s "$duration" \
  --record "$out/record.jsonl" $every --cmd-timeout-ms "$cmdto" --lockstep-timeout-s "$lstimeout" --startup-timeout-s "$startup" --clock-every 5
sim_pid=$last_pid

# ---- faults, timed from the first step: lockstep's first progress line, real time's start ----
event() { echo "$(date +%s.%N) $*" >>"$out/events.log"; }
event "start swarm_sim"
if [ -n "$cut$kill$stopd" ]; then
  [ "$mode" = lockstep ] && started='t = ' || started='real-time stepping'
  for _ in $(seq 1 2400); do
    grep -q "$started" "$out/swarm_sim.log" 2>/dev/null && break
    kill -0 "$sim_pid" 2>/dev/null || break
    sleep 0.05
  done
  event "stepping"
fi
t0=$(date +%s.%N)
at() { # seconds since t0 -> sleep until then
  local now; now=$(date +%s.%N)
  sleep "$(python3 -c "print(max(0.0, $t0 + $1 - $now))")"
}
if [ -n "$cut" ]; then
  ( r=${cut%%@*} rest=${cut#*@}; t=${rest%%+*} len=${rest#*+}
    at "$t"
    ip netns exec "$prefix-r$r" nft -f - <<EOF
table inet cut {
  chain egress {
    type filter hook output priority -10;
    oifname "eth0" drop
  }
  chain ingress {
    type filter hook input priority -10;
    iifname "eth0" drop
  }
}
EOF
    event "cut robot $r"
    sleep "$len"
    ip netns exec "$prefix-r$r" nft delete table inet cut
    event "restore robot $r" ) &
  pids+=($!)
fi
if [ -n "$kill" ]; then
  ( r=${kill%%@*} rest=${kill#*@}; t=${rest%%+*}; back=""; [ "$rest" != "$t" ] && back=${rest#*+}
    at "$t"
    kill -KILL "${controller_pid[$r]}"
    event "kill robot $r controller"
    if [ -n "$back" ]; then
      sleep "$back"
      start_controller "$r"
      event "restart robot $r controller pid $last_pid"
      wait "$last_pid" || true
    fi ) &
  pids+=($!)
fi
if [ -n "$stopd" ]; then
  ( j=${stopd%%@*} t=${stopd#*@}
    at "$t"
    kill -STOP "${density_pid[$j]}"
    event "stop region $j density_server" ) &
  pids+=($!)
fi

rc=0
wait "$sim_pid" || rc=$?
event "swarm_sim exited $rc"
echo "hosts.sh: swarm_sim exited $rc; logs, events.log and record.jsonl in $out/" >&2
exit "$rc"
