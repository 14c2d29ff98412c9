# ingress-nginx in front of the replicas, routed as deploy/nginx/skyhold.conf
# routes: a consistent hash of the client's x-skyhold-route over the pods
# of the skyhold Service, gRPC to the backends. ingress-nginx speaks HTTP/2
# to clients over TLS only: give the host a certificate (secretName).
apiVersion: networking.k8s.io/v1
kind: Ingress
metadata:
  name: skyhold
  labels:
    app.kubernetes.io/name: skyhold
  annotations:
    nginx.ingress.kubernetes.io/backend-protocol: "GRPC"
    nginx.ingress.kubernetes.io/upstream-hash-by: "$http_x_skyhold_route"
    # Long-lived lockstep streams, and no size limit on a stream's body.
    nginx.ingress.kubernetes.io/proxy-read-timeout: "3600"
    nginx.ingress.kubernetes.io/proxy-send-timeout: "3600"
    nginx.ingress.kubernetes.io/proxy-body-size: "0"
    # A call that could not reach its pod goes to the next one, which
    # claims the session from Redis (never a non-idempotent resend).
    nginx.ingress.kubernetes.io/proxy-next-upstream: "error timeout"
spec:
  ingressClassName: nginx
  tls:
    - hosts: ["skyhold.example.com"]
      secretName: skyhold-tls
  rules:
    - host: skyhold.example.com
      http:
        paths:
          - path: /
            pathType: Prefix
            backend:
              service:
                name: skyhold
                port:
                  name: grpc
