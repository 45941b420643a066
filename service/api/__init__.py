"""The HTTP layer: ``service.api.app.create_app(settings)`` builds the FastAPI app; routes
(one router per resource) parse, call the pipeline or the store, and shape the answer."""
