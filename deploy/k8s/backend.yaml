# The loop-closure backend service (loop detection, Sim(3) PGBA): one GPU; only the tracker talks to it.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: hislam-backend
  labels: {app: hislam, component: backend}
spec:
  replicas: 1  # a tracker's sessions close loops on the backend it was started with
  selector:
    matchLabels: {app: hislam, component: backend}
  template:
    metadata:
      labels: {app: hislam, component: backend}
    spec:
      terminationGracePeriodSeconds: 30  # the service drains calls in flight for 10 s on SIGTERM
      containers:
        - name: backend
          image: hislam:cuda
          args: ["hislam_backend", "--listen", "0.0.0.0:50053", "--device", "cuda:0",
                 "--config", "/etc/hislam/tracker_default.yaml", "--config", "/etc/hislam/mapper_default.yaml"]
          env:
            - name: HISLAM_TOKEN
              valueFrom: {secretKeyRef: {name: hislam-token, key: token}}
          ports:
            - {name: grpc, containerPort: 50053}
          resources:
            limits: {nvidia.com/gpu: 1, memory: 16Gi}
            requests: {cpu: "2", memory: 4Gi}
          readinessProbe:
            grpc: {port: 50053}
            periodSeconds: 5
          livenessProbe:
            grpc: {port: 50053}
            initialDelaySeconds: 30
            periodSeconds: 10
            failureThreshold: 3
---
apiVersion: v1
kind: Service
metadata:
  name: hislam-backend
  labels: {app: hislam, component: backend}
spec:
  type: ClusterIP
  selector: {app: hislam, component: backend}
  ports:
    - {name: grpc, port: 50053, targetPort: grpc}
