"""site adaptations (the parent model fitted to a site's labelled faces); a site's default model

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-17 23:00:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # a plain ADD COLUMN (no batch rebuild): on SQLite a rebuild of `site` with foreign keys on
    # would null the site of every recording (ON DELETE SET NULL)
    op.add_column("site", sa.Column("model", sa.String(length=200), nullable=True))
    op.create_table(
        "adaptation",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("site_id", sa.Integer(), nullable=False),
        sa.Column("parent", sa.String(length=200), nullable=False),
        sa.Column("status", sa.String(length=12), nullable=False),
        sa.Column("progress", sa.Float(), nullable=False),
        sa.Column("attempt", sa.Integer(), nullable=False),
        sa.Column("worker", sa.String(length=100), nullable=True),
        sa.Column("heartbeat_at", sa.DateTime(), nullable=True),
        sa.Column("created_at", sa.DateTime(), nullable=False),
        sa.Column("started_at", sa.DateTime(), nullable=True),
        sa.Column("finished_at", sa.DateTime(), nullable=True),
        sa.Column("error", sa.Text(), nullable=True),
        sa.Column("log", sa.Text(), nullable=False),
        sa.Column("result", sa.JSON(), nullable=True),
        sa.Column("model", sa.String(length=200), nullable=True),
        sa.ForeignKeyConstraint(
            ["site_id"], ["site.id"], name=op.f("fk_adaptation_site_id_site"), ondelete="CASCADE"
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_adaptation")),
    )
    op.create_index(op.f("ix_adaptation_site_id"), "adaptation", ["site_id"], unique=False)
    op.create_index(op.f("ix_adaptation_status"), "adaptation", ["status"], unique=False)


def downgrade() -> None:
    op.drop_index(op.f("ix_adaptation_status"), table_name="adaptation")
    op.drop_index(op.f("ix_adaptation_site_id"), table_name="adaptation")
    op.drop_table("adaptation")
    # SQLite drops a column in place since 3.35 (no rebuild of `site`, whose recordings keep it)
    op.drop_column("site", "model")
