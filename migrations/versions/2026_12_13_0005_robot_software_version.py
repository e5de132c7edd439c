"""Reports (issue 8): the software version a robot's controller reports in its hello
(``Hello.software_version``), for the FHIR Device (the console's own release is not the
device's version).

Revision ID: 0005_robot_software_version
Revises: 0004_link_summary
Create Date: 2026-12-13 08:50:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0005_robot_software_version"
down_revision: str | Sequence[str] | None = "0004_link_summary"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("robots") as batch:
        batch.add_column(
            sa.Column("reported_software_version", sa.String(length=64), nullable=True)
        )


def downgrade() -> None:
    with op.batch_alter_table("robots") as batch:
        batch.drop_column("reported_software_version")
