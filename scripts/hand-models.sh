#!/usr/bin/env bash
# Fetches MediaPipe's hand and pose models from a registry package, checks them and converts them
# to ONNX for `skelfuse hands`, `skelfuse pose` and `skelfuse holistic`:
#   scripts/hand-models.sh            (once; a few minutes, most of it installing TensorFlow)
#
# - Source: the PyPI wheel mediapipe==0.10.21 (Apache-2.0; later wheels carry no models), files
#   mediapipe/modules/palm_detection/palm_detection_{full,lite}.tflite and
#   mediapipe/modules/hand_landmark/hand_landmark_{full,lite}.tflite (hands),
#   mediapipe/modules/pose_detection/pose_detection.tflite,
#   mediapipe/modules/pose_landmark/pose_landmark_full.tflite (pose, model_complexity 1) and
#   mediapipe/modules/holistic_landmark/hand_recrop.tflite (Holistic's hand regions), checked
#   against the sha256 sums below.
# - Conversion: tf2onnx 1.17.0 (`--tflite`, opset 17) in a throw-away venv with tensorflow-cpu,
#   removed afterwards; pose_detection's sparse weights made dense first (densify-tflite.py);
#   pose_landmark_full's segmentation-mask output, which skelfuse does not read, removed with
#   the nodes only it needs (drop-onnx-outputs.py: about a third of the model's time; the other
#   outputs unchanged). tf2onnx's output is not byte-reproducible; the tests check numbers.
# - Destination: $SKELFUSE_HAND_MODELS (default ~/.cache/skelfuse/hand-models): the seven .onnx
#   files, the .tflite originals, and SOURCE.txt saying where they came from.
# - Test photos: photos/bus.jpg and photos/zidane.jpg from the PyPI wheel ultralytics==8.4.190
#   (ultralytics/assets/; licence not stated, so they stay in the cache), checked by sha256,
#   and decoded once to photos/bus.png, photos/zidane.png by Pillow 13.0.0 (libjpeg-turbo), so
#   that the MediaPipe parity test and its golden script read identical pixels (JPEG decoders
#   differ by a few levels, which moves landmarks by up to about 2 px).
set -euo pipefail
DEST="${SKELFUSE_HAND_MODELS:-$HOME/.cache/skelfuse/hand-models}"
PY="${PYTHON:-python3}"
declare -A SHA256=(
  [palm_detection_full]=1b14e9422c6ad006cde6581a46c8b90dd573c07ab7f3934b5589e7cea3f89a54
  [palm_detection_lite]=e9a4aaddf90dda56a87235303cf00e4c2d3fb28725f68fd88772997dac905c18
  [hand_landmark_full]=11c272b891e1a99ab034208e23937a8008388cf11ed2a9d776ed3d01d0ba00e3
  [hand_landmark_lite]=048edd3645c9bf7397d19a9f6e3a42957d6e414c9bea6598030a2e9b624156e6
  [pose_detection]=9ba9dd3d42efaaba86b4ff0122b06f29c4122e756b329d89dca1e297fd8f866c
  [pose_landmark_full]=e9a5c5cb17f736fafd4c2ec1da3b3d331d6edbe8a0d32395855aeb2cdfd64b9f
  [hand_recrop]=67d996ce96f9d36fe17d2693022c6da93168026ab2f028f9e2365398d8ac7d5d
)
MODELS="palm_detection_full palm_detection_lite hand_landmark_full hand_landmark_lite pose_detection pose_landmark_full hand_recrop"
# Each model's folder in the wheel's mediapipe/modules/.
declare -A MODULE=(
  [palm_detection_full]=palm_detection [palm_detection_lite]=palm_detection
  [hand_landmark_full]=hand_landmark [hand_landmark_lite]=hand_landmark
  [pose_detection]=pose_detection [pose_landmark_full]=pose_landmark [hand_recrop]=holistic_landmark
)
declare -A PHOTO_SHA256=(
  [bus]=c02019c4979c191eb739ddd944445ef408dad5679acab6fd520ef9d434bfbc63
  [zidane]=16d73869e3267a7d4ed00de8e860833bd1657c1b252e94c0c348277adc7b6edb
)

extract() { # wheel member out
  "$PY" -c 'import sys, zipfile; z = zipfile.ZipFile(sys.argv[1]); open(sys.argv[3], "wb").write(z.read(sys.argv[2]))' "$1" "$2" "$3"
}

photos() {
  [ -s "$DEST/photos/bus.png" ] && [ -s "$DEST/photos/zidane.png" ] && return 0
  local tmp
  tmp=$(mktemp -d "${TMPDIR:-/tmp}/skelfuse-photos.XXXXXX")
  "$PY" -m pip download -q --no-cache-dir --no-deps ultralytics==8.4.190 -d "$tmp"
  mkdir -p "$DEST/photos"
  for f in bus zidane; do
    extract "$tmp"/ultralytics-8.4.190-*.whl "ultralytics/assets/$f.jpg" "$tmp/$f.jpg"
    got=$(sha256sum "$tmp/$f.jpg" | cut -d' ' -f1)
    [ "$got" = "${PHOTO_SHA256[$f]}" ] || { echo "hand-models: $f.jpg has sha256 $got, expected ${PHOTO_SHA256[$f]}" >&2; exit 1; }
    mv "$tmp/$f.jpg" "$DEST/photos/$f.jpg"
  done
  "$PY" -m venv "$tmp/venv"
  "$tmp/venv/bin/pip" install -q --no-cache-dir pillow==13.0.0
  for f in bus zidane; do
    "$tmp/venv/bin/python" -c 'import sys; from PIL import Image; Image.open(sys.argv[1]).convert("RGB").save(sys.argv[2])' "$DEST/photos/$f.jpg" "$DEST/photos/$f.png.tmp.png"
    mv "$DEST/photos/$f.png.tmp.png" "$DEST/photos/$f.png"
  done
  rm -rf "$tmp"
}

# The line SOURCE.txt ends with since the segmentation output is removed: models converted
# before then are converted again.
MARK="pose_landmark_full.onnx without its segmentation output (1x256x256x1)."
done_already=1
for m in $MODELS; do
  [ -s "$DEST/$m.onnx" ] || done_already=0
done
grep -qxF "$MARK" "$DEST/SOURCE.txt" 2>/dev/null || done_already=0
mkdir -p "$DEST"
photos
if [ "$done_already" = 1 ]; then
  echo "MediaPipe hand and pose models ready in $DEST"
  exit 0
fi

WORK=$(mktemp -d "${TMPDIR:-/tmp}/skelfuse-hand-models.XXXXXX")
trap 'rm -rf "$WORK"' EXIT

echo "fetching mediapipe==0.10.21 from PyPI" >&2
"$PY" -m pip download -q --no-cache-dir --no-deps --only-binary=:all: --python-version 3.11 \
  --platform manylinux_2_28_x86_64 mediapipe==0.10.21 -d "$WORK"
WHEEL=$(ls "$WORK"/mediapipe-0.10.21-*.whl)
for m in $MODELS; do
  dir=${MODULE[$m]}
  extract "$WHEEL" "mediapipe/modules/$dir/$m.tflite" "$WORK/$m.tflite"
  got=$(sha256sum "$WORK/$m.tflite" | cut -d' ' -f1)
  if [ "$got" != "${SHA256[$m]}" ]; then
    echo "hand-models: $m.tflite from the wheel has sha256 $got, expected ${SHA256[$m]}" >&2
    exit 1
  fi
done

echo "converting to ONNX with tf2onnx 1.17.0 (throw-away venv with tensorflow-cpu)" >&2
"$PY" -m venv "$WORK/venv"
"$WORK/venv/bin/pip" install -q --no-cache-dir tensorflow-cpu tf2onnx==1.17.0
# pose_detection.tflite stores its weights sparse (DENSIFY operators), which tf2onnx cannot
# read: scripts/densify-tflite.py stores them dense first (TFLite's outputs checked unchanged).
"$WORK/venv/bin/python" "$(dirname "$0")/densify-tflite.py" "$WORK/pose_detection.tflite" "$WORK/pose_detection.dense.tflite" >"$WORK/densify.log" 2>&1 \
  || { tail -20 "$WORK/densify.log" >&2; echo "hand-models: densifying pose_detection failed" >&2; exit 1; }
for m in $MODELS; do
  src="$WORK/$m.tflite"
  [ "$m" != pose_detection ] || src="$WORK/pose_detection.dense.tflite"
  "$WORK/venv/bin/python" -m tf2onnx.convert --tflite "$src" --output "$WORK/$m.onnx" --opset 17 >"$WORK/$m.log" 2>&1 \
    || { tail -20 "$WORK/$m.log" >&2; echo "hand-models: converting $m failed" >&2; exit 1; }
done
mv "$WORK/pose_landmark_full.onnx" "$WORK/pose_landmark_full.with-segmentation.onnx"
"$WORK/venv/bin/python" "$(dirname "$0")/drop-onnx-outputs.py" "$WORK/pose_landmark_full.with-segmentation.onnx" \
  "$WORK/pose_landmark_full.onnx" 1x256x256x1 >"$WORK/drop.log" 2>&1 \
  || { tail -20 "$WORK/drop.log" >&2; echo "hand-models: removing pose_landmark_full's segmentation output failed" >&2; exit 1; }
# Each file copied beside its place, then renamed into it; a failed copy ends the script
# (one command per line: `set -e` does not stop inside an && list).
for m in $MODELS; do
  for f in "$m.tflite" "$m.onnx"; do
    cp "$WORK/$f" "$DEST/$f.tmp"
    mv "$DEST/$f.tmp" "$DEST/$f"
  done
done
cat > "$DEST/SOURCE.txt" <<EOF
MediaPipe hand and pose models (Apache-2.0) from the PyPI wheel mediapipe==0.10.21
($(basename "$WHEEL")), mediapipe/modules/{palm_detection,hand_landmark,pose_detection,pose_landmark,holistic_landmark}/*.tflite,
converted with tf2onnx 1.17.0 --opset 17 on $(date -u +%Y-%m-%d) by skelfuse's scripts/hand-models.sh,
$MARK
EOF
echo "MediaPipe hand and pose models ready in $DEST"
