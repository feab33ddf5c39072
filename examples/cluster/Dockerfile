# The image of qsim's Dask scheduler, workers and sweep client on Kubernetes (docs/sweeps.md).
#   docker build -t registry.example.com/qsim-dask:0.1 -f examples/cluster/Dockerfile .
FROM python:3.11-slim
COPY . /src
RUN pip install --no-cache-dir '/src[dask,s3,fast]' && rm -rf /src
ENV OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
