"""Robot link (issue 5): per-chunk plotting summaries of telemetry, the config version a robot
last reported, and one identifier for the packaged robot description.

- ``telemetry_chunks.summary``: per-bucket min/max (``backend.telemetry.summary``), written at
  ingest; NULL for chunks stored before this revision (queries decode those instead);
- ``robots.reported_config_version``: the ``Hello.robot_config_version`` of the robot's last
  link attempt (accepted or refused), next to the expected ``config_version``;
- the packaged robot file's ``config_version`` was ``2022.1`` while records said
  ``pneumarm-2022``: the canonical identifier is now ``pneumarm-2022`` everywhere, and a
  record that held ``2022.1`` is renamed.

Revision ID: 0004_link_summary
Revises: 0003_reports
Create Date: 2026-12-13 08:40:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004_link_summary"
down_revision: str | Sequence[str] | None = "0003_reports"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("telemetry_chunks") as batch:
        batch.add_column(sa.Column("summary", sa.LargeBinary(), nullable=True))
    with op.batch_alter_table("robots") as batch:
        batch.add_column(sa.Column("reported_config_version", sa.String(length=100), nullable=True))
    op.execute(
        sa.text(
            "UPDATE robots SET config_version = 'pneumarm-2022' WHERE config_version = '2022.1'"
        )
    )


def downgrade() -> None:
    with op.batch_alter_table("robots") as batch:
        batch.drop_column("reported_config_version")
    with op.batch_alter_table("telemetry_chunks") as batch:
        batch.drop_column("summary")
