# The Redis the skyhold replicas share (SKYHOLD_STATE_URL in
# statefulset.yaml): one instance with an append-only file on its volume,
# fsynced every second, so a Redis restart loses about a second of commits
# (clients that replay re-send them). One Redis is one point of failure:
# docs/deployment.md says what is and is not promised.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: skyhold-redis
  labels:
    app.kubernetes.io/name: skyhold-redis
spec:
  serviceName: skyhold-redis
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: skyhold-redis
  template:
    metadata:
      labels:
        app.kubernetes.io/name: skyhold-redis
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 999
        runAsGroup: 999
        fsGroup: 999
      containers:
        - name: redis
          image: docker.io/library/redis:7
          args: ["--appendonly", "yes", "--appendfsync", "everysec"]
          ports:
            - name: redis
              containerPort: 6379
          readinessProbe:
            tcpSocket:
              port: redis
            periodSeconds: 2
          livenessProbe:
            exec:
              command: ["redis-cli", "ping"]
            periodSeconds: 10
          resources:
            requests:
              cpu: 250m
              memory: 256Mi
          securityContext:
            readOnlyRootFilesystem: true
            allowPrivilegeEscalation: false
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /data
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 1Gi
---
apiVersion: v1
kind: Service
metadata:
  name: skyhold-redis
  labels:
    app.kubernetes.io/name: skyhold-redis
spec:
  selector:
    app.kubernetes.io/name: skyhold-redis
  ports:
    - name: redis
      port: 6379
      targetPort: redis
