#!/usr/bin/env bash
# The paper's real-robot setting (its Table 4) played against franky-sim: the scripted
# teleoperator collects discrete-move demos on the simulated arm, filmed by the sim camera,
# with extraneous segments marked as the `e` key marks them; `eil run --data` embeds,
# aligns and trains BC and EIL on them; `eil deploy` runs each policy's trials on the arm.
# Success is judged on the sim camera's scene: the gripper (Reach) or the cube (Push) within
# 5 cm of the goal, the goal's diameter.
#
# usage: scripts/table4-franky-sim.sh reach|push OUT [127.x.y.z]
# sizes (environment): PYTHON=python EPISODES=20 PERFECT=20 HELDOUT=8 TRIALS=20 PROFILE=quick
# IMAGE_SIZE=84 (the profile's), MAX_STEPS
# (default: eil deploy's, 1.2 x the task's demo length). Reuses what OUT already holds.
set -euo pipefail
task=${1:?usage: scripts/table4-franky-sim.sh reach|push OUT [127.x.y.z]}
out=${2:?usage: scripts/table4-franky-sim.sh reach|push OUT [127.x.y.z]}
host=${3:-127.0.0.$((RANDOM % 200 + 20))}
case $host in 127.*) ;; *) echo "franky-sim serves on loopback only: $host is not 127.x" >&2; exit 2;; esac
py=${PYTHON:-python}  # the environment eil is installed in (franky-sim beside it)
bin=$(dirname "$(command -v "$py")")
eil() { "$py" -m eil.cli "$@"; }

"$bin/franky-sim" -s mujoco --hostname "$host" >"$out.franky-sim.log" 2>&1 &
server=$!
trap 'kill $server 2>/dev/null || true' EXIT
for _ in $(seq 180); do  # ready once libfranka connects (the listener comes up first)
  "$py" -c "import franky; franky.Robot('$host', realtime_config=franky.RealtimeConfig.Ignore)" \
    2>/dev/null && break
  kill -0 $server 2>/dev/null || { echo "franky-sim exited: $out.franky-sim.log" >&2; exit 1; }
  sleep 0.5
done

mkdir -p "$out/demos"
arm=(--robot franka --host "$host" --camera sim --teleop script --task "$task"
  --image-size "${IMAGE_SIZE:-84}")
for spec in "extraneous ${EPISODES:-20} 0" "perfect ${PERFECT:-20} 1000 --perfect" \
    "heldout ${HELDOUT:-8} 2000 --perfect"; do
  read -r name n seed flag <<<"$spec"
  [ -f "$out/demos/$name.h5" ] ||
    eil collect "${arm[@]}" --episodes "$n" --seed "$seed" ${flag:-} --out "$out/demos/$name.h5"
done

eil run --task "$task" --profile "${PROFILE:-quick}" --action-space discrete \
  --data "$out/demos" --methods random,bc,eil --out "$out/run"
for method in bc eil; do  # trials from scenes no collection seed makes
  [ -f "$out/deploy-$method/report.json" ] ||
    eil deploy --robot franka --host "$host" --camera sim --task "$task" \
      --policy "$out/run/policies/$method" --episodes "${TRIALS:-20}" --seed 1000003 \
      ${MAX_STEPS:+--max-steps "$MAX_STEPS"} --out "$out/deploy-$method"
done
echo "Table 4 on franky-sim: $out/run/results.md, $out/deploy-{bc,eil}/report.json"
