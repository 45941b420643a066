"""The scan pipeline: store a scan, pick the rooms, recognize it, decide what changes."""

from service.pipeline.handler import Pipeline
from service.pipeline.locks import RoomLocks, retried
from service.pipeline.scan import ScanInput, ScanResult, match_record

__all__ = ["Pipeline", "RoomLocks", "ScanInput", "ScanResult", "match_record", "retried"]
