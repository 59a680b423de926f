#!/usr/bin/env bash
# The pretrained start (docs/experiments.md, "A pretrained start"): yk6d11n trained once on the stream of the
# CC0 models scripts/fetch-assets extracts, minus the bundled pack's 8 (so it never saw the demo's woodToy),
# then its last EMA weights exported to runs/pretrain/yk6d11n-stream.pt, a start for a per-object run:
#   yk6d train ... weights=runs/pretrain/yk6d11n-stream.pt weights_classes=false
# The demo does not start from it: on the demo's 20 epochs it bought nothing (docs/experiments.md, "A pretrained start").
#   scripts/pretrain.sh [--resume] [key=value ...]     (keys as configs/train.yaml, e.g. epochs=10)
# Env: YK6D (the binary, default build/app/yk6d), ASSETS (the fetch-assets cache, default its own default),
# RUN (the training folder, default runs/pretrain/yk6d11n-stream), OUT (default runs/pretrain/yk6d11n-stream.pt).
# About 65 minutes on 2 cores at the recipe's 50 epochs (77 s each: 159 classes widen the class branch). --resume continues a killed run from its last.pt.
set -euo pipefail
cd "$(dirname "$0")/.."
yk6d=${YK6D:-build/app/yk6d}
assets=${ASSETS:-${XDG_CACHE_HOME:-$HOME/.cache}/yk6d/assets}
run=${RUN:-runs/pretrain/yk6d11n-stream}
out=${OUT:-runs/pretrain/yk6d11n-stream.pt}
resume=0
if [[ ${1:-} == --resume ]]; then resume=1; shift; fi
[[ -x $yk6d ]] || { echo "pretrain: no $yk6d (build first: scripts/setup.sh)" >&2; exit 2; }
scripts/fetch-assets --out "$assets" --backgrounds 0
command -v jq >/dev/null || { echo "pretrain: needs jq" >&2; exit 2; }
# Every fetched model that is not in the bundled pack, less the 6 whose MTL names texture files the package
# lacks (docs/assets.md); names are folder names (no commas or spaces).
objects=$(jq -r '[.[] | select(.in_bundled_pack | not) | select((.notes // [] | tostring | test("not in the folder")) | not)
  | .name] | join(",")' "$assets/models/models.json")
[[ -n $objects ]] || { echo "pretrain: $assets/models/models.json lists no model outside the bundled pack" >&2; exit 2; }
echo "pretrain: $(tr ',' '\n' <<<"$objects" | wc -l) objects from $assets" >&2
if ((resume)); then
  "$yk6d" train --resume "$run/weights/last.pt"
else
  "$yk6d" train --config configs/recipes/pretrain.yaml project="$(dirname "$run")" name="$(basename "$run")" \
    gen.assets="$assets" gen.objects="$objects" "$@"
fi
# The last epoch's EMA weights without the optimiser (best.pt is chosen by a pose fitness that means nothing for
# a start of 159 classes), written atomically.
mkdir -p "$(dirname "$out")"
"$yk6d" export --weights "$run/weights/last.pt" --format pt --out "$out"
