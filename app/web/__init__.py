"""The dashboard's page routes. Pages are shells; their data comes from the REST API."""
