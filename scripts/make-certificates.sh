#!/usr/bin/env bash
# Makes the TLS certificates of a CoNav site's Zenoh router, for tests and trials (a site in
# service uses its own CA): a private certificate authority and the router's certificate,
# signed by it, written outside the repository (default ~/.config/conav/secrets, or the
# folder given) as
#   ca.pem                 the authority: clients verify the router with it
#                          (transport/link/tls/root_ca_certificate)
#   router.pem, router-key.pem
#                          the router's certificate and key (listen_certificate,
#                          listen_private_key)
# The router's certificate names localhost, zenohd (the compose file's router), 127.0.0.1
# and ::1, and each --name NAME given (a DNS name or an IP address). Nothing is printed but
# the folder's name on stdout. On every run, whatever was there before, the folder is made
# owner-only (0700) and the router's key 0600 (written elsewhere and moved in, never
# readable by others); the certificates are public (0644). stderr says so.
set -euo pipefail
dir="${HOME}/.config/conav/secrets"
names=(DNS:localhost DNS:zenohd IP:127.0.0.1 IP:::1)
while [ $# -gt 0 ]; do
    case "$1" in
        --name)
            [ $# -ge 2 ] || { echo "make-certificates.sh: --name needs a value" >&2; exit 2; }
            if [[ "$2" =~ ^[0-9.]+$ || "$2" == *:* ]]; then names+=("IP:$2"); else names+=("DNS:$2"); fi
            shift 2 ;;
        -*) echo "make-certificates.sh: unknown option $1" >&2; exit 2 ;;
        *) dir="$1"; shift ;;
    esac
done
command -v openssl >/dev/null 2>&1 || { echo "make-certificates.sh: openssl is needed" >&2; exit 1; }
umask 077
mkdir -p "$dir"
chmod 700 "$dir"
work="$(mktemp -d "$dir/.new.XXXXXX")"
trap 'rm -rf "$work"' EXIT
san="$(IFS=,; echo "${names[*]}")"
openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days 825 \
    -subj "/CN=CoNav site CA" -keyout "$work/ca-key.pem" -out "$work/ca.pem" \
    -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
    2>/dev/null
openssl req -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes \
    -subj "/CN=CoNav router" -keyout "$work/router-key.pem" -out "$work/router.csr" 2>/dev/null
printf 'subjectAltName=%s\nbasicConstraints=CA:FALSE\nkeyUsage=digitalSignature\nextendedKeyUsage=serverAuth\n' \
    "$san" > "$work/ext.cnf"
openssl x509 -req -in "$work/router.csr" -CA "$work/ca.pem" -CAkey "$work/ca-key.pem" \
    -CAcreateserial -CAserial "$work/ca.srl" -days 825 -extfile "$work/ext.cnf" -out "$work/router.pem" 2>/dev/null
chmod 600 "$work/router-key.pem"
chmod 644 "$work/ca.pem" "$work/router.pem"
mv -f "$work/router-key.pem" "$work/ca.pem" "$work/router.pem" "$dir/"
# Any other key left in the folder is made private too.
chmod 600 "$dir"/*-key.pem
echo "make-certificates.sh: $dir is owner-only (0700), router-key.pem 0600, the certificates 0644" >&2
echo "$dir"
