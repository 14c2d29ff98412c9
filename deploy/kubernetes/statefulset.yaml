# Three skyhold replicas sharing their sessions through the Redis of
# redis.yaml: any replica serves any session (it claims the session's lease
# from Redis), so a replica has no volume. A StatefulSet for its stable
# names: skyhold-N is in every x-skyhold-replica header and in the leases.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: skyhold
  labels:
    app.kubernetes.io/name: skyhold
spec:
  serviceName: skyhold-replicas
  replicas: 3
  # Replicas need no order: start and stop them all at once.
  podManagementPolicy: Parallel
  selector:
    matchLabels:
      app.kubernetes.io/name: skyhold
  template:
    metadata:
      labels:
        app.kubernetes.io/name: skyhold
    spec:
      # Above the 5 s drain delay plus the image's 5 s grace period, so
      # that the kubelet never SIGKILLs a replica that is draining.
      terminationGracePeriodSeconds: 20
      securityContext:
        runAsNonRoot: true
        runAsUser: 65534
        runAsGroup: 65534
        fsGroup: 65534
      containers:
        - name: skyhold
          # What `make image` builds; push it to a registry the cluster pulls from.
          image: localhost/skyhold:latest
          imagePullPolicy: IfNotPresent
          env:
            # The pod's name (skyhold-0, ...), in every x-skyhold-replica header.
            - name: SKYHOLD_REPLICA_NAME
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
            # On SIGTERM, NOT_SERVING for 5 s before connections are refused:
            # time for the readiness probe to take the pod out of the Service.
            - name: SKYHOLD_DRAIN_DELAY
              value: 5s
            # The sessions, in place of the image's state directory.
            - name: SKYHOLD_STATE_URL
              value: redis://skyhold-redis:6379/0
          ports:
            - name: grpc
              containerPort: 50051
            - name: metrics
              containerPort: 9090
          # The gRPC health service: ControlService's status for readiness
          # (NOT_SERVING while draining), the server's for liveness.
          readinessProbe:
            grpc:
              port: 50051
              service: skyhold.v1.ControlService
            periodSeconds: 2
            failureThreshold: 1
          livenessProbe:
            grpc:
              port: 50051
            initialDelaySeconds: 10
            periodSeconds: 10
            failureThreshold: 3
          # Liveness waits until the replica has answered once.
          startupProbe:
            grpc:
              port: 50051
            periodSeconds: 2
            failureThreshold: 60
          resources:
            requests:
              cpu: 500m
              memory: 256Mi
          securityContext:
            readOnlyRootFilesystem: true
            allowPrivilegeEscalation: false
            capabilities:
              drop: ["ALL"]
