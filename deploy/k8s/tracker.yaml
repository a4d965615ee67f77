# The tracker service: the public SLAM API (sessions, tracking, loop closure), one GPU.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: hislam-tracker
  labels: {app: hislam, component: tracker}
spec:
  replicas: 1  # sessions live in one process: see README.md here before scaling
  selector:
    matchLabels: {app: hislam, component: tracker}
  template:
    metadata:
      labels: {app: hislam, component: tracker}
    spec:
      terminationGracePeriodSeconds: 30
      containers:
        - name: tracker
          image: hislam:cuda
          args: ["hislam_tracker", "--listen", "0.0.0.0:50051", "--device", "cuda:0",
                 "--mapper", "hislam-mapper:50052", "--backend", "hislam-backend:50053",
                 "--config", "/etc/hislam/tracker_default.yaml", "--config", "/etc/hislam/mapper_default.yaml"]
          env:
            - name: HISLAM_TOKEN
              valueFrom: {secretKeyRef: {name: hislam-token, key: token}}
          ports:
            - {name: grpc, containerPort: 50051}
          resources:
            limits: {nvidia.com/gpu: 1, memory: 16Gi}
            requests: {cpu: "4", memory: 4Gi}
          # NOT_SERVING until the mapper serves and while draining: the Service sends no new clients then.
          readinessProbe:
            grpc: {port: 50051}
            periodSeconds: 5
          livenessProbe:
            grpc: {port: 50051}
            initialDelaySeconds: 60
            periodSeconds: 10
            failureThreshold: 3
---
apiVersion: v1
kind: Service
metadata:
  name: hislam-tracker
  labels: {app: hislam, component: tracker}
spec:
  type: LoadBalancer
  selector: {app: hislam, component: tracker}
  # A session's state is in the tracker replica that created it: a client must keep talking to that one.
  sessionAffinity: ClientIP
  sessionAffinityConfig:
    clientIP: {timeoutSeconds: 3600}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc}
