# The stack on Kubernetes, hardened: a Zenoh router (Deployment + Service), the simulated
# vehicle (Deployment) and the service flying the case study once (Job), every container
# non-root with a read-only root filesystem, no capabilities, no privilege escalation and the
# runtime's seccomp profile. /tmp is an emptyDir (the kernel cache's copy and the health
# file: docs/containers.md), /logs too (use a PersistentVolumeClaim to keep the logs).
#
#   kubectl apply -f docker/kubernetes/wpt.yaml      # the image as wpt:latest on the nodes
#   kubectl logs -f job/wpt-service
#
# Any uid works (OpenShift's random one too): the kernels compiled into the image are copied
# to /tmp when their directory is not writable. Validated offline by tests/test_docker.py
# (kubernetes-validate, the Kubernetes API's own schemas).
apiVersion: v1
kind: ConfigMap
metadata:
  name: wpt-zenoh
  labels: {app.kubernetes.io/part-of: wpt}
data:
  router.json5: |
    { mode: "router", listen: { endpoints: ["tcp/0.0.0.0:7447"] },
      scouting: { multicast: { enabled: false } } }
  client.json5: |
    { mode: "client", connect: { endpoints: ["tcp/wpt-router:7447"] },
      scouting: { multicast: { enabled: false } } }
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: wpt-router
  labels: {app.kubernetes.io/name: wpt-router, app.kubernetes.io/part-of: wpt}
spec:
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: wpt-router}
  template:
    metadata:
      labels: {app.kubernetes.io/name: wpt-router, app.kubernetes.io/part-of: wpt}
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 0
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: router
          image: wpt:latest
          imagePullPolicy: IfNotPresent
          args: ["wpt", "router", "--zenoh-config", "/config/router.json5"]
          ports:
            - {name: zenoh, containerPort: 7447, protocol: TCP}
          securityContext:
            readOnlyRootFilesystem: true
            allowPrivilegeEscalation: false
            capabilities: {drop: ["ALL"]}
          livenessProbe:
            exec:
              command: ["sh", "-c", "test $(( $(date +%s) - $(stat -c %Y \"$WPT_ALIVE_FILE\") )) -le 3"]
            initialDelaySeconds: 30
            periodSeconds: 15
            failureThreshold: 2
          resources: {requests: {cpu: 50m, memory: 128Mi}, limits: {memory: 512Mi}}
          volumeMounts:
            - {name: tmp, mountPath: /tmp}
            - {name: zenoh, mountPath: /config, readOnly: true}
      volumes:
        - {name: tmp, emptyDir: {medium: Memory, sizeLimit: 64Mi}}
        - {name: zenoh, configMap: {name: wpt-zenoh}}
---
apiVersion: v1
kind: Service
metadata:
  name: wpt-router
  labels: {app.kubernetes.io/name: wpt-router, app.kubernetes.io/part-of: wpt}
spec:
  selector: {app.kubernetes.io/name: wpt-router}
  ports:
    - {name: zenoh, port: 7447, targetPort: zenoh, protocol: TCP}
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: wpt-sim
  labels: {app.kubernetes.io/name: wpt-sim, app.kubernetes.io/part-of: wpt}
spec:
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: wpt-sim}
  template:
    metadata:
      labels: {app.kubernetes.io/name: wpt-sim, app.kubernetes.io/part-of: wpt}
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 0
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: sim
          image: wpt:latest
          imagePullPolicy: IfNotPresent
          args: ["wpt-sim", "--zenoh", "--vehicle-id", "1", "--zenoh-config",
                 "/config/client.json5", "--lockstep", "--start", "63.43955144321458,10.4",
                 "--u0", "1.5", "--disturbance", "100,100,100,0,0,0"]
          securityContext:
            readOnlyRootFilesystem: true
            allowPrivilegeEscalation: false
            capabilities: {drop: ["ALL"]}
          livenessProbe:
            exec:
              command: ["sh", "-c", "test $(( $(date +%s) - $(stat -c %Y \"$WPT_ALIVE_FILE\") )) -le 3"]
            initialDelaySeconds: 30
            periodSeconds: 15
            failureThreshold: 2
          resources: {requests: {cpu: 250m, memory: 256Mi}, limits: {memory: 1Gi}}
          volumeMounts:
            - {name: tmp, mountPath: /tmp}
            - {name: zenoh, mountPath: /config, readOnly: true}
      volumes:
        - {name: tmp, emptyDir: {medium: Memory, sizeLimit: 64Mi}}
        - {name: zenoh, configMap: {name: wpt-zenoh}}
---
apiVersion: batch/v1
kind: Job
metadata:
  name: wpt-service
  labels: {app.kubernetes.io/name: wpt-service, app.kubernetes.io/part-of: wpt}
spec:
  backoffLimit: 0  # a flight that did not complete is a result, not something to retry
  template:
    metadata:
      labels: {app.kubernetes.io/name: wpt-service, app.kubernetes.io/part-of: wpt}
    spec:
      restartPolicy: Never
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 0
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: service
          image: wpt:latest
          imagePullPolicy: IfNotPresent
          args: ["wpt", "run", "--connect", "zenoh:1", "--zenoh-config", "/config/client.json5",
                 "--mission", "/missions/case_study.plan", "--log", "/logs/case_study.tlog",
                 "--json", "/logs/case_study.json"]
          securityContext:
            readOnlyRootFilesystem: true
            allowPrivilegeEscalation: false
            capabilities: {drop: ["ALL"]}
          resources: {requests: {cpu: 250m, memory: 256Mi}, limits: {memory: 1Gi}}
          volumeMounts:
            - {name: tmp, mountPath: /tmp}
            - {name: logs, mountPath: /logs}
            - {name: zenoh, mountPath: /config, readOnly: true}
      volumes:
        - {name: tmp, emptyDir: {medium: Memory, sizeLimit: 64Mi}}
        - {name: logs, emptyDir: {}}
        - {name: zenoh, configMap: {name: wpt-zenoh}}
