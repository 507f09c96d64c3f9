#!/usr/bin/env bash
# Regenerate every sumo_nets/<name>.net.xml twice with `netconvert -c <name>.netccfg` and check that
# the results are identical to each other and to the committed file apart from the leading
# "<!-- generated on ... -->" comment header (date, version, the paths as given on the command line).
# Usage: bash sumo_nets/tools/regen_check.sh [NETCONVERT]   (default: netconvert of SUMO_HOME or PATH)
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
nc="${1:-${SUMO_HOME:+$SUMO_HOME/bin/}netconvert}"
tmp="$(mktemp -d)"; trap 'rm -rf "$tmp"' EXIT
body() { sed '1,/^-->$/d' "$1"; }   # drop everything up to the end of the header comment
rc=0
for n in highway highway-fast merge; do
  for i in 1 2; do
    "$nc" -c "$here/$n.netccfg" -o "$tmp/$n.$i.net.xml" >/dev/null
  done
  if cmp -s <(body "$tmp/$n.1.net.xml") <(body "$tmp/$n.2.net.xml"); then
    echo "$n: two runs identical apart from the header comment"
  else
    echo "$n: two runs DIFFER"; rc=1
  fi
  if cmp -s <(body "$tmp/$n.1.net.xml") <(body "$here/$n.net.xml"); then
    echo "$n: identical to sumo_nets/$n.net.xml apart from the header comment"
  else
    # expected with another netconvert version (e.g. 1.15 writes <net version="1.9" ...>)
    echo "$n: differs from sumo_nets/$n.net.xml:"; diff <(body "$tmp/$n.1.net.xml") <(body "$here/$n.net.xml") | head -20 || true
    rc=1
  fi
done
exit $rc
