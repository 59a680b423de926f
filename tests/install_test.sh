#!/usr/bin/env bash
# The installed package: `cmake --install` into a temporary prefix, examples/estimate_pose configured against it
# with find_package(yk6d) alone, built, and run on a generated image; its poses equal `yk6d predict`'s.
# Usage: install_test.sh BUILD_DIR SOURCE_DIR /path/to/yk6d      (bash, cmake, awk, grep, sed)
set -u
BUILD=${1:?usage: install_test.sh BUILD_DIR SOURCE_DIR YK6D}
SRC=${2:?}
YK6D=${3:?}
TMP=$(mktemp -d "${TMPDIR:-/tmp}/yk6d_install.XXXXXX")
trap 'rm -rf "$TMP"' EXIT
failures=0
fail() { echo "FAIL: $*" >&2; failures=$((failures + 1)); }

cmake --install "$BUILD" --prefix "$TMP/prefix" >"$TMP/install.log" 2>&1 || { cat "$TMP/install.log" >&2; fail "cmake --install"; }
libdir=$(ls -d "$TMP"/prefix/lib* | head -n1)
for f in include/yk6d/yk6d.hpp bin/yk6d; do [[ -e $TMP/prefix/$f ]] || fail "not installed: $f"; done
for f in libyk6d.so cmake/yk6d/yk6dConfig.cmake cmake/yk6d/yk6dConfigVersion.cmake cmake/yk6d/yk6dTargets.cmake; do
  [[ -e $libdir/$f ]] || fail "not installed: ${libdir#"$TMP/prefix/"}/$f"
done
# The public header names no LibTorch, and neither does the package's interface.
grep -q "torch" "$TMP/prefix/include/yk6d/yk6d.hpp" && fail "yk6d.hpp mentions torch"
grep -qi "torch" "$libdir"/cmake/yk6d/*.cmake && fail "the CMake package mentions torch"

cmake -S "$SRC/examples/estimate_pose" -B "$TMP/example" -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH="$TMP/prefix" >"$TMP/cfg.log" 2>&1 ||
  { cat "$TMP/cfg.log" >&2; fail "the example does not configure against the installed package"; }
cmake --build "$TMP/example" >"$TMP/build.log" 2>&1 || { tail -20 "$TMP/build.log" >&2; fail "the example does not build"; }
# The camera loop example: configures and builds against the package alone; a source it cannot open is a
# one-line error and exit 2.
cmake -S "$SRC/examples/camera_loop" -B "$TMP/camera" -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH="$TMP/prefix" >"$TMP/cfg2.log" 2>&1 ||
  { cat "$TMP/cfg2.log" >&2; fail "examples/camera_loop does not configure against the installed package"; }
cmake --build "$TMP/camera" >"$TMP/build2.log" 2>&1 || { tail -20 "$TMP/build2.log" >&2; fail "examples/camera_loop does not build"; }
[[ $failures -eq 0 ]] || { echo "install_test: $failures failure(s)" >&2; exit 1; }

cd "$TMP"
gen=(width=160 height=120 fx=143.1 fy=143.4 cx=80 cy=60 d_min=0.3 d_max=0.5 renderers=1)
"$YK6D" train imgsz=64 batch=2 epochs=1 epoch_images=2 val_images=1 calib_images=8 project=runs name=tiny "${gen[@]/#/gen.}" >/dev/null 2>err ||
  { cat err >&2; fail "tiny train"; }
"$YK6D" generate --out data --count 1 --seed 5 "${gen[@]}" >/dev/null 2>err || { cat err >&2; fail "generate"; }
img=$(find data -path '*/rgb/*' -type f | head -n1)
"$YK6D" predict --weights runs/tiny/weights/best.pt --source "$img" --camera 143.1,143.4,80,60,160,120 --conf 0 --save-csv \
  --project pred --name p >/dev/null 2>err || { cat err >&2; fail "predict"; }
"$TMP/example/estimate_pose" runs/tiny/weights/best.pt "$img" 143.1,143.4,80,60 0 >example.jsonl 2>err || { cat err >&2; fail "estimate_pose"; }
"$TMP/camera/camera_loop" runs/tiny/weights/best.pt "$TMP/no_such_clip.avi" 143.1,143.4,80,60 >/dev/null 2>err
rc=$?
[[ $rc -eq 2 && $(wc -l <err) -eq 1 ]] && grep -q "no_such_clip.avi: cannot open as a video" err || fail "camera_loop on a missing clip: exit $rc, $(cat err)"

# score and t (mm) of each pose: the CSV's columns 4 and 6, the example's "score" and "t_m2c" (m).
awk -F, 'NR > 1 { print $4, $6 }' pred/p/results.csv >cli.txt
sed -E 's/.*"score": ([^,]+),.*"t_m2c": \[([^,]+), ([^,]+), ([^]]+)\].*/\1 \2 \3 \4/' example.jsonl |
  awk '{ printf "%s %.9g %.9g %.9g\n", $1, $2 * 1000, $3 * 1000, $4 * 1000 }' >api.txt
n_cli=$(wc -l <cli.txt)
n_api=$(wc -l <api.txt)
[[ $n_cli -gt 0 && $n_cli -eq $n_api ]] || fail "predict gave $n_cli poses, the example $n_api"
paste -d' ' cli.txt api.txt | awk '
  function d(a, b) { return a > b ? a - b : b - a }
  { if (d($1, $5) > 1e-6 || d($2, $6) > 1e-4 || d($3, $7) > 1e-4 || d($4, $8) > 1e-4) { bad++; if (bad < 4) print "differs: " $0 } }
  END { exit bad > 0 }' >&2 || fail "the example's poses differ from predict's"

if [[ $failures -gt 0 ]]; then echo "install_test: $failures failure(s)" >&2; exit 1; fi
echo "install_test: installed package, example build and $n_api poses equal to predict's"
