#!/usr/bin/env bash
# Issue 15: a folder of object-free photos that training never saw, for `yk6d eval --negatives`.
#   scripts/experiments/negative_photos.sh [OUT]      (default runs/exp/negative_photos)
# Sources: the photographs scripts/fetch-assets extracts (its cache, or FETCHED=DIR) that are not among the
# bundled backgrounds (assets/backgrounds, the training's), and opencv-doc's example photographs whose
# opencv_<name>.jpg is not bundled either (diagrams, logos, calibration boards and text pages left out). Each
# photo is used whole and as its four quarters (ImageMagick), so that the fraction has a finer step.
set -euo pipefail
cd "$(dirname "$0")/../.."
out=${1:-runs/exp/negative_photos}
fetched=${FETCHED:-${XDG_CACHE_HOME:-$HOME/.cache}/yk6d/assets}/backgrounds
examples=/usr/share/doc/opencv-doc/examples/data
[[ -d $fetched ]] || { echo "negative_photos: no $fetched (run scripts/fetch-assets --models 0, or set FETCHED)" >&2; exit 2; }
command -v convert >/dev/null || { echo "negative_photos: needs ImageMagick's convert" >&2; exit 2; }
rm -rf "$out.tmp" && mkdir -p "$out.tmp"
n=0
add() {  # add PHOTO NAME: the photo and its four quarters
  convert "$1" -auto-orient -strip "$out.tmp/$2.jpg"
  for corner in NorthWest NorthEast SouthWest SouthEast; do
    convert "$1" -auto-orient -strip -gravity "$corner" -crop 50%x50%+0+0 +repage "$out.tmp/$2_$corner.jpg"
  done
  n=$((n + 1))
}
for f in "$fetched"/*.jpg; do
  b=$(basename "$f")
  [[ -e assets/backgrounds/$b ]] && continue
  add "$f" "${b%.jpg}"
done
if [[ -d $examples ]]; then
  for f in "$examples"/*.jpg "$examples"/*.png; do
    s=$(basename "${f%.*}")
    [[ -e assets/backgrounds/opencv_$s.jpg ]] && continue
    case $s in
      *logo*|*Logo*|chessboard|digits|gradient|mask|notes|ml|templ|tmpl|cards|detect_blob|imageText*|text_*|pic[0-9]|box|left[0-9]*|right[0-9]*|aloeGT|alphabet*|ellipses|sudoku|starry_night) continue ;;
    esac
    [[ -e $fetched/opencv_$s.jpg ]] && continue  # already taken above
    add "$f" "opencvdoc_$s"
  done
fi
rm -rf "$out" && mv "$out.tmp" "$out"
echo "negative_photos: $n photos, $(ls "$out" | wc -l) images in $out"
