"""The API version: in the OpenAPI info and every response body. A breaking change gets a new path prefix."""

API_VERSION = "1.0"
