"""The REST API and the live websocket, versioned under /api/v1."""
