#!/usr/bin/env bash
# Install what the tests need, then run them (in $HM440_TEST_WORKERS processes, default 2).
# Exit code: pytest's, with "no tests collected" (5) reported as a failure so a broken
# collection never passes.
set -uo pipefail
cd "$(dirname "$0")/.."
# the tests also run hm440 bench's part timers and the validation examples: compiled
# beside the other groups (three processes on the cores), not in the tests
bash scripts/setup.sh --group stack --group fused --group tools || exit 1
# two worker processes (pytest-xdist): the multi-process ROS tests wait on DDS much of
# their time, and each takes a ROS domain of its own (tests/conftest.py)
workers="${HM440_TEST_WORKERS:-2}"
if [ "$workers" -gt 1 ]; then
  .venv/bin/python -m pytest -q -n "$workers" --dist load "$@"
else
  .venv/bin/python -m pytest -q "$@"
fi
status=$?
if [ "$status" -eq 5 ]; then
  echo "pytest collected no tests" >&2
  exit 1
fi
exit "$status"
