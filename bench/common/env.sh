# Sourced by every script under bench/ (`. "$(dirname "$0")/../common/env.sh"`, after `set -euo
# pipefail`): sets root (the repository), bin (its release build, where the bench programs are
# bench/<name> and the server cmd/skybrick; SKYBRICK_BUILD=DIR names another build) and out_dir (bench/out/, each script's tables, not
# committed), whichever subfolder the script is in; and answers -h / --help with the script's
# header comment.
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
bin=${SKYBRICK_BUILD:-$root/build/release}
out_dir="$root/bench/out"
case ${1:-} in
  -h | --help)
    sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"
    exit 0
    ;;
esac
