"""Scene understanding: fusion, gravity alignment, planes, object instances and collision proxies."""
