# The deployment's bearer token (clients send "authorization: Bearer <token>"). Create the real one with
#   kubectl create secret generic hislam-token --from-literal=token=$(head -c 24 /dev/urandom | od -An -tx1 | tr -d ' \n')
apiVersion: v1
kind: Secret
metadata:
  name: hislam-token
type: Opaque
stringData:
  token: replace-me
