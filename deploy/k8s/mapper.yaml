# The neural-mapper service: one GPU; only the tracker talks to it (ClusterIP).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: hislam-mapper
  labels: {app: hislam, component: mapper}
spec:
  replicas: 1  # a tracker's sessions map on the mapper it was started with (see README.md here)
  selector:
    matchLabels: {app: hislam, component: mapper}
  template:
    metadata:
      labels: {app: hislam, component: mapper}
    spec:
      terminationGracePeriodSeconds: 30  # the service drains calls in flight for 10 s on SIGTERM
      containers:
        - name: mapper
          image: hislam:cuda
          args: ["hislam_mapper", "--listen", "0.0.0.0:50052", "--device", "cuda:0",
                 "--config", "/etc/hislam/tracker_default.yaml", "--config", "/etc/hislam/mapper_default.yaml"]
          env:
            - name: HISLAM_TOKEN
              valueFrom: {secretKeyRef: {name: hislam-token, key: token}}
          ports:
            - {name: grpc, containerPort: 50052}
          resources:
            limits: {nvidia.com/gpu: 1, memory: 16Gi}
            requests: {cpu: "2", memory: 4Gi}
          readinessProbe:
            grpc: {port: 50052}
            periodSeconds: 5
          livenessProbe:
            grpc: {port: 50052}
            initialDelaySeconds: 30
            periodSeconds: 10
            failureThreshold: 3
---
apiVersion: v1
kind: Service
metadata:
  name: hislam-mapper
  labels: {app: hislam, component: mapper}
spec:
  type: ClusterIP
  selector: {app: hislam, component: mapper}
  ports:
    - {name: grpc, port: 50052, targetPort: grpc}
