#!/usr/bin/env bash
# Install what the tests need, then run them. Exit code: pytest's, with "no tests
# collected" (5) reported as a failure so a broken collection never passes.
set -uo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh || exit 1
.venv/bin/python -m pytest -q "$@"
status=$?
if [ "$status" -eq 5 ]; then
  echo "pytest collected no tests" >&2
  exit 1
fi
exit "$status"
