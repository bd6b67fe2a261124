"""The admin dashboard: server-rendered pages, a small vanilla-JS module per page, live updates
by server-sent events, and a three.js preview (vendored by scripts/setup_dashboard.sh)."""

from app.dashboard.router import install

__all__ = ["install"]
