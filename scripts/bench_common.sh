# Sourced by the bench scripts. this_tree_smokegs SRC_DIR prints the smokegs binary of this
# tree: $SMOKEGS when set, else a Release build of the sources in SRC_DIR/build-bench/head
# (JOBS build jobs, default nproc).
this_tree_smokegs() {
  local src_dir="$1"
  if [[ -n "${SMOKEGS:-}" ]]; then
    echo "${SMOKEGS}"
    return
  fi
  local build="${src_dir}/build-bench/head"
  cmake -S "${src_dir}" -B "${build}" -DCMAKE_BUILD_TYPE=Release >/dev/null
  cmake --build "${build}" --target smokegs -j "${JOBS:-$(nproc)}" >/dev/null
  echo "${build}/smokegs"
}
