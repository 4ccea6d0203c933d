"""The first schema: field, recording, pass (the study's statistics and the
pass's work figures) and cell.

Revision ID: 0001
Revises:
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0001"
down_revision: str | None = None
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "field",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("name", sa.String(200), nullable=False, unique=True),
    )
    op.create_table(
        "recording",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("path", sa.String(1024), nullable=False, unique=True),
        sa.Column("name", sa.String(255), nullable=False),
        sa.Column("session_id", sa.String(64), nullable=False),
        sa.Column("file_index", sa.Integer(), nullable=False),
        sa.Column("tractor", sa.String(100), nullable=False),
        sa.Column("implement", sa.String(100), nullable=False),
        sa.Column("operator", sa.String(100), nullable=False),
        sa.Column("field_id", sa.Integer(), sa.ForeignKey("field.id"), nullable=True),
        sa.Column("source", sa.String(100), nullable=False),
        sa.Column("config_identity", sa.String(100), nullable=False),
        sa.Column("start_ns", sa.BigInteger(), nullable=True),
        sa.Column("end_ns", sa.BigInteger(), nullable=True),
    )
    op.create_index("ix_recording_session", "recording", ["session_id", "file_index"])
    op.create_table(
        "pass",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("session_id", sa.String(64), nullable=False),
        sa.Column("recording_id", sa.Integer(), sa.ForeignKey("recording.id", ondelete="CASCADE"), nullable=False),
        sa.Column("end_recording_id", sa.Integer(), sa.ForeignKey("recording.id", ondelete="CASCADE"), nullable=False),
        sa.Column("field_id", sa.Integer(), sa.ForeignKey("field.id"), nullable=True),
        sa.Column("tractor", sa.String(100), nullable=False),
        sa.Column("number", sa.Integer(), nullable=False),
        sa.Column("t_start_ns", sa.BigInteger(), nullable=False),
        sa.Column("t_end_ns", sa.BigInteger(), nullable=False),
        sa.Column("duration_s", sa.Float(), nullable=True),
        sa.Column("distance_m", sa.Float(), nullable=True),
        sa.Column("area_ha", sa.Float(), nullable=True),
        sa.Column("speed_mean_m_s", sa.Float(), nullable=True),
        sa.Column("start_lat_deg", sa.Float(), nullable=True),
        sa.Column("start_lon_deg", sa.Float(), nullable=True),
        sa.Column("start_alt_m", sa.Float(), nullable=True),
        sa.Column("end_lat_deg", sa.Float(), nullable=True),
        sa.Column("end_lon_deg", sa.Float(), nullable=True),
        sa.Column("end_alt_m", sa.Float(), nullable=True),
        sa.Column("gnss_fixes", sa.Integer(), nullable=False),
        sa.Column("dzr_kn_mean", sa.Float(), nullable=True),
        sa.Column("dzr_kn_max", sa.Float(), nullable=True),
        sa.Column("dzr_kn_min", sa.Float(), nullable=True),
        sa.Column("dzr_kn_std", sa.Float(), nullable=True),
        sa.Column("dzf_kn_mean", sa.Float(), nullable=True),
        sa.Column("dzf_kn_max", sa.Float(), nullable=True),
        sa.Column("dzf_kn_min", sa.Float(), nullable=True),
        sa.Column("dzf_kn_std", sa.Float(), nullable=True),
        sa.Column("aid_mm_mean", sa.Float(), nullable=True),
        sa.Column("aid_mm_max", sa.Float(), nullable=True),
        sa.Column("aid_mm_min", sa.Float(), nullable=True),
        sa.Column("aid_mm_std", sa.Float(), nullable=True),
        sa.Column("iid_mm_mean", sa.Float(), nullable=True),
        sa.Column("iid_mm_max", sa.Float(), nullable=True),
        sa.Column("iid_mm_min", sa.Float(), nullable=True),
        sa.Column("iid_mm_std", sa.Float(), nullable=True),
        sa.Column("fx_kn_mean", sa.Float(), nullable=True),
        sa.Column("fx_kn_max", sa.Float(), nullable=True),
        sa.Column("fx_kn_min", sa.Float(), nullable=True),
        sa.Column("fx_kn_std", sa.Float(), nullable=True),
        sa.Column("fy_kn_mean", sa.Float(), nullable=True),
        sa.Column("fy_kn_max", sa.Float(), nullable=True),
        sa.Column("fy_kn_min", sa.Float(), nullable=True),
        sa.Column("fy_kn_std", sa.Float(), nullable=True),
        sa.Column("depth_mm_mean", sa.Float(), nullable=True),
        sa.Column("slip_front_mean", sa.Float(), nullable=True),
        sa.Column("slip_rear_mean", sa.Float(), nullable=True),
        sa.Column("fuel_l", sa.Float(), nullable=True),
        sa.Column("fuel_l_ha", sa.Float(), nullable=True),
        sa.Column("drawbar_energy_kwh", sa.Float(), nullable=True),
        sa.Column("drawbar_kwh_l", sa.Float(), nullable=True),
        sa.Column("dbp_kw_mean", sa.Float(), nullable=True),
        sa.Column("pde_mean", sa.Float(), nullable=True),
        sa.Column("work_rate_ha_h", sa.Float(), nullable=True),
        sa.Column("specific_draught_kn_m", sa.Float(), nullable=True),
        sa.Column("soil_resistance_kn", sa.Float(), nullable=True),
        sa.Column("work_mode", sa.String(32), nullable=False),
        sa.Column("set_depth_mm", sa.Float(), nullable=True),
        sa.Column("in_band_share", sa.Float(), nullable=True),
        sa.Column("faults", sa.Integer(), nullable=False),
        sa.Column("fault_names", sa.Text(), nullable=False),
        sa.Column("samples_missing", sa.Integer(), nullable=False),
        sa.Column("samples", sa.Integer(), nullable=False),
        sa.UniqueConstraint("session_id", "number", name="uq_pass_session_number"),
    )
    op.create_index("ix_pass_field_start", "pass", ["field_id", "t_start_ns"])
    op.create_index("ix_pass_mode", "pass", ["work_mode"])
    op.create_index("ix_pass_start", "pass", ["t_start_ns"])
    op.create_table(
        "cell",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("pass_id", sa.Integer(), sa.ForeignKey("pass.id", ondelete="CASCADE"), nullable=False),
        sa.Column("cell_index", sa.Integer(), nullable=False),
        sa.Column("t_start_ns", sa.BigInteger(), nullable=False),
        sa.Column("t_end_ns", sa.BigInteger(), nullable=False),
        sa.Column("along_m", sa.Float(), nullable=True),
        sa.Column("length_m", sa.Float(), nullable=True),
        sa.Column("lat0_deg", sa.Float(), nullable=True),
        sa.Column("lon0_deg", sa.Float(), nullable=True),
        sa.Column("lat1_deg", sa.Float(), nullable=True),
        sa.Column("lon1_deg", sa.Float(), nullable=True),
        sa.Column("alt_m", sa.Float(), nullable=True),
        sa.Column("draught_kn", sa.Float(), nullable=True),
        sa.Column("depth_mm", sa.Float(), nullable=True),
        sa.Column("depth_error_mm", sa.Float(), nullable=True),
        sa.Column("specific_draught_kn_m", sa.Float(), nullable=True),
        sa.Column("soil_resistance_kn", sa.Float(), nullable=True),
        sa.Column("slip_front", sa.Float(), nullable=True),
        sa.Column("slip_rear", sa.Float(), nullable=True),
        sa.Column("fuel_l_ha", sa.Float(), nullable=True),
        sa.Column("pitch_deg", sa.Float(), nullable=True),
        sa.Column("sinkage_mm", sa.Float(), nullable=True),
        sa.Column("roughness_mm", sa.Float(), nullable=True),
        sa.Column("samples", sa.Integer(), nullable=False),
    )
    op.create_index("ix_cell_pass", "cell", ["pass_id", "cell_index"])


def downgrade() -> None:
    for t in ("cell", "pass", "recording", "field"):
        op.drop_table(t)
