# The sweep's client as a Kubernetes Job next to the cluster of qsim-dask.yaml: it makes the plan,
# writes the manifest and waits while the workers write the parts to S3 (--resume: a Job run again
# completes the dataset; a first run creates it). See docs/sweeps.md.
#   kubectl apply -f examples/cluster/qsim-sweep-job.yaml && kubectl logs -f job/qsim-sweep
apiVersion: batch/v1
kind: Job
metadata:
  name: qsim-sweep
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: client
          image: registry.example.com/qsim-dask:0.1
          command: ["qsim", "sweep", "compact_bev", "udds", "hwfet",
                    "--set", "chassis.mass_kg=1000:1999:1", "--set", "motor.peak_power_w=50000:149900:100",
                    "--scheduler", "tcp://qsim-dask-scheduler:8786", "-q", "--resume",
                    "-o", "s3://my-bucket/qsim/mass_power.parquet"]
          envFrom:
            - secretRef: {name: qsim-s3}
