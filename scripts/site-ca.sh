#!/usr/bin/env bash
# Makes a site's certificate authority and certificates for a local test of the edge service's
# mutual TLS: scripts/site-ca.sh DIR [NAME ...]. DIR gets ca.pem (+ ca.key), and for the service
# and each NAME (e.g. station-3, simulator) NAME.pem and NAME.key, signed by the CA, valid for
# localhost and 127.0.0.1. Keys are EC P-256 in PKCS#8, as rustls (zenoh's TLS) reads them.
set -euo pipefail
dir=${1:?usage: scripts/site-ca.sh DIR [NAME ...]}
shift
mkdir -p "$dir"
cd "$dir"
key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1.key" 2>/dev/null; }
key ca
openssl req -x509 -new -key ca.key -sha256 -days 365 -subj "/CN=cimkit-site-ca" -out ca.pem \
  -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign"
for name in service "$@"; do
  key "$name"
  openssl req -new -key "$name.key" -subj "/CN=$name" -out "$name.csr"
  printf 'subjectAltName=DNS:localhost,IP:127.0.0.1\nbasicConstraints=CA:FALSE\nextendedKeyUsage=serverAuth,clientAuth\n' > "$name.ext"
  openssl x509 -req -in "$name.csr" -CA ca.pem -CAkey ca.key -CAcreateserial -days 365 -sha256 \
    -extfile "$name.ext" -out "$name.pem" 2>/dev/null
  rm "$name.csr" "$name.ext"
done
echo "site CA and certificates in $dir: ca.pem, service.pem${*:+, $*}"
