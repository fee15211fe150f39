#!/usr/bin/env bash
# The C++ sources follow the repository's .clang-format: clang-format would change nothing.
#   tests/cli/check_format.sh [CLANG_FORMAT]     (fix with: clang-format -i $(the files listed))
set -euo pipefail
cd "$(dirname "$0")/../.."
tool="${1:-clang-format}"
mapfile -t files < <(find autograd layers data pnpnet train tests bench -name '*.cpp' -o -name '*.h' | sort)
if ! "$tool" --dry-run --Werror "${files[@]}" 2>/tmp/pnp_format_$$.txt; then
  grep -E "^[^ ].*: (error|warning):" /tmp/pnp_format_$$.txt | cut -d: -f1 | sort -u | sed 's/^/needs clang-format: /'
  rm -f /tmp/pnp_format_$$.txt
  echo "check_format: run clang-format -i on the files above (style: .clang-format)" >&2
  exit 1
fi
rm -f /tmp/pnp_format_$$.txt
echo "check_format: ${#files[@]} files follow .clang-format"
