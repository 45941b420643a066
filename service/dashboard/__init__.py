"""What the dashboard pages show, read from the store and drawn (:mod:`service.drawing`):
the building, a room, a scan, the job runs. The pages' routes only parse the request and
render one of these into a template."""
