#!/usr/bin/env bash
# Runs every cargo-fuzz target in fuzz/ for a bounded time, one after the other, on one core.
# Not called by CI. Corpus kept in fuzz/corpus/<target>/ (seeded from fuzz/seeds/), crashes in
# fuzz/artifacts/<target>/. Needs cargo-fuzz (cargo install cargo-fuzz) and a nightly
# toolchain (rustup toolchain install nightly); without nightly it tries RUSTC_BOOTSTRAP=1.
#
#   tools/fuzz.sh                 # every target, 90 s each
#   SECONDS_EACH=600 tools/fuzz.sh ddcmp_decoder host_link
#   NO_OPENCV=1 tools/fuzz.sh     # skip the targets that link OpenCV (camera_yaml, vision_frame)
set -euo pipefail
cd "$(dirname "$0")/../fuzz"

seconds="${SECONDS_EACH:-90}"
all=(ddcmp_decoder alter_decode host_link valii_terminal config_toml target_toml camera_yaml vision_frame)
opencv_targets=" camera_yaml vision_frame "
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=("${all[@]}")

toolchain=(+nightly)
if ! cargo +nightly --version >/dev/null 2>&1; then
    toolchain=()
    export RUSTC_BOOTSTRAP=1
fi
features=()
[ -n "${NO_OPENCV:-}" ] && features=(--no-default-features)

seed_of() {
    case "$1" in
        config_toml) echo seeds/config_toml.toml ;;
        target_toml) echo seeds/target_toml.toml ;;
        camera_yaml) echo seeds/camera_yaml.yaml ;;
        vision_frame) echo seeds/vision_frame.bin ;;
        *) echo seeds/wire_script.bin ;;
    esac
}

status=0
for t in "${targets[@]}"; do
    if [ -n "${NO_OPENCV:-}" ] && [[ "$opencv_targets" == *" $t "* ]]; then
        echo "== $t: skipped (NO_OPENCV)"
        continue
    fi
    mkdir -p "corpus/$t"
    if [ -z "$(ls -A "corpus/$t")" ]; then
        cp "$(seed_of "$t")" "corpus/$t/"
    fi
    echo "== $t: ${seconds} s"
    if ! cargo "${toolchain[@]}" fuzz run "${features[@]}" -O "$t" "corpus/$t" -- \
        -max_total_time="$seconds" -rss_limit_mb=2048 -max_len=8192 -timeout=10 \
        -print_final_stats=1 2>&1 | tee "/tmp/fuzz-$t.log" | grep -E "^(#[0-9]+ +DONE|==[0-9]+==|SUMMARY|stat::number_of_executed_units|stat::peak_rss_mb|Done|.*panicked)"; then
        :
    fi
    if grep -qE "panicked|ERROR: libFuzzer|SUMMARY: .*Sanitizer|deadly signal|timeout after" "/tmp/fuzz-$t.log"; then
        echo "!! $t found a failure: see /tmp/fuzz-$t.log and fuzz/artifacts/$t/"
        status=1
    fi
    # Keep the corpus small: minimise it in place to the inputs that add coverage.
    cargo "${toolchain[@]}" fuzz cmin "${features[@]}" -O "$t" "corpus/$t" >/dev/null 2>&1 || true
done
exit $status
