"""Settings of the stereo pipeline, with their defaults in one place."""

from __future__ import annotations

from dataclasses import dataclass, field

from roomrec_core.features import SegmentFilter


@dataclass(frozen=True)
class StereoConfig:
    """Settings of :func:`roomrec_core.stereo.extract_segments`.

    Attributes
    ----------
    min_depth_m, max_depth_m : float
        Depth range searched (camera z, metres); sets the disparity range
        ``fx * baseline_m / depth``.
    disparity_sigma_px : float
        Standard deviation of a matched edge's disparity, pixels. The depth error grows
        with range as ``sigma_z = z**2 * disparity_sigma_px / (fx * baseline_m)``.
    max_depth_sigma_m : float
        Segments whose depth error ``sigma_z`` at their midpoint exceeds this are dropped.
    smooth_sigma_px : float
        Gaussian smoothing before the gradients, pixels.
    canny_low, canny_high : float
        Hysteresis thresholds of the Canny edge detector (OpenCV's Sobel-magnitude units).
    max_edge_tilt_deg : float
        Only edges within this angle of the image vertical are matched: horizontal
        epipolar lines localize steeper edges better, and the memo keeps only those.
    max_orientation_diff_deg : float
        Largest gradient-direction difference between matched left and right edges.
    max_gradient_ratio : float
        Largest ratio of the gradient strengths of matched edges.
    side_offset_px : float
        Distance either side of an edge at which its two grey levels are sampled.
    level_scale : float
        Grey-level difference (0..255) that costs as much as the largest orientation difference.
    uniqueness_ratio : float
        A match is kept only if its cost is below this share of the second-best cost.
    max_candidates : int
        Most right edges considered per left edge (the nearest in disparity order).
    max_link_step_px : float
        Largest disparity change between edge pixels linked in consecutive rows.
    max_link_gap_rows : int
        Largest row step between linked edge pixels (bridges rows where matching failed).
    min_chain_px : int
        Shortest chain (rows) a segment is fitted to.
    max_line_residual_px : float
        Split a chain where its column or disparity leaves the fitted line by more.
    max_merge_gap_rows : int
        Pieces of one straight edge with at most this many rows between them are joined.
    limits : SegmentFilter or None
        The memo's filter applied to the output; ``None`` returns every fitted segment.
    max_edges : int or None
        Most edge pixels in one image; a busier image (noise, fine stripes) raises
        ``ValueError`` before matching, whose memory and time grow with the edge count times
        ``max_candidates``. ``None``: no limit.
    """

    min_depth_m: float = 0.5
    max_depth_m: float = 12.0
    disparity_sigma_px: float = 0.2
    max_depth_sigma_m: float = 0.25
    smooth_sigma_px: float = 1.0
    canny_low: float = 15.0
    canny_high: float = 30.0
    max_edge_tilt_deg: float = 25.0
    max_orientation_diff_deg: float = 15.0
    max_gradient_ratio: float = 2.0
    side_offset_px: float = 3.0
    level_scale: float = 24.0
    uniqueness_ratio: float = 0.8
    max_candidates: int = 48
    max_link_step_px: float = 1.0
    max_link_gap_rows: int = 3
    min_chain_px: int = 12
    max_line_residual_px: float = 1.0
    max_merge_gap_rows: int = 12
    limits: SegmentFilter | None = field(default_factory=SegmentFilter)
    max_edges: int | None = None

    def __post_init__(self) -> None:
        if not 0.0 < self.min_depth_m < self.max_depth_m:
            raise ValueError(
                f"need 0 < min_depth_m < max_depth_m, got {self.min_depth_m}, {self.max_depth_m}"
            )
        if self.disparity_sigma_px <= 0 or self.max_depth_sigma_m <= 0:
            raise ValueError("disparity_sigma_px and max_depth_sigma_m must be positive")
        if not 0.0 < self.uniqueness_ratio <= 1.0:
            raise ValueError(f"uniqueness_ratio must be in (0, 1], got {self.uniqueness_ratio}")
        if self.min_chain_px < 2 or self.max_candidates < 1 or self.max_link_gap_rows < 1:
            raise ValueError(
                "min_chain_px must be at least 2, max_candidates and max_link_gap_rows at least 1"
            )


DEFAULT_CONFIG = StereoConfig()
