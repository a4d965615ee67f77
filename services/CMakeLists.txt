# gRPC services (tracker, loop-closure backend, neural mapper) adapt common/ to the wire API in proto/.
# They arrive with the services issue; nothing is built here yet.
