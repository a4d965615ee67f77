# Thin clients that only talk to the services (hislam_client arrives with the services issue).
