"""Celery application and thin tasks: they take job ids, open their own session and call
``app.services``. Heavy science imports (torch, anny) happen inside tasks, after the fork."""
