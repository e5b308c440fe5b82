#!/usr/bin/env bash
# Test-only certificates for the local fake Spot (tests/sources/spot_server): a CA, and a server
# certificate for the authorities bosdyn-client asks for (*.spot.robot). Never used by a robot.
# Regenerate with: bash make_certs.sh   (needs openssl; the outputs are committed)
set -euo pipefail
cd "$(dirname "$0")"
openssl req -x509 -newkey rsa:2048 -nodes -keyout ca.key -out ca.pem -days 36500 \
  -subj "/CN=unitac test CA (fake Spot only)" 2>/dev/null
openssl req -newkey rsa:2048 -nodes -keyout server.key -out server.csr \
  -subj "/CN=api.spot.robot" 2>/dev/null
printf 'subjectAltName=DNS:*.spot.robot,DNS:spot.robot\nbasicConstraints=CA:FALSE\n' > ext.cnf
openssl x509 -req -in server.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out server.pem \
  -days 36500 -extfile ext.cnf 2>/dev/null
rm -f server.csr ext.cnf ca.srl ca.key
