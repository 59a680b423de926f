#!/usr/bin/env bash
# The object suite (issue 40, docs/suite.md): one model per object of configs/suite/suite.yaml, trained with the
# recipe and evaluated on a held-out set rendered with another seed. Hours on 2 cores: not for CI.
#   scripts/suite.sh [--budget demo|2h|smoke] [--split dev|test|all] [--seed N] [--only NAME[,NAME...]]
#     demo: configs/demo/train.yaml (16 minutes an object); 2h: configs/recipes/cpu-2h.yaml; smoke: the demo
#     recipe for 1 epoch of 32 images and a 20-image test set (checks the script, measures nothing)
# Per object: runs/suite/s<N>/<name>/test_<count> (BOP test set, seed 1000 + N), runs/train/suite_<budget>_<name>_s<N>/,
# eval_<budget>.json, roll_<budget>.txt (rotation error by roll); object-free photos fire from runs/exp/negative_photos (scripts/experiments/negative_photos.sh)
# when it exists. Prints one row per object, then the median and the worst, and appends the table to
# docs/suite.md. Environment: BUILD_DIR (default build), YK6D_ASSETS (the fetched cache; default
# ~/.cache/yk6d/assets, made by scripts/fetch-assets), SUITE (another suite file, same keys).
set -euo pipefail
cd "$(dirname "$0")/.."
yk6d=${BUILD_DIR:-build}/app/yk6d
budget=demo split=all seed=0 only=""
while (($#)); do
  case "$1" in
    --budget) budget=${2:?--budget needs demo, 2h or smoke}; shift 2 ;;
    --split) split=${2:?--split needs dev, test or all}; shift 2 ;;
    --seed) seed=${2:?--seed needs a number}; shift 2 ;;
    --only) only=${2:?--only needs object names, comma-separated}; shift 2 ;;  # run in this order
    -h|--help) sed -n '2,11p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "suite.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
done
case "$budget" in
  demo) recipe=configs/demo/train.yaml; budget_keys=(time=0); count=200 ;;  # the epochs fixed: figures independent of load
  2h) recipe=configs/recipes/cpu-2h.yaml; budget_keys=(time=0); count=200 ;;
  smoke) recipe=configs/demo/train.yaml; budget_keys=(epochs=1 epoch_images=32 val_images=8 calib_images=16); count=20 ;;
  *) echo "suite.sh: --budget must be demo, 2h or smoke (got '$budget')" >&2; exit 2 ;;
esac
[[ $split == dev || $split == test || $split == all ]] || { echo "suite.sh: --split must be dev, test or all (got '$split')" >&2; exit 2; }
[[ $seed =~ ^[0-9]+$ ]] || { echo "suite.sh: --seed must be a non-negative integer (got '$seed')" >&2; exit 2; }
[[ -x $yk6d ]] || { echo "suite.sh: no $yk6d (run scripts/setup.sh)" >&2; exit 2; }
command -v jq >/dev/null || { echo "suite.sh: needs jq (apt-get install jq), to declare the fetched objects' measured symmetries" >&2; exit 2; }
suite=${SUITE:-configs/suite/suite.yaml}
fetched=${YK6D_ASSETS:-${XDG_CACHE_HOME:-$HOME/.cache}/yk6d/assets}

# One line per object: name assets views size split kinds (kinds comma-joined), from the block YAML.
entries=$(awk '
  function flush() { if (name != "") print name, assets, views, size, half, kinds; name = "" }
  /^  - name:/ { flush(); name = $3; assets = views = half = kinds = "-"; size = 0; next }
  /^    assets:/ { assets = $2 } /^    views:/ { views = $2 } /^    size:/ { size = $2 } /^    split:/ { half = $2 }
  /^    kinds:/ { sub(/^    kinds: *\[/, ""); sub(/\].*/, ""); gsub(/ /, ""); kinds = $0 }
  END { flush() }' "$suite")
[[ -n $entries ]] || { echo "suite.sh: $suite: no objects" >&2; exit 2; }

# Every entry checked before anything runs: a bad one is an error naming the object, exit 2.
defaults=(tetrapak iphone kalender teddyBear kitchenaid mamadeira desklamp)  # configs/generate.yaml's distractors
while read -r name assets views size sp kinds; do
  where="$suite: $name"
  case "$views" in upright|handheld|any|custom) ;; *) echo "suite.sh: $where: unknown view preset '$views' (upright, handheld, any or custom)" >&2; exit 2 ;; esac
  case "$sp" in dev|test) ;; *) echo "suite.sh: $where: split must be dev or test (got '$sp')" >&2; exit 2 ;; esac
  case "$assets" in
    bundled) dir=assets ;;
    fetched) dir=$fetched ;;
    *) echo "suite.sh: $where: assets must be bundled or fetched (got '$assets')" >&2; exit 2 ;;
  esac
  [[ -f $dir/models/models.json ]] || { echo "suite.sh: $where: no asset folder $dir (run scripts/fetch-assets, or set YK6D_ASSETS)" >&2; exit 2; }
  grep -q "\"name\": *\"$name\"" "$dir/models/models.json" || { echo "suite.sh: $where: no asset '$name' in $dir/models/models.json" >&2; exit 2; }
done <<<"$entries"

if [[ -n $only ]]; then  # the named objects, in the order named; an unknown name is an error
  picked=""
  for n in ${only//,/ }; do
    line=$(awk -v n="$n" '$1 == n' <<<"$entries")
    [[ -n $line ]] || { echo "suite.sh: $suite: no object '$n' (--only)" >&2; exit 2; }
    picked+="$line"$'\n'
  done
  entries=${picked%$'\n'}
fi

negatives=runs/exp/negative_photos
out=runs/suite/s$seed
mkdir -p "$out"
table=$out/table_${budget}_${split}.md
{
  echo "| object | split | kinds | views | ADD(-S) 0.1d | rot med (deg) | trans med (mm) | AR_MSSD | photos firing |"
  echo "|---|---|---|---|---|---|---|---|---|"
} >"$table"
json_mean() { tr -d ' \n' <"$1" | grep -o "\"mean\":{[^}]*" | grep -o "\"$2\":[^,}]*" | head -n1 | cut -d: -f2; }
while read -r name assets views size sp kinds; do
  [[ $split == all || $split == "$sp" ]] || continue
  dir=$([[ $assets == bundled ]] && echo "" || echo "$fetched")
  pool=()
  for d in "${defaults[@]}"; do [[ $d == "$name" ]] || pool+=("$d"); done
  distractors=$(IFS=,; echo "[${pool[*]}]")
  # The bundled photos as backgrounds, whatever the asset folder: the fetched ones are the held-out negatives.
  work=$out/$name
  mkdir -p "$work"
  if [[ -n $dir ]] && jq -e --arg n "$name" '.[] | select(.name == $n) | .symmetry == "not analysed"' "$dir/models/models.json" >/dev/null; then
    # Its symmetries, as a user declares them: measured by `yk6d info --symmetry` and written into a copy of
    # the folder's models.json. A mesh takes its symmetries from the models.json beside it, so the object's own
    # folder is copied next to that copy; every other path is made absolute (those meshes stay where they are).
    YK6D_ASSETS=$dir "$yk6d" info --symmetry --json "$name" >"$work/symmetry.json"
    mkdir -p "$work/assets/models"
    rel=$(jq -r --arg n "$name" '.[] | select(.name == $n) | .path' "$dir/models/models.json")
    rm -rf "$work/assets/$(dirname "$rel")"
    mkdir -p "$work/assets/$(dirname "$(dirname "$rel")")"
    cp -r "$dir/$(dirname "$rel")" "$work/assets/$(dirname "$rel")"
    jq --arg n "$name" --arg root "$dir" --slurpfile m "$work/symmetry.json" \
      'map(if .name == $n then . + $m[0].models_json + {symmetry: "measured by yk6d info --symmetry"} else .path = ($root + "/" + .path) end)' \
      "$dir/models/models.json" >"$work/assets/models/models.json"
    echo "   symmetry: $(jq -c .models_json "$work/symmetry.json")"
    dir=$PWD/$work/assets
  fi
  gen=(assets="$dir" "objects=[$name]" d_min=0 d_max=0 target_size="$size" "distractors=$distractors" backgrounds="$PWD/assets/backgrounds")
  [[ $views == custom ]] || gen+=(views="$views")
  run=suite_${budget}_${name}_s$seed
  echo "== $name ($sp; $kinds; views $views)"
  test=$work/test_$count  # one per size: a smoke run's 20 images never stand in for the 200
  # Rendered again when the binary is newer: the automatic depth range and the presets live in the code.
  if [[ ! $test/.done -nt $yk6d ]]; then
    rm -rf "$test"
    "$yk6d" generate --config configs/demo/generate.yaml --out "$test" --count "$count" --seed $((1000 + seed)) split=test \
      hsv_h=0 hsv_s=0 hsv_v=0 blur_prob=0 noise_std=0 "${gen[@]}"
    touch "$test/.done"
  fi
  train_gen=()
  for kv in "${gen[@]}"; do train_gen+=("gen.$kv"); done
  "$yk6d" train --config "$recipe" name="$run" seed="$seed" exist_ok=true "${budget_keys[@]}" "${train_gen[@]}" gen.targets_per_image=0
  weights=runs/train/$run/weights/best.pt
  rm -rf "runs/eval/$run"  # the name free again: eval would write runs/eval/${run}2, and the roll bins read an old run
  "$yk6d" eval --weights "$weights" --data "$test" --name "$run" --overlays 4 --json "$work/eval_$budget.json" >"$work/eval_$budget.txt"
  # Roll bins (issue 40: the error must not grow with roll): from the estimates eval wrote.
  python3 scripts/experiments/rot_by_roll.py "runs/eval/$run/results.csv" "$test/test" >"$work/roll_$budget.txt" || true
  firing="n/a"
  if [[ -d $negatives ]]; then
    "$yk6d" eval --weights "$weights" --negatives "$negatives" >"$work/negatives_$budget.txt"
    firing=$(grep -o '([0-9.]*%)' "$work/negatives_$budget.txt" | head -n1 | tr -d '()' || true)
    [[ -n $firing ]] || firing="n/a"
  fi
  printf '| %s | %s | %s | %s | %.3f | %.1f | %.1f | %.3f | %s |\n' "$name" "$sp" "$kinds" "$views" "$(json_mean "$work/eval_$budget.json" add_s_01d)" \
    "$(json_mean "$work/eval_$budget.json" rot_err_med_deg)" "$(json_mean "$work/eval_$budget.json" trans_err_med_mm)" "$(json_mean "$work/eval_$budget.json" mssd_recall)" \
    "$firing" >>"$table"
done <<<"$entries"

rows=$(tail -n +3 "$table")
[[ -n $rows ]] || { echo "suite.sh: no object in split '$split'${only:+ named $only}" >&2; exit 2; }
summary=$(awk -F'|' '{ a[NR] = $6 + 0; r[NR] = $7 + 0; n[NR] = $2 } END {
  m = NR; for (i = 1; i <= m; i++) for (j = i + 1; j <= m; j++) { if (a[j] < a[i]) { t = a[i]; a[i] = a[j]; a[j] = t } if (r[j] < r[i]) { t = r[i]; r[i] = r[j]; r[j] = t } }
  medA = (m % 2) ? a[(m + 1) / 2] : (a[m / 2] + a[m / 2 + 1]) / 2; medR = (m % 2) ? r[(m + 1) / 2] : (r[m / 2] + r[m / 2 + 1]) / 2
  printf "median ADD(-S) 0.1d %.3f, median rotation %.1f deg, worst ADD(-S) %.3f (%d objects)", medA, medR, a[1], m }' <<<"$rows")
worst=$(awk -F'|' 'NR == 1 || $6 + 0 < w { w = $6 + 0; n = $2 } END { gsub(/ /, "", n); print n }' <<<"$rows")
cat "$table"
echo "$summary; worst object: $worst"
[[ $budget == smoke ]] && exit 0  # measures nothing: not recorded
{
  echo
  echo "### $(date -u +%Y-%m-%d) \`scripts/suite.sh --budget $budget --split $split --seed $seed${only:+ --only $only}\`"
  echo
  cat "$table"
  echo
  echo "$summary; worst object: $worst."
} >>docs/suite.md
