"""crashlpm HTTP service: scenario API, worker pool and durable result store."""
