#!/usr/bin/env bash
# Makes the credentials of a CoNav site: one random password per user of deploy/router.json5
# (robot-chair1, robot-chair2, bridge, viewer; developer with --developer), written outside
# the repository (default ~/.config/conav/secrets, or the folder given) as
#   users.txt        the router's dictionary (user:password per line)
#   <user>.password  each client's password, for CONAV_ZENOH_PASSWORD_FILE
# Only the folder's name is printed on stdout. On every run, whatever was there before, the
# folder is made owner-only (0700) and every file in it 0600 (each is written beside its
# final name and moved over it, so a secret is never readable by others, even for a moment);
# stderr says so.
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
chmod 700 "$dir"
work="$(mktemp -d "$dir/.new.XXXXXX")"
trap 'rm -rf "$work"' EXIT
: > "$work/users.txt"
for u in "${users[@]}"; do
    p="$(head -c 24 /dev/urandom | base64 | tr -dc 'A-Za-z0-9' | head -c 24)"
    printf '%s:%s\n' "$u" "$p" >> "$work/users.txt"
    printf '%s\n' "$p" > "$work/$u.password"
done
for f in "$work"/*; do
    chmod 600 "$f"
    mv -f "$f" "$dir/"
done
# A password left by an earlier run (a developer's, say) is made private too.
chmod 600 "$dir"/*.password "$dir/users.txt"
echo "make-credentials.sh: $dir is owner-only (0700), users.txt and each <user>.password 0600" >&2
echo "$dir"
