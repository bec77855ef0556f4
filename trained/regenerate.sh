#!/usr/bin/env bash
# Re-run every shipped artefact of trained/method1..3 and trained/baseline from the shipped controllers.
#
# Usage, from the repository root with the project's environment active:
#   trained/regenerate.sh [STEP ...]
# Steps (all by default, in this order): evaluate stochastic reference regions adaptive profiles classical
# report. stochastic: evaluation_stochastic.json of method1..3, their policies sampling as in training.
# CONTROLLERS="method1 lqr" limits the evaluate step to those (default: baseline lqr method1 method2 method3).
# Each step writes into the controllers' directories (see trained/README.md for what each file is), with the
# terminal output of regions in region.log and of the report in report.log. Seed 0 everywhere, so that a
# re-run on the same code and controllers gives the same files.
set -euo pipefail
cd "$(dirname "$0")/.."

WORKERS="${WORKERS:-2}"
steps=("$@")
[ ${#steps[@]} -eq 0 ] && steps=(evaluate stochastic reference regions adaptive profiles classical report)

evaluate() {
    for name in ${CONTROLLERS:-baseline lqr method1 method2 method3}; do
        spec="trained/$name"
        case $name in baseline | lqr) spec=$name ;; esac
        mkdir -p "trained/$name"
        balance evaluate --controller "$spec" --trials 1000 --seed 0 --workers "$WORKERS" \
            --out "trained/$name/evaluation.json" --json > /dev/null
        echo "evaluated $name"
    done
}

stochastic() {
    for name in method1 method2 method3; do
        balance evaluate --controller "trained/$name" --trials 1000 --seed 0 --workers "$WORKERS" --stochastic \
            --out "trained/$name/evaluation_stochastic.json" --json > /dev/null
        echo "evaluated trained/$name, stochastic"
    done
}

region() {  # region CONTROLLER OUT [balance region flags...]
    local controller=$1 out=$2
    shift 2
    mkdir -p "$out"
    balance region --controller "$controller" --seed 0 --workers "$WORKERS" --out "$out" "$@" \
        > "$out/region.log" 2>&1
    echo "region $out"
}

reference() { region trained/method1 trained/method1/reference --trials 10000; }

regions() {
    for name in method2 method3; do
        region "trained/$name" "trained/$name/region" --trials 1000
    done
}

adaptive() { region trained/method1 trained/method1/adaptive --strategy adaptive; }

profiles() {
    for dir in trained/method1/profiles/*/; do
        region trained/method1 "${dir%/}" --trials 1000 --profile "${dir}profile.json"
    done
}

classical() { region lqr trained/lqr/region --trials 1000; }  # beside trained/method1/profiles/healthy

report() {
    mkdir -p trained/method1/report
    balance report --controller trained/method1 --out trained/method1/report --seed 0 \
        --region "method 1=trained/method1/reference/region.json" \
        --region "method 2=trained/method2/region/region.json" \
        --region "method 3=trained/method3/region/region.json" > trained/method1/report/report.log 2>&1
    echo "report trained/method1/report"
}

for step in "${steps[@]}"; do
    "$step"
done
