"""Scans: the hint of a lost robot (``hint: null``) is stored as ``"null"``, as the API shows
it (it was stored as ``"lost"``).

Revision ID: 0003
Revises: 0002
Create Date: 2027-01-08
"""

from __future__ import annotations

from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.execute("UPDATE scans SET hint = 'null' WHERE hint = 'lost'")


def downgrade() -> None:
    op.execute("UPDATE scans SET hint = 'lost' WHERE hint = 'null'")
