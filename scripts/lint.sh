#!/usr/bin/env bash
# Lint and format checks: ruff (lint + format, configured in pyproject.toml) for the Python tree and
# clang-format (.clang-format) for the C++ tree. Exits non-zero on any finding.
#
#   bash scripts/lint.sh          check only (what CI runs through `bootstrap.sh test`)
#   bash scripts/lint.sh --fix    rewrite the files instead
#
# Environment: SGBOT_VENV (default .venv), whose bin/ has ruff and clang-format (bootstrap.sh installs them).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bin="${SGBOT_VENV:-.venv}/bin"
mapfile -t cxx < <(git ls-files -co --exclude-standard -- 'cpp/*.cpp' 'cpp/*.hpp' 'bindings/*.cpp' \
  'bindings/*.hpp' 'tests/cpp/*.cpp' 'tests/cpp/*.hpp' 'benchmarks/*.cpp' 'benchmarks/*.hpp')
if [ "${1:-}" = "--fix" ]; then
  "$bin/ruff" check --fix .
  "$bin/ruff" format .
  "$bin/clang-format" -i "${cxx[@]}"
  exit 0
fi
status=0
"$bin/ruff" check --no-fix . || status=1
"$bin/ruff" format --check . || status=1
"$bin/clang-format" --dry-run -Werror "${cxx[@]}" || status=1
[ "$status" -eq 0 ] && echo "lint: ruff and clang-format clean (${#cxx[@]} C++ files)"
exit "$status"
