#!/usr/bin/env bash
# The Santa Barbara campaign (docs/santa_barbara.md): every run of the queue below, one at a time, in order.
#
#   scripts/campaign.sh OUTPUT_DIR
#
# Each run goes to OUTPUT_DIR/sb<N>/<label> (label: ssph, disph, ssph_ac0.1, ...) with its log in
# OUTPUT_DIR/logs/sb<N>_<label>.log.  A run whose run.json says "finished": true is skipped; a run
# with a checkpoint.hdf5 continues from it (--restart); any other run starts from its ICs.  So the
# same command re-launched later picks the queue up where it stopped.  A run that stops with a
# non-zero exit status (a signal: checkpoint written, or bad input) stops the queue.
#
# Run it at low priority in the background, e.g.
#   nice -n 19 env NUMBA_NUM_THREADS=2 nohup scripts/campaign.sh runs > runs/campaign.log 2>&1 &
# (the `disph` it calls is the one on PATH / PYTHONPATH).  Only one runner per OUTPUT_DIR: a lock
# file (OUTPUT_DIR/campaign.lock) refuses a second one.

# The whole body is one function, read before it starts, so editing this file cannot change a
# runner that is already going.
main() {
    set -u
    if [ $# -ne 1 ]; then
        echo "usage: $0 OUTPUT_DIR" >&2
        return 2
    fi
    local out=$1
    mkdir -p "$out/logs" || return 2
    exec 9>"$out/campaign.lock"
    if ! flock -n 9; then
        echo "campaign: another runner holds $out/campaign.lock" >&2
        return 2
    fi

    # grid size and scheme (as --schemes takes it), in the order they run
    local queue=(
        "32 ssph" "32 disph" "32 ssph+ac0.01" "32 ssph+ac0.1" "32 ssph+ac1" "32 ssph+ac5"
        "64 disph" "64 ssph" "64 ssph+ac0.1" "64 ssph+ac0.01" "64 ssph+ac1"
    )
    local entry grid scheme label dir log restart status
    for entry in "${queue[@]}"; do
        read -r grid scheme <<<"$entry"
        label=${scheme/+ac/_ac}
        dir="$out/sb$grid/$label"
        log="$out/logs/sb${grid}_$label.log"
        if [ -f "$dir/run.json" ] && grep -q '"finished": true' "$dir/run.json"; then
            echo "$(date -u '+%F %T') sb$grid $label: finished, skipped"
            continue
        fi
        restart=()
        if [ -f "$dir/checkpoint.hdf5" ]; then
            restart=(--restart)
        fi
        echo "$(date -u '+%F %T') sb$grid $label: start ${restart[*]:-from ICs} (log $log)"
        disph santa-barbara --grid-size "$grid" --schemes "$scheme" --output "$out/sb$grid" \
            --no-analysis "${restart[@]}" >>"$log" 2>&1
        status=$?
        echo "$(date -u '+%F %T') sb$grid $label: exit status $status"
        if [ "$status" -ne 0 ]; then
            echo "campaign: stopped at sb$grid $label (see $log)" >&2
            return "$status"
        fi
    done
    echo "$(date -u '+%F %T') campaign: queue done"
}

main "$@"
exit $?
