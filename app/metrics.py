"""Prometheus metrics (request and job counters and durations, queue depth)."""

from __future__ import annotations

from prometheus_client import Counter, Gauge, Histogram

REQUESTS = Counter(
    "clothlayer_http_requests_total", "HTTP requests", ["method", "route", "status"]
)
REQUEST_DURATION = Histogram(
    "clothlayer_http_request_duration_seconds", "HTTP request duration", ["method", "route"],
    buckets=(0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30),
)
JOBS_CREATED = Counter("clothlayer_jobs_created_total", "Jobs created", ["kind"])
JOBS_STARTED = Counter("clothlayer_jobs_started_total", "Job attempts started", ["kind"])
JOBS_FINISHED = Counter(
    "clothlayer_jobs_finished_total", "Job attempts finished", ["kind", "state"]
)
JOB_DURATION = Histogram(
    "clothlayer_job_duration_seconds", "Job attempt duration", ["kind"],
    buckets=(0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60, 300, 1800),
)
JOBS_BY_STATE = Gauge("clothlayer_jobs", "Jobs in the database by kind and state",
                      ["kind", "state"])
QUEUE_DEPTH = Gauge("clothlayer_queue_depth", "Jobs waiting for a worker", ["queue"])
UPLOAD_BYTES = Counter("clothlayer_upload_bytes_total", "Bytes received by tus PATCH")
