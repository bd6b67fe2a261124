"""Business rules. Services take a session and a scope, raise ``AppError``s, never commit and never
import FastAPI, so that HTTP endpoints, Celery tasks and the CLI share them."""
