# The argument checks the measurement scripts share (sourced, not run): each names what is
# missing and exits with 2 before anything runs.

# Every named command is on PATH (or an executable path).
require_tools() {
    for tool in "$@"; do
        command -v "$tool" >/dev/null || { echo "$0: $tool not found" >&2; exit 2; }
    done
}

# Every BUILD is an executable.
require_builds() {
    for bin in "$@"; do
        [ -x "$bin" ] || { echo "$0: $bin is not an executable" >&2; exit 2; }
    done
}

# Every campaign file exists.
require_campaigns() {
    for campaign in "$@"; do
        [ -f "$campaign" ] || { echo "$0: no campaign file $campaign" >&2; exit 2; }
    done
}
