"""The trained agents that ship with uavjax (uavjax.zoo; manifest.json lists them)."""
