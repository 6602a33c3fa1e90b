#!/usr/bin/env bash
# Mutation testing of one module against the tests that target it (docs/testing.md).
#
#   scripts/mutation.sh spartn/geometry.py tests/test_geometry.py [more test paths...]
#
# Runs mutmut (3.x; `pip install mutmut`, not a project dependency) in a scratch copy of the working tree, so
# the repository gets no mutants/ folder or mutmut config. Prints mutmut's per-mutant results and the totals.
# Env: PYTHON (default: the interpreter on PATH), MUTMUT_CHILDREN (default 1), KEEP=1 keeps the scratch copy.
set -euo pipefail
[ $# -ge 2 ] || { echo "usage: $0 MODULE.py TEST_PATH [TEST_PATH...]" >&2; exit 2; }
module=$1; shift
root=$(git rev-parse --show-toplevel)
py=${PYTHON:-python}
bindir=$(dirname "$(command -v "$py")")
work=$(mktemp -d "${TMPDIR:-/tmp}/spartn-mutation.XXXXXX")
[ "${KEEP:-0}" = 1 ] || trap 'rm -rf "$work"' EXIT
# Tracked and untracked-but-not-ignored files: what the tests see in a checkout.
(cd "$root" && git ls-files -co --exclude-standard -z | xargs -0 cp --parents -t "$work")
{
  echo "[mutmut]"
  echo "source_paths=spartn/"
  echo "only_mutate=$module"
  echo "pytest_add_cli_args=-p no:cacheprovider -q -x"
  echo "pytest_add_cli_args_test_selection="
  for t in "$@"; do echo "    $t"; done
} > "$work/setup.cfg"
cd "$work"
start=$(date +%s)
"$bindir/mutmut" run --max-children "${MUTMUT_CHILDREN:-1}" > mutmut-run.log 2>&1 || { tail -30 mutmut-run.log; exit 1; }
end=$(date +%s)
"$bindir/mutmut" results --all true > results.txt
cat results.txt
echo "module: $module  tests: $*  wall: $((end - start)) s"
for s in killed survived "no tests" timeout suspicious skipped "segfault" "not checked"; do
  printf '%-12s %s\n' "$s" "$(grep -c ": $s\$" results.txt || true)"
done
