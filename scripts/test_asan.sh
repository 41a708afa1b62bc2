#!/usr/bin/env bash
# The bad-input matrix under ASan + UBSan. Builds `smokegs` with -DSMOKEGS_SANITIZE=ON
# (-O1 -g) into build-asan/ (that target only), then runs the matrix tests of the normal
# build against it through SMOKEGS_TEST_BINARY:
#   tests/io/bad_input_matrix_test.cc     (in smokegs_io_tests_asan, itself sanitized)
#   tests/splat/train_bad_input_test.cc   (NaN loss; in smokegs_splat_tests)
# A sanitizer report in smokegs fails its case: smokegs runs through a wrapper that gives
# ASan/LSan and UBSan exit codes other than the expected 0 / 1, and the tests also look for
# "Sanitizer" in the output. Not part of scripts/test.sh: the sanitized build of every
# module takes longer than the whole default suite on 2 cores.
# Usage: scripts/test_asan.sh [extra gtest args]   (ASAN_BUILD_DIR, BUILD_DIR, JOBS override)
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
ASAN_BUILD="${ASAN_BUILD_DIR:-$ROOT/build-asan}"
BUILD="${BUILD_DIR:-$ROOT/build}"
JOBS="${JOBS:-$(nproc)}"

cmake -S "$ROOT" -B "$ASAN_BUILD" -DSMOKEGS_SANITIZE=ON -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g" -DSMOKEGS_BUILD_TESTS=OFF \
  -DSMOKEGS_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build "$ASAN_BUILD" --target smokegs -j "$JOBS"
cmake -S "$ROOT" -B "$BUILD" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$BUILD" --target smokegs smokegs_io_tests_asan smokegs_splat_tests -j "$JOBS"

wrapper="$ASAN_BUILD/smokegs-sanitized"
cat >"$wrapper" <<WRAP
#!/usr/bin/env bash
# smokegs under ASan + LSan + UBSan with exit codes no test expects (scripts/test_asan.sh).
export ASAN_OPTIONS="detect_leaks=1:exitcode=86:strict_string_checks=1:detect_stack_use_after_return=1\${ASAN_EXTRA:+:\$ASAN_EXTRA}"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:exitcode=87"
exec "$ASAN_BUILD/smokegs" "\$@"
WRAP
chmod +x "$wrapper"
export SMOKEGS_TEST_BINARY="$wrapper"

status=0
echo "== bad-input matrix (tests/io) against $ASAN_BUILD/smokegs"
ASAN_OPTIONS=detect_leaks=0 "$BUILD/tests/smokegs_io_tests_asan" --gtest_filter='Cases/BadInputMatrix.*' "$@" || status=1
echo "== train bad-input rows (tests/splat) against $ASAN_BUILD/smokegs"
"$BUILD/tests/smokegs_splat_tests" --gtest_filter='TrainBadInput.*' "$@" || status=1
[ $status = 0 ] && echo "test_asan: the bad-input matrix passes under ASan + UBSan" || echo "test_asan: FAILED"
exit $status
