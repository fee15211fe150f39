# Shared by the command-line tests (source it after setting `bin`): a scratch folder removed on
# exit, a failure counter, and expect_fail.
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
failures=0
fail() { echo "FAIL: $*"; failures=$((failures + 1)); }
# expect_fail NEEDLE CMD...: CMD must exit non-zero and print NEEDLE on stderr or stdout.
expect_fail() {
  local needle="$1"; shift
  local out
  if out="$("$@" 2>&1)"; then fail "expected a failure: $*"; return; fi
  grep -qF -- "$needle" <<<"$out" || fail "message of '$*' lacks '$needle': $out"
}
