"""The daemon's configuration: one pydantic-settings object, environment prefix ``ROOMREC_``.

Every option of every stage is a setting here. A default the core also has is read from the
core's dataclass (``RecognitionConfig``, ``OdometryTolerance``, ``MaintenanceConfig``), so
that it is written once; ``Settings`` builds those per-stage configurations from its values.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from roomrec_core.model import MaintenanceConfig
from roomrec_core.odometry import OdometryTolerance
from roomrec_core.recognize import RecognitionConfig
from roomrec_core.tracking import TrackingConfig

WeightingScheme = Literal["increment", "recency", "time_decay", "use_decay"]

# The core's defaults, the settings' defaults where they mirror them.
_RECOGNITION = RecognitionConfig()
_ODOMETRY = OdometryTolerance()
_MAINTENANCE = MaintenanceConfig()


class Settings(BaseSettings):
    """Configuration of the roomrec daemon (environment variables ``ROOMREC_<NAME>``)."""

    model_config = SettingsConfigDict(env_prefix="ROOMREC_", extra="forbid", frozen=True)

    # Where it runs.
    db_url: str = Field(
        "sqlite:///./roomrec.db",
        description="SQLAlchemy database URL (SQLite file by default; PostgreSQL for a fleet).",
    )
    host: str = Field("127.0.0.1", description="Address `roomrec serve` listens on.")
    port: int = Field(8080, ge=0, le=65535, description="Port `roomrec serve` listens on.")
    log_level: Literal["debug", "info", "warning", "error"] = Field(
        "info", description="Log level of the daemon's structured logs."
    )
    log_format: Literal["auto", "json", "text"] = Field(
        "auto",
        description="Log lines: `json` (one object a line: timestamp, level, logger, message, "
        "request_id and the event's fields), `text` (for a person), `auto`: text on a "
        "terminal, JSON otherwise (a container, a file, a pipe).",
    )
    git_sha: str | None = Field(
        None,
        description="The commit the daemon was built from, in `roomrec_build_info` and "
        "`GET /v1/version` (an image build sets it); unset: read from git when the daemon "
        "runs from a checkout, else `unknown`.",
    )
    sqlite_busy_timeout_ms: int = Field(
        10000, ge=0, description="How long SQLite waits for a lock before failing, ms."
    )
    sqlite_synchronous: Literal["OFF", "NORMAL", "FULL"] = Field(
        "NORMAL",
        description="SQLite `synchronous` pragma. NORMAL (with WAL): a stored scan survives "
        "a crash of the daemon; FULL: also a power loss, at one more disk flush per commit.",
    )

    # Recognition.
    recognition_threshold: float = Field(
        _RECOGNITION.threshold,
        gt=0,
        le=1,
        description="Share of data points a room must match to be recognized.",
    )
    match_radius_m: float = Field(
        _RECOGNITION.radius_m,
        gt=0,
        description="Distance within which a data point overlaps a model point in recognition "
        "(the fit of a scan to a room), m.",
    )
    extend_min_fraction: float = Field(
        0.5,
        gt=0,
        le=1,
        description="Share of data points an `extend_room` scan must match to be merged.",
    )
    search_all_when_unrecognized: bool = Field(
        True,
        description="In `localize`, search every room before creating a new one when the "
        "hinted rooms do not fit.",
    )
    min_scan_points: int = Field(
        3, ge=1, description="Fewest occupied cells a scan needs to found a room."
    )
    workers: int = Field(
        2, ge=1, description="Recognition workers (threads or processes) beside the event loop."
    )
    worker_kind: Literal["thread", "process"] = Field(
        "thread", description="Run recognition in a thread pool or a process pool."
    )
    update_retries: int = Field(
        8,
        ge=1,
        description="Attempts at an optimistic model update (recognition re-run on conflict).",
    )

    # Tracking (the core's TrackingConfig).
    tracking: bool = Field(
        True,
        description="Track each robot with hypotheses carried from scan to scan (motion from "
        "its odometry or its scans' overlap); off: every scan is decided on its own.",
    )
    max_speed_m_s: float = Field(
        TrackingConfig().max_speed_m_s,
        gt=0,
        description="Top speed of a robot: bounds how far it can have moved between two "
        "scans (by their taken_at), m/s.",
    )

    # The odometry check (the core's OdometryTolerance), for scans that carry odometry.
    odometry_base_m: float = Field(
        _ODOMETRY.base_m,
        ge=0,
        description="A recognition in the robot's room may lie this far from where its "
        "odometry puts it right after a recognition, m.",
    )
    odometry_base_rad: float = Field(
        _ODOMETRY.base_rad, ge=0, description="The same for the heading (10 degrees), radians."
    )
    odometry_drift_per_m: float = Field(
        _ODOMETRY.drift_per_m,
        ge=0,
        description="Odometry translation drift, metres per metre travelled.",
    )
    odometry_drift_rad_per_m: float = Field(
        _ODOMETRY.drift_rad_per_m,
        ge=0,
        description="Odometry heading drift (2 degrees a metre), radians per metre travelled.",
    )

    # Model maintenance (the core's MaintenanceConfig).
    weighting_scheme: WeightingScheme = Field(
        "use_decay",
        description="How model weights evolve: increment (the memo's), recency, time_decay, "
        "use_decay (default: points not seen in a use fade, so a long-lived model sheds "
        "hallucinations and moved furniture).",
    )
    half_life_s: float = Field(
        _MAINTENANCE.half_life_s,
        gt=0,
        description="Half-life of a point's weight (time_decay), seconds.",
    )
    use_decay_factor: float = Field(
        _MAINTENANCE.use_decay_factor,
        gt=0,
        le=1,
        description="Weight factor per use of the model (use_decay).",
    )
    recency_gain: float = Field(
        _MAINTENANCE.recency_gain,
        ge=1,
        description="Weight given to the current data over memory (recency).",
    )
    prune_below: float = Field(
        _MAINTENANCE.prune_below,
        ge=0,
        description="Points whose current weight falls below this are pruned (at merges and "
        "by the decay job).",
    )
    merge_radius_m: float = Field(
        _MAINTENANCE.match_radius_m,
        gt=0,
        description="Distance within which a merged data point overlaps (reinforces) a model "
        "point, in the merge of a recognized scan or of two duplicate rooms, m.",
    )

    # Input limits.
    max_points: int = Field(100_000, ge=1, description="Most points or segments in one scan.")
    max_coordinate_m: float = Field(
        100.0, gt=0, description="Largest absolute coordinate accepted, metres."
    )
    max_scan_cells: int = Field(
        2000,
        ge=1,
        description="Most occupied grid cells in one scan (recognition cost grows with the "
        "square of the cells; a room's scan has a few hundred).",
    )
    max_body_bytes: int = Field(
        64 * 1024 * 1024, ge=1024, description="Largest request body accepted (413 above), bytes."
    )
    max_stereo_views: int = Field(36, ge=1, description="Most views in one stereo scan.")
    max_image_side_px: int = Field(
        4096, ge=16, description="Largest width or height of a stereo image, pixels."
    )
    keep_stereo_images: bool = Field(
        False, description="Keep the uploaded stereo images in the database."
    )

    # Limits and health.
    max_image_pixels: int = Field(
        2_097_152,
        ge=256,
        description="Largest width x height of one stereo image (a 1920x1080 frame fits), "
        "pixels; read from the image's header before it is decoded.",
    )
    max_stereo_pixels: int = Field(
        36 * 2 * 1280 * 960,
        ge=256,
        description="Most pixels in all the images of one stereo scan together (36 views of "
        "1280x960 pairs), checked from the headers before any image is decoded.",
    )
    max_stereo_edges: int = Field(
        50_000,
        ge=100,
        description="Most edge pixels in one stereo image (a room has a few thousand at "
        "640x480); busier images (noise, stripes) are refused, since matching them takes "
        "memory and time in proportion.",
    )
    max_render_pixels: int = Field(
        16_777_216,
        ge=1024,
        description="Largest PNG picture of a room (width x height), pixels; lower "
        "`px_per_m` for a larger room.",
    )
    max_clock_skew_s: float = Field(
        86400.0,
        gt=0,
        description="A scan's `taken_at` may lie at most this far from the daemon's clock "
        "(422 beyond), seconds; time decay runs on these times.",
    )
    recovery_grace_s: float = Field(
        60.0,
        ge=0,
        description="At start-up, scans stored but never processed (the daemon stopped) are "
        "processed; those received in the last this-many seconds before the start are left "
        "that long to another daemon sharing the database, seconds.",
    )
    retry_after_s: int = Field(
        5,
        ge=1,
        description="`Retry-After` of 503 answers (database unreachable or full, not ready), "
        "and how often an unreachable database is tried again at start-up, seconds.",
    )

    # Background jobs.
    merge_interval_s: float = Field(
        300.0, ge=0, description="Period of the duplicate-merge job, seconds (0: off)."
    )
    decay_interval_s: float = Field(
        3600.0, ge=0, description="Period of the decay-and-prune job, seconds (0: off)."
    )
    duplicate_threshold: float = Field(
        0.7, gt=0, le=1, description="Share of points two models must match to be duplicates."
    )
    job_lease_s: float = Field(
        30.0,
        gt=0,
        le=3600,
        description="SQLite: a job's lease lasts this long past its holder's last renewal "
        "(renewed every few seconds while the job runs), so a job a killed daemon was running "
        "can run again this long after, seconds. PostgreSQL holds an advisory lock instead, "
        "released when the holder's connection goes.",
    )

    job_step_pause_s: float = Field(
        0.0,
        ge=0,
        le=60,
        description="For tests only: a job pauses this long before each step (between two "
        "merges, between two rooms), so that a test can stop or kill a daemon mid-job, seconds.",
    )

    # Access.
    admin_token: SecretStr | None = Field(
        None,
        description="A bearer token that is an admin credential, beside the API keys "
        "(`roomrec keys`); set, the daemon is protected (unset or empty: none).",
    )

    # Access (API keys).
    allowed_hosts: str = Field(
        "",
        description="Comma-separated Host names accepted besides localhost, 127.0.0.1 and "
        "[::1] when the daemon listens on loopback (e.g. the name a reverse proxy on the "
        "same machine passes on); other Hosts get 400 (DNS rebinding).",
    )
    key_recheck_s: float = Field(
        1.0,
        ge=0,
        description="How long the daemon trusts an API key it checked before reading it "
        "again: a revoked key stops working within this time, seconds.",
    )

    @field_validator("admin_token")
    @classmethod
    def _empty_token_is_none(cls, value: SecretStr | None) -> SecretStr | None:
        return None if value is None or not value.get_secret_value() else value

    def allowed_host_names(self) -> frozenset[str]:
        """The extra Host names of ``allowed_hosts``, lower case."""
        return frozenset(h.strip().lower() for h in self.allowed_hosts.split(",") if h.strip())

    def tracking_config(self) -> TrackingConfig:
        """The core's tracker configuration."""
        return TrackingConfig(
            threshold=self.recognition_threshold,
            radius_m=self.match_radius_m,
            max_speed_m_s=self.max_speed_m_s,
        )

    def odometry_tolerance(self) -> OdometryTolerance:
        """The core's odometry check tolerance."""
        return OdometryTolerance(
            base_m=self.odometry_base_m,
            base_rad=self.odometry_base_rad,
            drift_per_m=self.odometry_drift_per_m,
            drift_rad_per_m=self.odometry_drift_rad_per_m,
        )

    def maintenance_config(self) -> MaintenanceConfig:
        """The core's model-maintenance configuration."""
        return MaintenanceConfig(
            scheme=self.weighting_scheme,
            half_life_s=self.half_life_s,
            use_decay_factor=self.use_decay_factor,
            recency_gain=self.recency_gain,
            prune_below=self.prune_below,
            match_radius_m=self.merge_radius_m,
        )

    def recognition_config(self) -> RecognitionConfig:
        """The core's recognition configuration (``decide``); the other knobs at the core's
        defaults."""
        return RecognitionConfig(threshold=self.recognition_threshold, radius_m=self.match_radius_m)
