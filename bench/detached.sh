#!/usr/bin/env bash
# A long GPU job that outlives the device's 10-minute commands: started once in its own process
# session (setsid: the device machine keeps such a process running between calls while it is
# held), then followed by each later call, which prints what it logged since the last one.
#
#   bash bench/detached.sh start NAME CMD...   CMD in a new session, its output in DIR/NAME.log,
#                                              its exit status in DIR/NAME.rc once it ends; a
#                                              second start of NAME does nothing (each call of a
#                                              sitting can begin with the same start)
#   bash bench/detached.sh follow NAME SECONDS the log's new lines until NAME ends or SECONDS
#                                              pass; exit status 0 once it has ended (its own
#                                              status printed), 124 while it still runs, 3 if it
#                                              died without one (killed)
#
# DIR is DETACHED_DIR (default /tmp/detached). Why: a scaling comparison cut into three calls
# stopped and resumed its trainings at each call's end, each time a save, a restart and a loader's
# start, and each call kept 50 s for the stop and the tarball (one H200, 2026-12-25); followed,
# the job runs straight through and each call can watch it to its own limit.
set -uo pipefail
dir="${DETACHED_DIR:-/tmp/detached}"
mkdir -p "$dir"
what="${1:-}" name="${2:-}"
[ -n "$name" ] || { echo "usage: $0 start NAME CMD... | follow NAME SECONDS" >&2; exit 2; }
shift 2
log="$dir/$name.log" pidf="$dir/$name.pid" rcf="$dir/$name.rc" seen="$dir/$name.seen"
case "$what" in
  start)
    [ $# -gt 0 ] || { echo "$0 start $name: no command" >&2; exit 2; }
    if [ -f "$pidf" ]; then
      echo "$name: started before (pid $(cat "$pidf")$([ -f "$rcf" ] && echo ", ended"))"
      exit 0
    fi
    # The status goes under a temporary name first: a follower never reads half of it.
    RCF="$rcf" setsid nohup bash -c '"$@"; echo $? > "$RCF.tmp"; mv "$RCF.tmp" "$RCF"' _ "$@" \
        > "$log" 2>&1 < /dev/null &
    pid=$!
    echo "$pid" > "$pidf"
    # Returned before setsid() ran, a call would end with the job still in its session (killed).
    for _ in $(seq 50); do
      [ "$(ps -o sid= -p "$pid" 2> /dev/null | tr -d ' ')" = "$pid" ] && break
      kill -0 "$pid" 2> /dev/null || break  # ended already
      sleep 0.1
    done
    echo "$name: started in its own session (pid $pid), log $log"
    ;;
  follow)
    secs="${1:?follow NAME SECONDS}"
    [ -f "$pidf" ] || { echo "$name: never started" >&2; exit 2; }
    pid=$(cat "$pidf") end=$(($(date +%s) + secs))
    while :; do
      off=$(cat "$seen" 2> /dev/null || echo 0)
      size=$(stat -c %s "$log" 2> /dev/null || echo 0)
      if [ "$size" -gt "$off" ]; then
        tail -c "+$((off + 1))" "$log" | head -c "$((size - off))"
        echo "$size" > "$seen"
      fi
      if [ -f "$rcf" ]; then
        echo "== $name ended: exit status $(cat "$rcf")"
        exit 0
      fi
      if ! kill -0 "$pid" 2> /dev/null; then
        sleep 1  # its status may land just after it exits
        [ -f "$rcf" ] && continue
        echo "== $name is gone without an exit status (killed?)"
        exit 3
      fi
      if [ "$(date +%s)" -ge "$end" ]; then
        echo "== $name still running (pid $pid) $(date -u +%H:%M:%S)"
        exit 124
      fi
      sleep 2
    done
    ;;
  *) echo "$0: $what: expected start or follow" >&2; exit 2 ;;
esac
