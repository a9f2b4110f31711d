#!/usr/bin/env bash
# The quick tier, for between steps (a few minutes on 2 cores once built): the library's and
# the binary's unit tests and the test files that need no long GPU work: the floors' imports
# (architecture), formats, malformed inputs, outputs and hostile use, the command line,
# conventions, uploads and sampling, the embedding API and its targets, the resource report and the reference
# check. CI runs the whole suite
# (.ci/test.sh); docs/TESTING.md lists every file's time.
set -euo pipefail
cd "$(dirname "$0")/.."
export VK_LOADER_DEBUG="${VK_LOADER_DEBUG:-error}"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
tests=(architecture formats malformed outputs robustness cli conventions harness sampling upload
  embedding host_view report reference_check targets)
args=()
for t in "${tests[@]}"; do args+=(--test "$t"); done
cargo test --locked --lib --bins "${args[@]}" "$@"
