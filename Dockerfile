# The engine (and, once it lands, the service) on a plain Python 3.11 image.
FROM python:3.11-slim
WORKDIR /srv/balance
COPY pyproject.toml README.md ./
COPY engine engine
COPY app app
COPY models models
RUN pip install --no-cache-dir torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu \
    && pip install --no-cache-dir .
ENTRYPOINT ["balance"]
CMD ["model", "report"]
