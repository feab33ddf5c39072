# A Dask cluster for qsim sweeps on Kubernetes: a scheduler (Deployment + Service) and
# single-threaded workers (Deployment; scale it with kubectl scale). See docs/sweeps.md.
#   kubectl apply -f examples/cluster/qsim-dask.yaml
apiVersion: apps/v1
kind: Deployment
metadata:
  name: qsim-dask-scheduler
spec:
  replicas: 1
  selector:
    matchLabels: {app: qsim-dask, component: scheduler}
  template:
    metadata:
      labels: {app: qsim-dask, component: scheduler}
    spec:
      containers:
        - name: scheduler
          image: registry.example.com/qsim-dask:0.1
          command: ["dask", "scheduler", "--port", "8786", "--dashboard-address", ":8787"]
          ports:
            - {containerPort: 8786, name: comm}
            - {containerPort: 8787, name: dashboard}
          resources:
            requests: {cpu: "1", memory: 2Gi}
---
apiVersion: v1
kind: Service
metadata:
  name: qsim-dask-scheduler
spec:
  selector: {app: qsim-dask, component: scheduler}
  ports:
    - {name: comm, port: 8786, targetPort: 8786}
    - {name: dashboard, port: 8787, targetPort: 8787}
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: qsim-dask-worker
spec:
  replicas: 8
  selector:
    matchLabels: {app: qsim-dask, component: worker}
  template:
    metadata:
      labels: {app: qsim-dask, component: worker}
    spec:
      containers:
        - name: worker
          image: registry.example.com/qsim-dask:0.1
          # one thread per worker, one worker per requested core; the nanny restarts a worker that dies
          command: ["dask", "worker", "tcp://qsim-dask-scheduler:8786", "--nthreads", "1", "--memory-limit", "1GiB",
                    "--name", "$(POD_NAME)"]
          env:
            - name: POD_NAME
              valueFrom: {fieldRef: {fieldPath: metadata.name}}
          envFrom:
            - secretRef: {name: qsim-s3}  # AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY (s3fs reads them)
          resources:
            requests: {cpu: "1", memory: 1Gi}
            limits: {cpu: "1", memory: 1536Mi}
