#!/usr/bin/env bash
# CLI behaviour of `yk6d`: --help lists the subcommands, `info --json` prints the documented keys with sane
# values, and bad input exits with code 2 and exactly one stderr line that names the file (or bad value).
# Usage: cli_test.sh /path/to/yk6d
# Only bash, grep, sed, tr and awk: no jq or python on CI.
set -u

YK6D=${1:?usage: cli_test.sh /path/to/yk6d}
if [[ ! -x "$YK6D" ]]; then
  echo "FAIL: $YK6D is not an executable" >&2
  exit 1
fi

TMP=$(mktemp -d "${TMPDIR:-/tmp}/yk6d_cli_test.XXXXXX")
trap 'rm -rf "$TMP"' EXIT

failures=0
checks=0
fail() {
  echo "FAIL: $*" >&2
  failures=$((failures + 1))
}
pass() { checks=$((checks + 1)); }

# ---- --help -------------------------------------------------------------------------------------------------
out=$("$YK6D" --help 2>&1)
rc=$?
[[ $rc -eq 0 ]] && pass || fail "--help exited with $rc"
if grep -Eq '^[[:space:]]+info[[:space:]]' <<<"$out"; then pass; else fail "--help does not list the info subcommand: $out"; fi

# ---- info woodToy --json -----------------------------------------------------------------------------------
json=$("$YK6D" info woodToy --json 2>"$TMP/err")
rc=$?
[[ $rc -eq 0 ]] && pass || fail "info woodToy --json exited with $rc: $(cat "$TMP/err")"
[[ ! -s "$TMP/err" ]] && pass || fail "info woodToy --json wrote to stderr: $(cat "$TMP/err")"
flat=$(tr -d ' \n\t' <<<"$json")  # one line, no blanks: "key":value,...

for key in vertices faces unit bbox_min bbox_max size diameter textured symmetries; do
  if grep -q "\"$key\":" <<<"$flat"; then pass; else fail "info --json has no key '$key'"; fi
done

# value of a scalar key, and the three numbers of an array key
scalar() { grep -o "\"$1\":[^,}]*" <<<"$flat" | head -n1 | sed 's/^"[^"]*"://'; }
array3() { grep -o "\"$1\":\[[^]]*\]" <<<"$flat" | head -n1 | sed 's/^"[^"]*":\[//; s/\]$//; s/,/ /g'; }
# in_range VALUE LO HI: LO <= VALUE <= HI (numbers)
in_range() { awk -v v="$1" -v lo="$2" -v hi="$3" 'BEGIN { exit !(v ~ /^-?[0-9.eE+-]+$/ && v + 0 >= lo && v + 0 <= hi) }'; }

# woodToy facts (assets/models/models.json): 1914 vertices, 3482 triangles, cm, extent 7.65 x 11.65 x 5.96 cm,
# diameter 12.3747 cm, textured, no symmetry.
v=$(scalar vertices)
[[ "$v" == 1914 ]] && pass || fail "vertices is '$v', expected 1914"
f=$(scalar faces)
[[ "$f" == 3482 ]] && pass || fail "faces is '$f', expected 3482"
u=$(scalar unit)
[[ "$u" == '"cm"' ]] && pass || fail "unit is '$u', expected \"cm\""
t=$(scalar textured)
[[ "$t" == true ]] && pass || fail "textured is '$t', expected true"
d=$(scalar diameter)
in_range "$d" 0.12374 0.12375 && pass || fail "diameter is '$d', expected 0.123747 m"

read -r sx sy sz <<<"$(array3 size)"
in_range "${sx:-x}" 0.07649 0.07651 && in_range "${sy:-x}" 0.11649 0.11651 && in_range "${sz:-x}" 0.05959 0.05961 &&
  pass || fail "size is '$sx $sy $sz', expected 0.0765 0.1165 0.0596 m"
read -r ax ay az <<<"$(array3 bbox_min)"
read -r bx by bz <<<"$(array3 bbox_max)"
# re-centred: bbox_min = -bbox_max = -size/2
in_range "${ax:-x}" -0.038251 -0.038249 && in_range "${ay:-x}" -0.058251 -0.058249 && in_range "${az:-x}" -0.029801 -0.029799 &&
  pass || fail "bbox_min is '$ax $ay $az', expected -0.03825 -0.05825 -0.0298"
in_range "${bx:-x}" 0.038249 0.038251 && in_range "${by:-x}" 0.058249 0.058251 && in_range "${bz:-x}" 0.029799 0.029801 &&
  pass || fail "bbox_max is '$bx $by $bz', expected 0.03825 0.05825 0.0298"
grep -q '"symmetries":{"continuous":\[\],"discrete":\[\]}' <<<"$flat" && pass ||
  fail "symmetries of woodToy should be empty: $(grep -o '"symmetries":{[^}]*}' <<<"$flat")"

# A symmetric object lists its axis.
sym=$("$YK6D" info desklamp --json 2>/dev/null | tr -d ' \n\t')
grep -q '"continuous":\[{"axis":\[0\(\.0\)\?,1\(\.0\)\?,0\(\.0\)\?\]' <<<"$sym" && pass ||
  fail "desklamp should be continuous about Y: $(grep -o '"symmetries":.*' <<<"$sym")"

# ---- info --symmetry: measured, and printed as the models.json entry to declare ---------------------------
msym=$("$YK6D" info --symmetry mamadeira 2>"$TMP/err")
rc=$?
[[ $rc -eq 0 ]] && pass || fail "info --symmetry mamadeira exited with $rc: $(cat "$TMP/err")"
grep -q '^models.json  "name": "mamadeira", "symmetry_type": "continuous", "symmetry_axis": "Y"$' <<<"$msym" && pass ||
  fail "info --symmetry mamadeira should print its continuous Y entry: $(grep models.json <<<"$msym")"
mjson=$("$YK6D" info --symmetry --json mamadeira 2>/dev/null | tr -d ' \n\t')
grep -q '"models_json":{"symmetry_axis":"Y","symmetry_type":"continuous"}' <<<"$mjson" && pass ||
  fail "info --symmetry --json: models_json should be the continuous Y entry: $(grep -o '"models_json":{[^}]*}' <<<"$mjson")"
# ---- a glTF file (catches tinygltf being shadowed by libdraco's copy at link time) ------------------------
# Box (0,0,0)-(0.1,0.2,0.3) m, 8 float positions + 36 uint16 indices, under a node scaled by (2, 1, 1):
# 0.2 x 0.2 x 0.3 m, diameter sqrt(0.17) = 0.412311 m.
cat >"$TMP/box.gltf" <<'GLTF'
{"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
 "nodes": [{"translation": [1, 2, 3], "scale": [2, 1, 1], "mesh": 0}],
 "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
 "buffers": [{"byteLength": 168, "uri": "data:application/octet-stream;base64,AAAAAAAAAAAAAAAAzczMPQAAAAAAAAAAAAAAAM3MTD4AAAAAzczMPc3MTD4AAAAAAAAAAAAAAACamZk+zczMPQAAAACamZk+AAAAAM3MTD6amZk+zczMPc3MTD6amZk+AAACAAYAAAAGAAQAAQAFAAcAAQAHAAMAAAAEAAUAAAAFAAEAAgADAAcAAgAHAAYAAAABAAMAAAADAAIABAAGAAcABAAHAAUA"}],
 "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 96}, {"buffer": 0, "byteOffset": 96, "byteLength": 72}],
 "accessors": [{"bufferView": 0, "componentType": 5126, "count": 8, "type": "VEC3", "min": [0, 0, 0], "max": [0.1, 0.2, 0.3]},
               {"bufferView": 1, "componentType": 5123, "count": 36, "type": "SCALAR"}]}
GLTF
# Its measured symmetries: 0.2 x 0.2 x 0.3 m, so quarter turns about z and half turns about x and y.
bsym=$("$YK6D" info --symmetry "$TMP/box.gltf" 2>&1 | grep '^models.json')
[[ $bsym == *'"symmetry_type": "discrete", "symmetry_axis": "XYZ", "symmetry_order": [2, 2, 4]' ]] && pass ||
  fail "info --symmetry box.gltf should find [2, 2, 4] about XYZ: $bsym"
gjson=$("$YK6D" info "$TMP/box.gltf" --json 2>"$TMP/err")
rc=$?
[[ $rc -eq 0 ]] && pass || fail "info box.gltf exited with $rc: $(cat "$TMP/err")"
flat=$(tr -d ' \n\t' <<<"$gjson")
[[ "$(scalar faces)" == 12 && "$(scalar vertices)" == 8 && "$(scalar unit)" == '"m"' ]] && pass ||
  fail "box.gltf: faces '$(scalar faces)' vertices '$(scalar vertices)' unit '$(scalar unit)', expected 12, 8, \"m\""
read -r sx sy sz <<<"$(array3 size)"
in_range "${sx:-x}" 0.199999 0.200001 && in_range "${sy:-x}" 0.199999 0.200001 && in_range "${sz:-x}" 0.299999 0.300001 &&
  in_range "$(scalar diameter)" 0.412310 0.412312 && pass ||
  fail "box.gltf: size '$sx $sy $sz' diameter '$(scalar diameter)', expected 0.2 0.2 0.3 and 0.412311"

# ---- bad input: exit code 2, exactly one line on stderr naming the file -----------------------------------
# expect_error NAME_IN_MESSAGE ARGS...
expect_error() {
  local needle=$1
  shift
  "$YK6D" "$@" >"$TMP/out" 2>"$TMP/err"
  local rc=$?
  local lines
  lines=$(awk 'END { print NR }' "$TMP/err")
  if [[ $rc -ne 2 ]]; then
    fail "'yk6d $*' exited with $rc, expected 2 (stderr: $(cat "$TMP/err"))"
  elif [[ "$lines" -ne 1 ]]; then
    fail "'yk6d $*' printed $lines lines on stderr, expected exactly 1: $(cat "$TMP/err")"
  elif ! grep -qF -- "$needle" "$TMP/err"; then
    fail "'yk6d $*' error does not name '$needle': $(cat "$TMP/err")"
  else
    pass
  fi
}

missing="$TMP/no/such/model.obj"
expect_error "$missing" info "$missing"

printf 'this is not\x01\x02\x03 a mesh\n%s\n' "$(head -c 300 /dev/urandom | tr -dc 'a-z0-9 ' )" >"$TMP/junk.xyz"
expect_error "$TMP/junk.xyz" info "$TMP/junk.xyz"

printf 'v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n' >"$TMP/nofaces.obj"
expect_error "$TMP/nofaces.obj" info "$TMP/nofaces.obj"

printf 'v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n' >"$TMP/nan.obj"
expect_error "$TMP/nan.obj" info "$TMP/nan.obj"

expect_error furlong info woodToy --unit furlong

# Also with --json: errors still go to stderr as one line.
expect_error "$TMP/nan.obj" info "$TMP/nan.obj" --json

# An unknown object name.
expect_error noSuchObject info noSuchObject

# ---- board, calibrate, annotate (calib/) ------------------------------------------------------------------
out=$("$YK6D" board --type charuco --squares 5x4 --square-mm 30 --dpi 100 --out "$TMP/boards/b.png" 2>"$TMP/err")
rc=$?
[[ $rc -eq 0 && -s "$TMP/boards/b.png" && -s "$TMP/boards/b.yaml" ]] && pass || fail "board exited with $rc or wrote no b.png + b.yaml: $(cat "$TMP/err")"
grep -q "charuco:5x4:30:22.5:DICT_5X5_100" <<<"$out" && pass || fail "board does not print its inline form: $out"
grep -q '^square_mm: 30' "$TMP/boards/b.yaml" && pass || fail "b.yaml has no square_mm: 30: $(cat "$TMP/boards/b.yaml")"
# The sheet at 100 dpi: 5 x 118 px squares plus two 39 px margins across.
[[ $(od -An -tu1 -j16 -N8 "$TMP/boards/b.png" | awk '{print $3*256+$4, $7*256+$8}') == "668 550" ]] && pass \
  || fail "b.png is not 668 x 550 px: $(od -An -tu1 -j16 -N8 "$TMP/boards/b.png")"
expect_error "DICT_NOPE" board --dict DICT_NOPE
expect_error "--squares '7by5'" board --squares 7by5
mkdir -p "$TMP/empty"
expect_error "$TMP/empty" calibrate --images "$TMP/empty" --board "$TMP/boards/b.yaml"
printf 'type: [charuco\n' >"$TMP/broken.yaml"
expect_error "$TMP/broken.yaml" calibrate --images "$TMP/empty" --board "$TMP/broken.yaml"
printf 'not a video' >"$TMP/clip.mp4"
expect_error "$TMP/clip.mp4" calibrate --images "$TMP/clip.mp4" --board "$TMP/boards/b.yaml"
cp "$TMP/boards/b.png" "$TMP/empty/blank.png"  # the sheet itself, but a 30 mm chessboard is asked for
expect_error "no board found in any of the 1 images" calibrate --images "$TMP/empty" --board chessboard:9x6:30
printf '{"fx": 500}' >"$TMP/cam_bad.json"
expect_error "$TMP/cam_bad.json" annotate --images "$TMP/empty" --board "$TMP/boards/b.yaml" --camera "$TMP/cam_bad.json" --model woodToy \
  --out "$TMP/ann" --object-pose "1 0 0 0 1 0 0 0 1 0 0 0"
printf '{"fx": 500, "fy": 500, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480}' >"$TMP/cam.json"
expect_error "camera.json: is 640x480, the photos 668x550" annotate --images "$TMP/empty" --board "$TMP/boards/b.yaml" --camera "$TMP/cam.json" \
  --model woodToy --out "$TMP/ann" --object-pose "1 0 0 0 1 0 0 0 1 0 0 0"
expect_error "--object-pose" annotate --images "$TMP/empty" --board "$TMP/boards/b.yaml" --camera "$TMP/cam.json" --model woodToy \
  --out "$TMP/ann" --object-pose "1 0 0"
expect_error "--object-pose or --weights" annotate --images "$TMP/empty" --board "$TMP/boards/b.yaml" --camera "$TMP/cam.json" --model woodToy \
  --out "$TMP/ann"

# ---- summary --------------------------------------------------------------------------------------------
if [[ $failures -ne 0 ]]; then
  echo "cli_test: $failures failed, $checks passed" >&2
  exit 1
fi
echo "cli_test: all $checks checks passed"
