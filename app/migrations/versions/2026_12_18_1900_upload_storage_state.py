"""upload storage state: what the file storage needs to resume an upload (on S3 its multipart
upload, part size, recorded ETags and staged tail), recorded with the offset; null on a folder

Revision ID: 7c2e9f4a1b30
Revises: 5be0c1a7d2f4
Create Date: 2026-12-18 19:00:00.000000
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = '7c2e9f4a1b30'
down_revision: str | None = '5be0c1a7d2f4'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table('uploads', schema=None) as batch_op:
        batch_op.add_column(sa.Column('storage', sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table('uploads', schema=None) as batch_op:
        batch_op.drop_column('storage')
