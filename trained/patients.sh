#!/usr/bin/env bash
# Train and measure the patient controllers of docs/patients.md, one job after another.
#
# Usage, from the repository root with the project's environment active:
#   trained/patients.sh JOB [JOB ...]
# Jobs:
#   CONDITION          method 1 retrained on trained/conditions/CONDITION/profile.json (weak30,
#                      slow_activation: 3 targets; left_weak30, left_paralysed, healthy_per_side: 6, one set a
#                      side), then its 1000-trial region on those muscles into trained/conditions/CONDITION/region
#   free-CONDITION     the same on the 6-DOF free pelvis (gait2d_free, 6 targets) for left_weak30, left_paralysed
#                      and healthy_per_side, into trained/conditions/CONDITION/free_pelvis (region/ inside)
#   dense-CONDITION    the retrained controller's dense 10,000-trial region (seed 0) on its muscles into
#                      trained/conditions/CONDITION/dense, and its page over trained/method1/reference (the
#                      healthy 10,000-trial region, sampled the same way) in dense/page
#   free-dense-CONDITION
#                      the free-pelvis retrained controller's dense region (left_weak30, left_paralysed,
#                      healthy_per_side) into trained/conditions/CONDITION/free_pelvis/dense, and for the two
#                      left conditions its page over the free-pelvis healthy dense one in free_pelvis/dense/page
#   free-not-adapted   the free-pelvis healthy controller's 1000-trial region on the muscles of left_weak30 and
#                      left_paralysed, into trained/conditions/CONDITION/free_pelvis/not_adapted, and the free pages
#   adaptive-dense     the conditioned controller's dense region on every condition's muscles, into
#                      ADAPTIVE/conditions/CONDITION/dense, and each condition's dense page again with it
#   seed1              method 1 again with seed 1 (the seed floor), and its healthy region
#   seed-page          trained/experiments/method1_seed1/page: its region over trained/method1's (the seed floor)
#   no_xcom, no_upright
#                      method 1 without the XcoM or the upright reward term (the paper's ablations), and region
#   adaptive-regions   the conditioned controller's 1000-trial region on every condition's muscles, into
#                      ADAPTIVE/conditions/CONDITION (ADAPTIVE: trained/adaptive by default)
#   healthy-regions    trained/method1's region on the muscles of every patient condition that has none yet
#   pages              trained/conditions/CONDITION/page: balance conditions over every region there is of it
#   dense-pages        trained/conditions/CONDITION/dense/page again, over the dense regions there are (no trials)
#   free-pages         trained/conditions/CONDITION/free_pelvis/page: the free-pelvis retrained region over the
#                      free-pelvis healthy one, with the planar retrained one beside
#   evaluations        evaluation.json of every retrained condition (on its muscles, free pelvis included),
#                      trained/adaptive and the experiments above: balance evaluate, 1000 trials, seed 0
#   ablation-page      trained/experiments/ablations: the two ablations' regions over the full reward's
#   classical-page     trained/lqr/page: the classical controller's region over method 1's healthy one
# Every training runs 167 iterations (trained/method1's) on one rollout worker of 32 environments, seed 0
# unless named; WORKERS (default 1) sets the region workers. A training that stops early resumes where it
# stopped when its job is run again.
set -euo pipefail
cd "$(dirname "$0")/.."

WORKERS="${WORKERS:-1}"
ADAPTIVE="${ADAPTIVE:-trained/adaptive}"
ITERATIONS=167

train() {  # train OUT [balance train flags...]
    local out=$1
    shift
    mkdir -p "$out"
    local resume=()
    [ -f "$out/checkpoint.pt" ] && resume=(--resume)
    balance train --method 1 --workers 1 --envs-per-worker 32 --iterations "$ITERATIONS" --out "$out" \
        "${resume[@]}" "$@" >> "$out/train.log" 2>&1
    echo "trained $out"
}

region() {  # region CONTROLLER OUT PROFILE [TRIALS]: seed 0, 1000 trials unless named
    mkdir -p "$2"
    balance region --controller "$1" --seed 0 --workers "$WORKERS" --trials "${4:-1000}" --out "$2" \
        --profile "$3" > "$2/region.log" 2>&1
    echo "region $2"
}

evaluation() {  # evaluation CONTROLLER PROFILE
    balance evaluate --controller "$1" --trials 1000 --seed 0 --workers "$WORKERS" --profile "$2" \
        --out "$1/evaluation.json" --json > /dev/null
    echo "evaluation $1"
}

HEALTHY=trained/conditions/healthy_per_side/profile.json
CONDITIONS=(weak30 slow_activation left_weak30 left_paralysed healthy_per_side)

condition() {
    local dir=trained/conditions/$1 flags=()
    case $1 in left_* | healthy_per_side) flags=(--symmetric-action false) ;; esac
    train "$dir" --seed 0 --profile "$dir/profile.json" "${flags[@]}"
    region "$dir" "$dir/region" "$dir/profile.json"
}

free_condition() {  # the paper's asymmetric conditions as it ran them: free pelvis, a target set per side
    local dir=trained/conditions/$1
    train "$dir/free_pelvis" --seed 0 --profile "$dir/profile.json" --symmetric-action false --pelvis-joint free
    region "$dir/free_pelvis" "$dir/free_pelvis/region" "$dir/profile.json"
}

declare -A TITLES=(
    [weak30]="All muscles 30% weaker"
    [slow_activation]="Activation and deactivation 50% slower"
    [left_weak30]="Left side 30% weaker (hemiparesis)"
    [left_paralysed]="Left side at 0% (hemiplegia)"
    [healthy_per_side]="Healthy, one set of targets a side"
)

page() {  # page CONDITION: the regions that exist, over the healthy reference trained the same way
    local c=$1 healthy=trained/method1/profiles/healthy/region.json label="healthy (trained/method1)"
    case $c in
        left_* | healthy_per_side)
            healthy=trained/conditions/healthy_per_side/region/region.json
            label="healthy, retrained with a target set per side" ;;
    esac
    [ -f "$healthy" ] || { echo "page $c: no $healthy yet" >&2; return 0; }
    local args=(--region "$label=$healthy" --healthy "$label")
    local retrained=trained/conditions/$c/region/region.json
    if [ -f "$retrained" ] && [ "$c" != healthy_per_side ]; then
        args+=(--region "retrained=$retrained" --retrained retrained)
    fi
    local other=trained/method1/profiles/$c/region.json
    [ -f "$other" ] && [ "$c" != healthy_per_side ] && args+=(--region "healthy controller, not adapted=$other")
    other=$ADAPTIVE/conditions/$c/region.json
    [ -f "$other" ] && args+=(--region "conditioned ($ADAPTIVE)=$other")
    [ "$c" = healthy_per_side ] && args+=(--region "method 1 (symmetric targets)=trained/method1/profiles/healthy/region.json")
    balance conditions "${args[@]}" --title "${TITLES[$c]}" --out "trained/conditions/$c/page" --json \
        > /dev/null
    echo "page trained/conditions/$c/page"
}

dense_page() {  # dense_page CONDITION: its dense regions over the healthy dense reference
    local dir=trained/conditions/$1 healthy="healthy (trained/method1)"
    local args=(--region "$healthy=trained/method1/reference/region.json" --healthy "$healthy")
    if [ "$1" = healthy_per_side ]; then
        args+=(--retrained "$healthy")
    else
        args+=(--region "retrained=$dir/dense/region.json" --retrained retrained)
    fi
    local conditioned=$ADAPTIVE/conditions/$1/dense/region.json
    [ -f "$conditioned" ] && args+=(--region "conditioned ($ADAPTIVE)=$conditioned")
    mkdir -p "$dir/dense"
    balance conditions "${args[@]}" --title "${TITLES[$1]}, 10,000 trials" --out "$dir/dense/page" --json > /dev/null
    echo "page $dir/dense/page"
}

free_page() {  # free_page CONDITION (left_weak30 or left_paralysed)
    local c=$1 healthy=trained/conditions/healthy_per_side/free_pelvis/region/region.json
    local label="healthy, free pelvis" dir=trained/conditions/$1
    for needed in "$healthy" "$dir/free_pelvis/region/region.json"; do
        [ -f "$needed" ] || { echo "free page $c: no $needed yet" >&2; return 0; }
    done
    local not_adapted=() other=$dir/free_pelvis/not_adapted/region.json
    [ -f "$other" ] && not_adapted=(--region "healthy free-pelvis controller, not adapted=$other")
    balance conditions --region "$label=$healthy" --healthy "$label" \
        --region "retrained, free pelvis=$dir/free_pelvis/region/region.json" --retrained "retrained, free pelvis" \
        --region "retrained, planar pelvis=$dir/region/region.json" \
        --region "healthy, planar pelvis=trained/conditions/healthy_per_side/region/region.json" \
        "${not_adapted[@]}" --title "${TITLES[$c]}, free pelvis" --out "$dir/free_pelvis/page" --json > /dev/null
    echo "page $dir/free_pelvis/page"
}

free_dense_page() {  # free_dense_page CONDITION (left_weak30 or left_paralysed)
    local dir=trained/conditions/$1/free_pelvis/dense label="healthy, free pelvis"
    local healthy=trained/conditions/healthy_per_side/free_pelvis/dense/region.json
    for needed in "$healthy" "$dir/region.json"; do
        [ -f "$needed" ] || { echo "free dense page $1: no $needed yet" >&2; return 0; }
    done
    balance conditions --region "$label=$healthy" --healthy "$label" \
        --region "retrained, free pelvis=$dir/region.json" --retrained "retrained, free pelvis" \
        --title "${TITLES[$1]}, free pelvis, 10,000 trials" --out "$dir/page" --json > /dev/null
    echo "page $dir/page"
}

for job in "$@"; do
    case $job in
        seed1)
            train trained/experiments/method1_seed1 --seed 1
            region trained/experiments/method1_seed1 trained/experiments/method1_seed1/region "$HEALTHY" ;;
        no_xcom | no_upright)
            dir=trained/experiments/ablation_$job
            train "$dir" --seed 0 "--w-${job#no_}" 0
            region "$dir" "$dir/region" "$HEALTHY" ;;
        adaptive-regions)
            for c in "${CONDITIONS[@]}"; do
                region "$ADAPTIVE" "$ADAPTIVE/conditions/$c" "trained/conditions/$c/profile.json"
            done ;;
        evaluations)
            for c in "${CONDITIONS[@]}"; do evaluation "trained/conditions/$c" "trained/conditions/$c/profile.json"; done
            for c in left_weak30 left_paralysed healthy_per_side; do
                dir=trained/conditions/$c/free_pelvis
                [ -f "$dir/controller.pt" ] && evaluation "$dir" "trained/conditions/$c/profile.json"
            done
            for dir in trained/adaptive trained/experiments/{method1_seed1,ablation_no_xcom,ablation_no_upright}; do
                evaluation "$dir" "$HEALTHY"
            done ;;
        seed-page)
            balance conditions --region "method 1, seed 0=trained/method1/profiles/healthy/region.json" \
                --region "method 1, seed 1=trained/experiments/method1_seed1/region/region.json" \
                --healthy "method 1, seed 0" --retrained "method 1, seed 1" \
                --title "Method 1 trained twice, differing only in seed (the seed floor)" \
                --out trained/experiments/method1_seed1/page --json > /dev/null
            echo "page trained/experiments/method1_seed1/page" ;;
        ablation-page)
            balance conditions --region "full reward=trained/method1/profiles/healthy/region.json" \
                --region "no upright term=trained/experiments/ablation_no_upright/region/region.json" \
                --region "no XcoM term=trained/experiments/ablation_no_xcom/region/region.json" \
                --healthy "full reward" --title "Method 1 without a reward term (the paper's ablations)" \
                --out trained/experiments/ablations --json > /dev/null
            echo "page trained/experiments/ablations" ;;
        classical-page)
            balance conditions --region "method 1=trained/method1/profiles/healthy/region.json" \
                --region "classical LQR (no learning)=trained/lqr/region/region.json" --healthy "method 1" \
                --title "Healthy: the classical controller beside method 1" --out trained/lqr/page --json > /dev/null
            echo "page trained/lqr/page" ;;
        free-pages)
            for c in left_weak30 left_paralysed; do free_page "$c"; done ;;
        free-not-adapted)
            for c in left_weak30 left_paralysed; do
                region trained/conditions/healthy_per_side/free_pelvis "trained/conditions/$c/free_pelvis/not_adapted" \
                    "trained/conditions/$c/profile.json"
                free_page "$c"
            done ;;
        pages)
            for c in "${CONDITIONS[@]}"; do page "$c"; done ;;
        dense-pages)
            for c in "${CONDITIONS[@]}"; do dense_page "$c"; done ;;
        healthy-regions)
            for c in "${CONDITIONS[@]:0:4}"; do
                out=trained/method1/profiles/$c
                [ -f "$out/region.json" ] || region trained/method1 "$out" "trained/conditions/$c/profile.json"
            done ;;
        dense-weak30 | dense-slow_activation | dense-left_weak30 | dense-left_paralysed)
            c=${job#dense-}
            region "trained/conditions/$c" "trained/conditions/$c/dense" "trained/conditions/$c/profile.json" 10000
            dense_page "$c" ;;
        free-dense-left_weak30 | free-dense-left_paralysed | free-dense-healthy_per_side)
            c=${job#free-dense-}
            dir=trained/conditions/$c/free_pelvis
            region "$dir" "$dir/dense" "trained/conditions/$c/profile.json" 10000
            [ "$c" = healthy_per_side ] || free_dense_page "$c" ;;
        adaptive-dense)
            for c in "${CONDITIONS[@]}"; do
                region "$ADAPTIVE" "$ADAPTIVE/conditions/$c/dense" "trained/conditions/$c/profile.json" 10000
                dense_page "$c"
            done ;;
        free-left_weak30 | free-left_paralysed | free-healthy_per_side)
            free_condition "${job#free-}" ;;
        *)
            [ -f "trained/conditions/$job/profile.json" ] || { echo "unknown job $job" >&2; exit 2; }
            condition "$job" ;;
    esac
done
