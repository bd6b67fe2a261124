"""synthesis result quality: the core's quality report of every synthesized sequence
(penetration, stretch, jitter, speed, inputs out of range, verdict); null for older results

Revision ID: 5be0c1a7d2f4
Revises: d470038553a4
Create Date: 2026-12-18 11:10:00.000000
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = '5be0c1a7d2f4'
down_revision: str | None = 'd470038553a4'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table('synthesis_results', schema=None) as batch_op:
        batch_op.add_column(sa.Column('quality', sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table('synthesis_results', schema=None) as batch_op:
        batch_op.drop_column('quality')
