#!/bin/sh
# A test certificate authority and the certificates of a secured catchds deployment, for
# zenoh's mutual TLS (`tls/HOST:PORT` endpoints with the `--tls-ca/--tls-cert/--tls-key`
# flags): the router's, with the names clients reach it by, and one per service.
#
#   deploy/secured/tls/make_certs.sh OUT_DIR [ROUTER_NAMES] [SERVICE...]
#
# ROUTER_NAMES are subjectAltNames, default "DNS:localhost,IP:127.0.0.1"; give the router
# host's name and address for a LAN ("DNS:icub-router,IP:10.0.0.2"). SERVICE defaults to
# physics controller gym agent yarp observer. Writes OUT_DIR/ca.pem (give it to every
# process as --tls-ca), ca.key (keep it off the robot's network), and NAME.pem, NAME.key
# for the router and each service. Keys are ECDSA P-256; certificates last 825 days.
# A real deployment signs with its own CA; this one is for tests and first setups.
set -eu
out=${1:?usage: make_certs.sh OUT_DIR [ROUTER_NAMES] [SERVICE...]}
router_names=${2:-DNS:localhost,IP:127.0.0.1}
[ $# -ge 2 ] && shift 2 || shift $#
services=${*:-physics controller gym agent yarp observer}
mkdir -p "$out"
cd "$out"
days=825
key() { openssl ecparam -name prime256v1 -genkey -noout -out "$1.key" 2>/dev/null; chmod 600 "$1.key"; }

key ca
openssl req -x509 -new -key ca.key -sha256 -days $days -subj "/CN=catchds test CA" \
  -addext "basicConstraints=critical,CA:TRUE" \
  -addext "keyUsage=critical,keyCertSign,cRLSign" -out ca.pem

# leaf NAME SAN EKU
leaf() {
  key "$1"
  openssl req -new -key "$1.key" -subj "/CN=$1" -out "$1.csr"
  printf 'basicConstraints=critical,CA:FALSE\nkeyUsage=critical,digitalSignature\nextendedKeyUsage=%s\nsubjectAltName=%s\n' \
    "$3" "$2" > "$1.ext"
  openssl x509 -req -in "$1.csr" -CA ca.pem -CAkey ca.key -CAcreateserial -sha256 \
    -days $days -extfile "$1.ext" -out "$1.pem" 2>/dev/null
  rm -f "$1.csr" "$1.ext"
}

# The router serves TLS and, linking to another router, is a client too.
leaf router "$router_names" serverAuth,clientAuth
for s in $services; do
  # A service listens only as a peer; as the router's client it needs clientAuth.
  leaf "$s" "DNS:$s" clientAuth,serverAuth
done
rm -f ca.srl
echo "wrote $out: ca.pem, router.pem and $(echo $services | tr ' ' ',') (.pem, .key)"
