#!/usr/bin/env bash
# The held-out synthetic sets that choose the built-in model's checkpoints and settings (seeds no
# training run uses; docs/model-card.md lists them), made once under DIR, then evaluated with the
# model and flags given after DIR (for example `--model runs/run11/model.safetensors`) three
# times: at the pair's size with the model's own range (`--scale 1`), with the range given (each
# set's ceiling as --max-disp), and with none (the range found for each pair). Prints bad-2.0
# (frame means), EPE and bad-1 (all pixels) of each set, and its confidence's sparsification areas. MODES="found" runs only the last;
# SAVE=FOLDER keeps each evaluation's maps and pictures (`eval --save`) in FOLDER/SET-MODE;
# SETS="L M" evaluates only those sets.
#
#     bash scripts/heldout.sh DIR [EVAL FLAGS...]
set -euo pipefail
cd "$(dirname "$0")/.."
dir="$1"
shift
gastereo=${GASTEREO:-target/release/gastereo}
# name seed size max-disp synth-flags
sets=(
    "A 1000000 192x448 192"
    "B 2000000 192x448 128"
    "C 3000000 192x448 96"
    "D 4000000 192x448 64"
    "E 5000000 192x448 128 --near 1"
    "F 6000000 192x448 128 --perspective 1"
    "G 7000000 192x448 64 --perspective 1"
    "H 8000000 192x704 320"
    "I 9000000 192x448 24"
    "J 10000000 192x448 128 --solid 1"
    "K 11000000 192x704 256 --solid 1"
    "L 12000000 192x448 128 --solid 0.5 --camera 1"
    "M 13000000 192x448 128 --solid 1 --thin 1"
)
for s in "${sets[@]}"; do
    read -r name seed size max extra <<<"$s $(true)"
    flags=$(echo "$s" | cut -d' ' -f5-)
    if [ ! -f "$dir/$name/list.txt" ]; then
        # shellcheck disable=SC2086
        "$gastereo" synth --out "$dir/$name" --count 16 --seed "$seed" --size "$size" --max-disp "$max" $flags 2>/dev/null
    fi
done
for s in "${sets[@]}"; do
    read -r name seed size max _ <<<"$s"
    if [ -n "${SETS:-}" ] && [[ " $SETS " != *" $name "* ]]; then continue; fi
    for mode in ${MODES:-size given found}; do
        range=()
        [ "$mode" = size ] && range=(--scale 1)
        [ "$mode" = given ] && range=(--max-disp "$max")
        [ -n "${SAVE:-}" ] && range+=(--save "$SAVE/$name-$mode")
        out=$("$gastereo" eval --data "$dir/$name/list.txt" "${range[@]}" "$@" 2>/dev/null)
        line=$(echo "$out" | grep 'pixels with ground truth')
        bad2=$(echo "$line" | sed -E 's/.*frame means: EPE [0-9.]+ px, bad-2 ([0-9.]+) %.*/\1/')
        epe=$(echo "$line" | sed -E 's/.*pixels with ground truth: EPE ([0-9.]+) px.*/\1/')
        bad1=$(echo "$line" | sed -E 's/.*pixels with ground truth: EPE [0-9.]+ px, bad-1 ([0-9.]+) %.*/\1/')
        sparse=$(echo "$out" | grep '^sparsification' | sed -E 's/^sparsification \(the least confident 0 to 95 % removed\): //')
        echo "$name (up to $max px) range $mode: bad-2 $bad2 %, EPE $epe px, bad-1 $bad1 % (all pixels); $sparse"
    done
done
