#!/bin/sh
# A certificate authority and one certificate per host for a loop across machines
# ([gateway] ca, [hosts.<name>] certificate / private_key), with openssl:
#
#   scripts/certs.sh DIR target=10.77.0.1 desk=10.77.0.2
#
# writes DIR/ca.pem (give it to every host), DIR/ca.key (keep it off the bench), and
# DIR/<host>.pem, DIR/<host>.key (each host its own). A host's certificate names its address,
# which the hosts that connect to it check. Valid for 365 days (HIL_CERT_DAYS).
set -eu
dir=$1; shift
days=${HIL_CERT_DAYS:-365}
mkdir -p "$dir"
umask 077
curve="-newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes"
if [ ! -f "$dir/ca.pem" ]; then
  openssl req -x509 $curve -keyout "$dir/ca.key" -out "$dir/ca.pem" -days "$days" \
    -subj "/CN=hil loop CA" \
    -addext "basicConstraints=critical,CA:TRUE" \
    -addext "keyUsage=critical,keyCertSign,cRLSign" 2>/dev/null
fi
for pair in "$@"; do
  host=${pair%%=*}; ip=${pair#*=}
  openssl req $curve -keyout "$dir/$host.key" -out "$dir/$host.csr" -subj "/CN=$host" 2>/dev/null
  printf 'subjectAltName=IP:%s\nbasicConstraints=CA:FALSE\nkeyUsage=critical,digitalSignature\nextendedKeyUsage=serverAuth,clientAuth\n' "$ip" > "$dir/$host.ext"
  openssl x509 -req -in "$dir/$host.csr" -CA "$dir/ca.pem" -CAkey "$dir/ca.key" \
    -CAcreateserial -out "$dir/$host.pem" -days "$days" -extfile "$dir/$host.ext" 2>/dev/null
  rm -f "$dir/$host.csr" "$dir/$host.ext"
done
chmod 644 "$dir/ca.pem" "$dir"/*.pem
