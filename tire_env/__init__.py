"""tire-env: ABS and traction control environments on an intelligent tire."""
