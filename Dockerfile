# The balance service (API, dashboard and job workers) on a plain Python 3.11 image, CPU torch.
FROM python:3.11-slim
WORKDIR /srv/balance
ENV PYTHONUNBUFFERED=1 OMP_NUM_THREADS=1 \
    BALANCE_DATA_DIR=/var/lib/balance BALANCE_TRAINED_DIR=/srv/balance/trained
# The reports' PDFs: DejaVu Sans (Latin, Greek, Cyrillic) and WenQuanYi Micro Hei (CJK).
RUN apt-get update -qq && apt-get install -y -qq --no-install-recommends fonts-dejavu-core fonts-wqy-microhei \
    && rm -rf /var/lib/apt/lists/*
RUN pip install --no-cache-dir torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu
COPY pyproject.toml README.md alembic.ini ./
COPY engine engine
COPY app app
COPY models models
COPY migrations migrations
# Only the shipped networks, their metadata and the healthy reference region: .dockerignore says which.
COPY trained trained
# Editable, so that the engine finds models/ and trained/ beside its sources. With PostgreSQL's driver and Ray,
# so that the one image serves alone or as every node of deploy/compose.ray.yaml.
RUN pip install --no-cache-dir -e '.[postgres,ray]'
# A short trial compiles the numba kernels into the image's cache, so no worker compiles them on its first job.
RUN balance simulate --ankle-deg 2 --seconds 0.1 --out warm-up && rm -rf warm-up
VOLUME /var/lib/balance
EXPOSE 8000
ENTRYPOINT ["balance"]
CMD ["serve", "--host", "0.0.0.0"]
