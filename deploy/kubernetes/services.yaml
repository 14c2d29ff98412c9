# skyhold-replicas: headless, one DNS name per replica
# (skyhold-0.skyhold-replicas), for the StatefulSet and for reaching one
# replica directly. skyhold: the replica set as one address, which the
# Ingress routes through.
apiVersion: v1
kind: Service
metadata:
  name: skyhold-replicas
  labels:
    app.kubernetes.io/name: skyhold
spec:
  clusterIP: None
  # A draining replica keeps its DNS name (its own probes still reach it).
  publishNotReadyAddresses: true
  selector:
    app.kubernetes.io/name: skyhold
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
    - name: metrics
      port: 9090
      targetPort: metrics
---
apiVersion: v1
kind: Service
metadata:
  name: skyhold
  labels:
    app.kubernetes.io/name: skyhold
spec:
  selector:
    app.kubernetes.io/name: skyhold
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc
