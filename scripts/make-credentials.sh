#!/usr/bin/env bash
# Makes the credentials of a CoNav site: one random password per user of deploy/router.json5
# (robot-chair1, robot-chair2, bridge, viewer; developer with --developer), written outside
# the repository (default ~/.config/conav/secrets, or the folder given) as
#   users.txt        the router's dictionary (user:password per line)
#   <user>.password  each client's password, for CONAV_ZENOH_PASSWORD_FILE
# Nothing is printed but the folder's name. Files are readable by their owner only.
set -euo pipefail
developer=0
dir="${HOME}/.config/conav/secrets"
for arg in "$@"; do
    case "$arg" in
        --developer) developer=1 ;;
        -*) echo "make-credentials.sh: unknown option $arg" >&2; exit 2 ;;
        *) dir="$arg" ;;
    esac
done
users=(robot-chair1 robot-chair2 bridge viewer)
[ "$developer" = 1 ] && users+=(developer)
umask 077
mkdir -p "$dir"
: > "$dir/users.txt"
for u in "${users[@]}"; do
    p="$(head -c 24 /dev/urandom | base64 | tr -dc 'A-Za-z0-9' | head -c 24)"
    printf '%s:%s\n' "$u" "$p" >> "$dir/users.txt"
    printf '%s\n' "$p" > "$dir/$u.password"
done
echo "$dir"
