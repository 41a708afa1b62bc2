#!/usr/bin/env bash
# Formats every C++ file git knows or would add (tracked, and untracked but not ignored: a
# new file is formatted before its first commit) with .clang-format (Google style, 120
# columns), or with --check lists the files that differ and exits 1. The tree is formatted
# with Debian 12's clang-format 14; other versions break lines differently, so --check
# skips them (with a note) rather than failing on a version difference.
# Usage: scripts/format.sh [--check]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
if ! command -v clang-format >/dev/null; then
  echo "format.sh: clang-format not installed (scripts/install_deps.sh installs it); not checked"
  exit 0
fi
version="$(clang-format --version | grep -o 'version [0-9]*' | grep -o '[0-9]*$')"
mapfile -t files < <(git ls-files --cached --others --exclude-standard '*.cc' '*.h' | sort -u)
if [ "${1:-}" = "--check" ]; then
  if [ "$version" != "14" ]; then
    echo "format.sh: clang-format $version, the tree is formatted with 14; not checked"
    exit 0
  fi
  bad=()
  for f in "${files[@]}"; do
    clang-format --style=file "$f" | cmp -s - "$f" || bad+=("$f")
  done
  if [ ${#bad[@]} -gt 0 ]; then
    echo "format.sh: ${#bad[@]} file(s) not formatted (run scripts/format.sh): ${bad[*]}"
    exit 1
  fi
  echo "format.sh: ${#files[@]} files formatted"
  exit 0
fi
# Only the files that change are rewritten: untouched files keep their mtime (no rebuild).
for f in "${files[@]}"; do
  clang-format --style=file "$f" | cmp -s - "$f" || clang-format --style=file -i "$f"
done
